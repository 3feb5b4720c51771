"""The Crocoddyl peer (`robotmpc.control.crocoddyl_peer.CrocoddylMPC`): box-FDDP
nonlinear MPC of the bundled Panda behind the closed loop's controller interface.

Runs where Crocoddyl is installed (its own virtual environment,
``.venv-crocoddyl``; see the module's docstring); skipped elsewhere.

Oracles independent of the peer: pinocchio's ``aba`` on a model built here
(and robotmpc's compiled forward dynamics) for the dynamics and the state
order, the Euler steps written out, the plan's static equilibrium (U_N there is
gravity, so the optimum is du = 0), the plan's own timing (a window read a
period late asks for far more torque), robotmpc's LQ on the same scenario,
the torque limits, and a fresh controller for `reset` and refused inputs.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from peer_cases import Started, peer_cycle, recording_run

pytest.importorskip("crocoddyl")
pin = pytest.importorskip("pinocchio")
import crocoddyl  # noqa: E402

from robotmpc import ArmParams, robots  # noqa: E402
from robotmpc.control import ControlStatus  # noqa: E402
from robotmpc.control.crocoddyl_model import INSTALL_HINT, check_dynamics, pinocchio_model  # noqa: E402
from robotmpc.control.crocoddyl_peer import CrocoddylMPC  # noqa: E402
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR  # noqa: E402
from robotmpc.experiments.runs import PreparedRun, prepare_run, run_prepared  # noqa: E402
from robotmpc.experiments.scenarios import load_scenario  # noqa: E402
from robotmpc.sim.trajectory import nominal  # noqa: E402

N_SHORT = 20


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(PAPER_SCENARIO_DIR / "panda-lmt-late.toml")


@pytest.fixture(scope="module")
def panda(scenario):
    from robotmpc.native.arm import Arm

    return Arm(scenario.arm)


@pytest.fixture(scope="module")
def peer(scenario, panda):
    return CrocoddylMPC(scenario.controller_config, arm=panda, horizon=N_SHORT)


@pytest.fixture(scope="module")
def nom(scenario, panda):
    return nominal(panda, scenario.trajectory, 700)


def _reduced(robot, locked=None, gravity=None):
    """pinocchio's model of the bundled Panda URDF, built here as tests/test_robots.py does."""
    model = pin.buildModelFromUrdf(str(robots.path("panda")))
    lock = [model.getJointId(n) for n in list(model.names)[1:] if n not in robot.joint_names]
    reference = pin.neutral(model)
    for name, value in (locked if locked is not None else dict(robot.locked)).items():
        reference[model.joints[model.getJointId(name)].idx_q] = value
    model = pin.buildReducedModel(model, lock, reference)
    model.gravity.linear = np.asarray(gravity if gravity is not None else robot.gravity, dtype=float)
    return model


def _differential(model):
    state = crocoddyl.StateMultibody(model)
    actuation = crocoddyl.ActuationModelFull(state)
    return crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, crocoddyl.CostModelSum(state, model.nv))


def _interleave(q, v):
    return np.column_stack([q, v]).ravel()


# ------------------------------------------------------------------ the dynamics check
def test_the_dynamics_check_passes_on_the_bundled_panda(peer, panda):
    """Crocoddyl on its pinocchio agrees with aba and robotmpc's C to rounding;
    an independent pinocchio model built here agrees with the peer's."""
    assert peer.dynamics_check["crocoddyl_vs_aba"] <= 1e-12
    assert peer.problem.nthreads == 1  # Crocoddyl's default 2 threads are ~30x slower on 2 loaded cores
    assert peer.dynamics_check["aba_vs_robotmpc"] <= 1e-10
    again = peer.check_dynamics(samples=30, seed=7)
    assert max(again.values()) <= 1e-10
    mine, theirs = _reduced(panda.params), peer.pin_model
    data, data2 = mine.createData(), theirs.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v, u = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7), rng.uniform(-10, 10, 7)
        np.testing.assert_allclose(pin.aba(theirs, data2, q, v, u), pin.aba(mine, data, q, v, u), rtol=0, atol=1e-12)


def test_the_dynamics_check_refuses_a_model_that_is_not_the_robot(panda):
    """Fingers locked open (0.04 m) in the model Crocoddyl and aba share, while
    robotmpc's Panda has them closed: refused, naming the robot's description.
    The gap it detects is real (>1e-4 relative), not rounding."""
    open_fingers = _reduced(panda.params, locked={"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04})
    with pytest.raises(RuntimeError, match="not the robot's"):
        check_dynamics(_differential(open_fingers), open_fingers, panda)


def test_the_dynamics_check_refuses_crocoddyl_off_pinocchio_and_names_the_pin(panda):
    """Crocoddyl's model under another gravity than aba's (what a mismatched
    pinocchio build does silently): refused, naming the pinocchio to install."""
    right = _reduced(panda.params)
    moon = _reduced(panda.params, gravity=(0.0, 0.0, -1.62))
    with pytest.raises(RuntimeError, match=r"pip install pin==4\.0\.0 libpinocchio==4\.0\.0"):
        check_dynamics(_differential(moon), right, panda)
    assert check_dynamics(_differential(right), right, panda)["crocoddyl_vs_aba"] <= 1e-12


def test_the_peer_builds_pinocchio_s_model_with_the_robot_s_gravity_and_locks(panda):
    model = pinocchio_model(pin, panda.params, robots.path("panda"))
    assert tuple(list(model.names)[1:]) == panda.params.joint_names
    np.testing.assert_array_equal(model.gravity.linear, panda.params.gravity)
    assert model.nq == model.nv == 7


def test_another_urdf_and_the_paper_arm_are_refused(scenario, panda, tmp_path, arm):
    edited = tmp_path / "panda.urdf"
    edited.write_text(robots.path("panda").read_text().replace('<mass value="', '<mass value="1', 1))
    with pytest.raises(ValueError, match="SHA-256"):
        CrocoddylMPC(scenario.controller_config, arm=panda, urdf=edited)
    with pytest.raises(ValueError, match="ArmParams"):
        CrocoddylMPC(arm=arm)
    assert isinstance(arm.params, ArmParams)


# ------------------------------------------------------------------ state order and windows
def test_crocoddyl_s_rollout_of_its_plan_is_euler_on_robotmpc_s_dynamics(peer, panda, nom):
    """After a cycle from an interleaved x, Crocoddyl's rollout of its own us
    from its x0 is the semi-implicit Euler steps (v+ = v + T a, q+ = q + T v+)
    of robotmpc's compiled forward dynamics from x, written out here: a state
    order mixed up anywhere (x0, the rollout's reading) fails by O(1)."""
    k, T = 200, panda.dt
    dx = np.array([0.02, 0.3, -0.01, 0.2, 0.01, -0.3, 0.0, 0.1, -0.02, 0.4, 0.01, 0.2, 0.0, -0.1])
    peer.reset()
    r = peer_cycle(peer, nom, k, dx)
    assert r.status is ControlStatus.OPTIMAL_CONSTRAINED
    us = [np.array(u) for u in peer.solver.us]
    xs = peer.problem.rollout(us)
    x = nom.x[k] + dx
    for i, u in enumerate(us):
        got = np.asarray(xs[i + 1])
        a = panda.forward_dynamics(x, u)[1::2]
        v = x[1::2] + T * a
        x = _interleave(x[0::2] + T * v, v)
        np.testing.assert_allclose(_interleave(got[:7], got[7:]), x, rtol=0, atol=1e-10 * max(1.0, np.abs(x).max()))
    np.testing.assert_allclose(
        r.du, np.clip(us[0] - nom.u[k], -peer.config.u_max - nom.u[k], peer.config.u_max - nom.u[k])
    )


def test_at_rest_on_the_plan_the_command_is_the_nominal_torque(peer, nom):
    """Before the motion (t < 0.5 s) the plan is a static equilibrium whose
    U_N is gravity (Newton-Euler): zero cost at u = U_N, so du = 0."""
    assert np.all(nom.x[10 : 10 + N_SHORT + 1, 1::2] == 0.0)
    peer.reset()
    r = peer_cycle(peer, nom, 10, np.zeros(14))
    assert r.status is ControlStatus.OPTIMAL_CONSTRAINED
    np.testing.assert_allclose(r.du, 0.0, atol=1e-8)
    assert r.cost == pytest.approx(0.0, abs=1e-10)
    assert r.times.qp > 0 and r.times.total >= r.times.qp


@pytest.mark.parametrize("k", [150, 200, 250])
def test_on_the_moving_plan_the_window_is_read_in_step(peer, nom, k):
    """Mid-motion with dx = 0 the NMPC stays within 0.05 N m of U_N (what is
    left is Euler against the RK4-sampled plan: seen <= 0.02), while the plan
    read one period late asks for more than 0.25 N m and 5x as much (seen
    0.28-0.44): a window misread by a row fails here."""
    peer.reset()
    aligned = np.abs(peer_cycle(peer, nom, k, np.zeros(14)).du).max()
    peer.reset()
    late = np.abs(peer_cycle(peer, nom, k, np.zeros(14), shift=1).du).max()
    assert aligned <= 0.05
    assert late > 0.25 and late > 5 * aligned


def test_a_large_kick_puts_the_torques_inside_the_limits_and_some_on_them(peer, nom):
    """4 rad/s on every joint mid-motion: the box binds on some joints (seen 2,
    5 and 6), and no torque passes its limit."""
    k, dx = 330, np.tile([0.0, 4.0], 7)
    peer.reset()
    r = peer_cycle(peer, nom, k, dx)
    u = nom.u[k] + r.du
    cfg = peer.config
    assert np.all(np.abs(u) <= cfg.u_max + 1e-9)
    assert np.any(np.abs(np.abs(u) - cfg.u_max) <= 1e-6)  # the box binds
    assert r.max_violation <= 1e-9


def test_crocoddyl_s_cost_of_its_plan_is_the_stated_objective(peer, nom):
    """Crocoddyl's own cost of the plan (``problem.calc``: its running nodes
    weigh their cost by dt, the terminal one does not) equals the objective
    of the module docstring written out here, and the peer's ``cost``."""
    k, dx, N = 330, np.tile([0.05, 1.5], 7), N_SHORT
    peer.reset()
    r = peer_cycle(peer, nom, k, dx)
    xs, us = np.array(peer.solver.xs), np.array(peer.solver.us)
    ref = np.vstack([nom.x[k], nom.x[k + 1 : k + 1 + N]])
    ex = np.array([_interleave(x[:7], x[7:]) for x in xs]) - ref
    eu = us - nom.u[k : k + N]
    Q, R = peer.config.Q, peer.config.R
    want = sum(e @ Q @ e for e in ex) + sum(e @ R @ e for e in eu)
    assert want > 100.0
    assert peer.problem.calc(list(xs), list(us)) == pytest.approx(want, rel=1e-10)
    assert r.cost == pytest.approx(want, rel=1e-10)


# ------------------------------------------------------------------ the closed loop
@pytest.fixture(scope="module")
def runs(scenario, panda):
    """panda-lmt-late flown by LQ and by the peer with N = 20 and N = 50, on the same plant."""
    lq = prepare_run(scenario, panda, controller="lq")
    ctrl = CrocoddylMPC(scenario.controller_config, arm=panda, horizon=N_SHORT)
    long = CrocoddylMPC(scenario.controller_config, arm=panda, horizon=50)
    plant = lq.plant
    return (
        run_prepared(lq),
        run_prepared(PreparedRun(scenario, panda, plant, ctrl)),
        ctrl,
        run_prepared(PreparedRun(scenario, panda, plant, long)),
    )


def test_a_closed_loop_on_the_panda_stays_inside_the_limits_and_beats_lq(scenario, runs):
    """N = 20: the whole run inside the limits, never diverging, J below LQ's
    (seen 53.8k against 72.3k). Its one iteration a cycle on 0.2 s of horizon
    settles slowly: the error is still about 0.02 rad 2 s after the kick (the
    scenario's settle bound), so its verdict is not-settled; N = 50 settles
    (J seen 23.8k)."""
    lq, croc, _, long = runs
    cfg = scenario.controller_config
    for run in (croc, long):
        assert run.summary.steps == 600 and run.summary.diverged_at is None
        assert set(run.trace.status) == {"optimal-constrained"}
        assert np.all(np.abs(run.trace.u_command) <= cfg.u_max + 1e-9)
        assert np.all(np.abs(run.trace.u) <= cfg.u_max)
        assert np.isfinite(run.summary.J) and run.summary.J < lq.summary.J
        assert run.summary.max_tracking_error < lq.summary.max_tracking_error
        assert run.summary.final_tracking_error < 0.05
    assert lq.summary.stable and long.summary.stable
    assert long.summary.J < croc.summary.J


def test_reset_then_the_same_run_gives_the_same_trace_as_a_fresh_controller(scenario, panda, runs, nom, capfd):
    """A controller left warm by other cycles, then `reset` and driven through
    the same cycles, repeats a fresh one's commands exactly; without the reset
    it does not (the warm start is real). The loop prints nothing."""
    lq, croc, used, _ = runs
    capfd.readouterr()
    fresh = CrocoddylMPC(scenario.controller_config, arm=panda, horizon=N_SHORT)
    dxs = [np.sin(0.3 * i + np.arange(14)) * np.tile([0.01, 0.2], 7) for i in range(12)]
    want = [peer_cycle(fresh, nom, 300 + i, d).du for i, d in enumerate(dxs)]
    peer_cycle(used, nom, 100, np.tile([0.05, 1.0], 7))
    stale = peer_cycle(used, nom, 300, dxs[0]).du
    assert np.abs(stale - want[0]).max() > 1e-6
    used.reset()
    got = [peer_cycle(used, nom, 300 + i, d).du for i, d in enumerate(dxs)]
    np.testing.assert_array_equal(np.array(got), np.array(want))
    again = run_prepared(PreparedRun(scenario, panda, prepare_run(scenario, panda, controller="lq").plant, used))
    np.testing.assert_array_equal(again.trace.u_command, croc.trace.u_command)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_bad_inputs_are_refused_and_change_nothing(scenario, panda, nom):
    """Each refused call raises ValueError; the good cycle after them equals a
    fresh controller's second cycle exactly."""
    cfg = scenario.controller_config
    fresh = CrocoddylMPC(cfg, arm=panda, horizon=N_SHORT)
    ctrl = CrocoddylMPC(cfg, arm=panda, horizon=N_SHORT)
    dx0, dx1 = np.tile([0.01, 0.3], 7), np.tile([0.02, -0.1], 7)
    want = [peer_cycle(fresh, nom, 200, dx0).du, peer_cycle(fresh, nom, 201, dx1).du]
    assert peer_cycle(ctrl, nom, 200, dx0).du.tolist() == want[0].tolist()
    N, k = cfg.horizon, 201
    U, X, x = nom.u[k : k + N], nom.x[k + 1 : k + 1 + N], nom.x[k] + dx1
    bad_dx = dx1.copy()
    bad_dx[3] = np.nan
    bad_X = X.copy()
    bad_X[N_SHORT - 1, 0] = np.inf
    refused = [
        (dict(dx=bad_dx, u_nominal=U, x=x, x_nominal=X), "NaN|finite"),
        (dict(dx=dx1[:13], u_nominal=U, x=x, x_nominal=X), "shape"),
        (dict(dx=dx1, u_nominal=U[:, :6], x=x, x_nominal=X), "u_nominal"),
        (dict(dx=dx1, u_nominal=U[: N_SHORT - 1], x=x, x_nominal=X), "u_nominal"),
        (dict(dx=dx1, u_nominal=U, x=x, x_nominal=bad_X), "x_nominal"),
        (dict(dx=dx1, u_nominal=U, x=x, x_nominal=None), "x_nominal"),
        (dict(dx=dx1, u_nominal=U, x=None, x_nominal=X), "x .the measured state"),
        (dict(dx=dx1, u_nominal=U, x=x, x_nominal=X, model=(np.eye(14), np.zeros((14, 7)))), "model="),
        (dict(dx=dx1, u_nominal=U, x=x, x_nominal=X, u_prev=np.zeros(6)), "u_prev"),
    ]
    for kw, match in refused:
        dx = kw.pop("dx")
        with pytest.raises(ValueError, match=match):
            ctrl.compute(dx, **kw)
    np.testing.assert_array_equal(peer_cycle(ctrl, nom, 201, dx1).du, want[1])


def test_bad_configurations_are_refused(scenario, panda):
    cfg = scenario.controller_config
    with pytest.raises(ValueError, match="state bounds"):
        CrocoddylMPC(dataclasses.replace(cfg, x_min=np.tile([-3.0, -5.0], 7), x_max=np.tile([3.0, 5.0], 7)), arm=panda)
    with pytest.raises(ValueError, match="config.horizon"):
        CrocoddylMPC(dataclasses.replace(cfg, horizon=N_SHORT - 1), arm=panda, horizon=N_SHORT)
    Q = cfg.Q.copy()
    Q[0, 1] = Q[1, 0] = 1.0
    with pytest.raises(ValueError, match="diagonal"):
        CrocoddylMPC(dataclasses.replace(cfg, Q=Q), arm=panda, horizon=N_SHORT)
    with pytest.raises(ValueError, match="horizon must be"):
        CrocoddylMPC(cfg, arm=panda, horizon=0)


def test_a_non_finite_plan_returns_the_nominal_torque_clipped_and_forgets_the_warm_start(scenario, panda, nom):
    """A measured rate of 1e160 rad/s: the cost overflows, the backward pass
    fails up to the largest regularisation and no step is taken. The cycle
    says so and applies du = 0 clipped so that U_N + du is inside the limits
    (U_N set past the limits here, so the clip shows); the next cycle starts
    cold."""
    ctrl = CrocoddylMPC(scenario.controller_config, arm=panda, horizon=N_SHORT)
    N, k = ctrl.config.horizon, 200
    U = np.tile([100.0, -100.0, 0.0, 0.0, 20.0, -20.0, 0.0], (N, 1))
    x = nom.x[k].copy()
    x[1::2] = 1e160
    r = ctrl.compute(x - nom.x[k], U, x=x, x_nominal=nom.x[k + 1 : k + 1 + N])
    assert r.status is ControlStatus.SOLVER_FAILED_RECOVERED and r.solver_status == "no-step"
    np.testing.assert_allclose(r.du, [-13.0, 13.0, 0.0, 0.0, -8.0, 8.0, 0.0])
    assert np.isnan(r.cost)
    cold = CrocoddylMPC(scenario.controller_config, arm=panda, horizon=N_SHORT)
    np.testing.assert_array_equal(
        peer_cycle(ctrl, nom, 210, np.zeros(14)).du, peer_cycle(cold, nom, 210, np.zeros(14)).du
    )


# ------------------------------------------------------------------ packaging and the bench
def test_robotmpc_imports_without_crocoddyl_and_the_peer_names_the_install(monkeypatch, panda):
    code = (
        "import sys, robotmpc, robotmpc.control, robotmpc.control.crocoddyl_peer, robotmpc.bench.latency\n"
        "assert 'crocoddyl' not in sys.modules, 'crocoddyl imported eagerly'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    monkeypatch.setitem(sys.modules, "crocoddyl", None)
    with pytest.raises(ImportError, match=r"pip install crocoddyl==3\.2\.1 pin==4\.0\.0 libpinocchio==4\.0\.0"):
        CrocoddylMPC(arm=panda)
    assert "crocoddyl==3.2.1" in INSTALL_HINT


def test_the_bench_runs_the_crocoddyl_rows_on_the_panda(tmp_path, capsys):
    """A brief bench (20 cycles, 10 per run): both rows timed, their ratios there."""
    import json

    from robotmpc.bench.bench_command import main

    out = tmp_path / "bench.json"
    argv = ["--robot", "panda", "--cycles", "20", "--controllers", "lmt,crocoddyl-20,crocoddyl-50"]
    assert main([*argv, "--floor-passes", "0", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data["controllers"]) == {"lmt", "crocoddyl-20", "crocoddyl-50"}
    for c in ("crocoddyl-20", "crocoddyl-50"):
        assert data["cycles"][c] == 20
        assert data["controllers"][c]["J"] is None and len(data["controllers"][c]["J_partial_by_scenario"]) == 2
        assert f"lmt_speedup_over_{c.replace('-', '_')}_p50" in data["ratios"]
    assert "crocoddyl-50" in capsys.readouterr().out


def test_the_bench_leaves_crocoddyl_out_with_one_line(monkeypatch, capsys):
    """Crocoddyl missing: a default bench of a robot says so in one line; asked
    for by name it is an error; without --robot it is never run."""
    import robotmpc.bench.bench_command as command
    import robotmpc.bench.latency as bench
    import robotmpc.bench.peers as peers

    ran = {}
    run = recording_run(ran)
    monkeypatch.setattr(bench, "run", run)
    with pytest.raises(Started):
        command.main(["--robot", "panda", "--cycles", "6"])
    assert {"crocoddyl-50", "crocoddyl-20"} <= set(ran["controllers"])
    with pytest.raises(Started):
        command.main(["--cycles", "6"])
    assert not any(c.startswith("crocoddyl") for c in ran["controllers"])
    with pytest.raises(SystemExit):
        command.main(["--controllers", "lmt,crocoddyl-20"])
    capsys.readouterr()
    monkeypatch.setattr(peers, "crocoddyl_installed", lambda: False)
    monkeypatch.setattr(bench, "crocoddyl_installed", lambda: False)
    with pytest.raises(Started):
        command.main(["--robot", "panda", "--cycles", "6"])
    assert not any(c.startswith("crocoddyl") for c in ran["controllers"]) and "lmt" in ran["controllers"]
    lines = [line for line in capsys.readouterr().err.splitlines() if "crocoddyl" in line]
    assert lines == [f"robotmpc bench: crocoddyl skipped: {peers.CROCODDYL_MISSING}"]
    with pytest.raises(SystemExit) as e:
        command.main(["--robot", "panda", "--controllers", "lmt,crocoddyl-50"])
    assert e.value.code == 2 and "pip install crocoddyl==3.2.1" in capsys.readouterr().err
