"""The controllers and the loop on arms of n joints (the Panda, the UR5).

Oracles: scipy's DARE and Lyapunov solvers and a numpy loop for the seven-joint
linear algebra; pinocchio's RNEA for the nominal torques; the Python pipeline
against the generated C cycle, cycle by cycle, on whole closed-loop runs.

The scenarios, the plants and the runners on these arms:
tests/test_robot_scenarios.py (the Panda is tests/conftest.py's `panda`).
"""

from __future__ import annotations

import sysconfig
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from robotmpc import robots
from robotmpc.control import LM, LQ, ControllerConfig, CycleLinearAlgebra, OffsetFree
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenarios import load_scenario
from robotmpc.model.contract import InputError
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.simulation import simulate
from robotmpc.sim.trajectory import QuinticTrajectory, nominal


@pytest.fixture(scope="module")
def ur5():
    return robots.load("ur5")


def _panda_model(arm, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = arm.robot.position_limits
    q = rng.uniform(lo, hi)
    x = np.column_stack([q, rng.uniform(-1, 1, 7)]).ravel()
    u = arm.lagrange(q, np.zeros(7))[2]
    return x, u, arm.linearize(x, u)


def test_seven_joint_gains_cost_and_prediction_match_scipy_and_numpy(panda):
    """The 14-state linear algebra (MX: loops and QR in C) against scipy and a plain numpy loop."""
    la = CycleLinearAlgebra(nx=14, nu=7)
    cfg = ControllerConfig.for_robot(panda)
    for seed in range(3):
        x, u, (A, B) = _panda_model(panda, seed)
        K, P = la.riccati(A, B, cfg.Q, cfg.R)
        P_ref = sla.solve_discrete_are(A, B, cfg.Q, cfg.R)
        K_ref = np.linalg.solve(cfg.R + B.T @ P_ref @ B, B.T @ P_ref @ A)
        np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-8 * np.abs(P_ref).max())
        np.testing.assert_allclose(K, K_ref, rtol=1e-8, atol=1e-8 * np.abs(K_ref).max())
        K_ml, _ = la.riccati(A, B, cfg.Q, cfg.R * cfg.ml_factor)
        Pc = la.cost_matrix(A, B, K, K_ml, P, cfg.Q, cfg.R)
        Phi = np.block([[A - B @ K, np.zeros((14, 14))], [np.zeros((14, 14)), A - B @ K_ml]])
        Cx, Cu = np.hstack([np.eye(14), np.eye(14)]), np.hstack([-K, -K_ml])
        Pc_ref = sla.solve_discrete_lyapunov(Phi.T, Cx.T @ cfg.Q @ Cx + Cu.T @ cfg.R @ Cu)
        np.testing.assert_allclose(Pc, Pc_ref, rtol=1e-7, atol=1e-7 * np.abs(Pc_ref).max())
        assert la.fallbacks == 0
        rng = np.random.default_rng(seed)
        V = rng.normal(size=(28, 3))
        DU, DX = la.prediction(A, B, K, K_ml, V, 60)  # two blocks of 50, chained
        W, Z = V[:14].copy(), V[14:].copy()
        for i in range(60):
            np.testing.assert_allclose(DU[7 * i : 7 * i + 7], -K @ W - K_ml @ Z, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(DX[14 * i : 14 * i + 14], W + Z, rtol=1e-9, atol=1e-9)
            W, Z = (A - B @ K) @ W, (A - B @ K_ml) @ Z


def test_nominal_torques_are_pinocchios_rnea_on_the_original_urdf(panda):
    pin = pytest.importorskip("pinocchio")
    erd = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"
    model = pin.buildModelFromUrdf(str(erd / "panda_description/urdf/panda.urdf"))
    ids = [model.getJointId(f"panda_finger_joint{i}") for i in (1, 2)]
    model = pin.buildReducedModel(model, ids, pin.neutral(model))
    data = model.createData()
    sc = load_scenario(PAPER_SCENARIO_DIR / "panda-lmt-late.toml")
    nom = nominal(panda, sc.trajectory, 400)
    q, dq, ddq = sc.trajectory.sample(nom.t)
    np.testing.assert_array_equal(nom.x[:, 0::2], q)
    np.testing.assert_array_equal(nom.x[:, 1::2], dq)
    for k in range(0, 400, 7):
        np.testing.assert_allclose(nom.u[k], pin.rnea(model, data, q[k], dq[k], ddq[k]), rtol=0, atol=1e-9)
    # The motion loads joint 2 to about half its limit: the constraints can bind.
    assert 0.5 <= np.abs(nom.u[:, 1]).max() / 87.0 <= 0.8


# Every bundled robot scenario's C run against the Python pipeline, cycle by cycle.
# (the UR5's LQ and LM late runs left out for the suite's time: the Panda's cover both controllers'
# paths, the UR5's LMT and MPC its size)
RUNS = [("panda", c, "late") for c in ("lq", "lm", "lmt", "mpc")] + [("ur5", c, "late") for c in ("lmt", "mpc")]
RUNS += [(r, "lmt", "torque") for r in ("panda", "ur5")]


class _Recording:
    """A controller that records every cycle's inputs and result of the one it wraps."""

    def __init__(self, inner):
        self.inner, self.config, self.cycles = inner, inner.config, []

    def reset(self):
        self.inner.reset()

    def compute(self, dx, u_nominal=None, **kw):
        res = self.inner.compute(dx, u_nominal, **kw)
        self.cycles.append(
            ((dx.copy(), u_nominal.copy()), {k: None if v is None else v.copy() for k, v in kw.items()}, res)
        )
        return res


@pytest.mark.parametrize("robot,controller,kind", RUNS)
def test_c_cycle_equals_the_python_pipeline_on_robot_runs(robot, controller, kind, panda, ur5):
    """Replayed: the C run's every cycle given to the Python pipeline in turn (its own plan
    carried between cycles): the same status, du to 1e-7 N m; and the two closed loops' J to 1e-8
    where the run is stable (an unstable excursion amplifies rounding, so there the per-cycle
    replay is what is defined)."""
    import dataclasses

    from robotmpc.experiments.runs import make_controller

    arm = {"panda": panda, "ur5": ur5}[robot]
    sc = load_scenario(PAPER_SCENARIO_DIR / f"{robot}-{controller}-{kind}.toml")
    if controller == "mpc":
        sc = dataclasses.replace(sc, duration=3.6)  # the sparse 7-joint MPC in Python is slow: through the kick
    recording = _Recording(make_controller(controller, sc, arm, backend="c"))
    c_run = simulate(arm, recording, sc.trajectory, sc.disturbance, sc.duration, sc.stability)
    py = make_controller(controller, sc, arm, backend="python")
    py.reset()
    statuses = set()
    for k, (args, kw, res_c) in enumerate(recording.cycles):
        res_py = py.compute(*args, **kw)
        assert res_py.status == res_c.status, (k, res_py.status, res_c.status)
        np.testing.assert_allclose(res_c.du, res_py.du, rtol=0, atol=1e-7, err_msg=f"cycle {k}")
        statuses.add(res_c.status.value)
    if c_run.summary.verdict == "stable":
        py_run = run_scenario(sc.with_backend("python").with_controller(controller), arm)
        assert c_run.summary.J == pytest.approx(py_run.summary.J, rel=1e-8)
    if controller in ("lm", "lmt"):
        # The limits bind: the QP and its statuses are exercised, not only the LQ check.
        assert "optimal-constrained" in statuses or "infeasible-recovered" in statuses, statuses


def test_the_panda_torque_push_makes_lm_and_lmt_infeasible(panda):
    """What the seven-joint runs show (measured, not expected to be good): under the torque push the
    interpolation runs out of feasible plans where LQ saturates and recovers."""
    sc = load_scenario(PAPER_SCENARIO_DIR / "panda-lmt-torque.toml")
    summaries = {c: run_scenario(sc.with_controller(c), panda).summary for c in ("lq", "lmt")}
    assert summaries["lmt"].infeasible_steps > 0
    assert summaries["lq"].saturated_steps > 0 and summaries["lq"].infeasible_steps == 0


def test_offset_free_tracking_removes_a_constant_torque_offset_on_the_panda(panda):
    """A constant torque on three joints for the second half of a held pose: the plain LQ keeps a
    steady error, the offset-free one drives it out (its estimate converges to the offset)."""
    q0 = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8)
    push = (0.0, 4.0, 0.0, 3.0, 0.0, 1.0, 0.0)
    traj = QuinticTrajectory(q0, q0, 0.0, 1.0)
    dist = Disturbance("torque", 1.0, 6.0, push)
    cfg = ControllerConfig.for_robot(panda)
    plain = simulate(panda, LQ(cfg, panda), traj, dist, 6.0)
    tracked = simulate(panda, OffsetFree(LQ(cfg, panda)), traj, dist, 6.0)
    assert plain.summary.final_tracking_error > 1e-3
    assert tracked.summary.final_tracking_error < 0.05 * plain.summary.final_tracking_error
    np.testing.assert_allclose(tracked.trace.torque_offset[-1], push, rtol=0, atol=0.05)


def test_config_sizes_follow_the_robot_and_mismatches_are_refused(panda, ur5):
    cfg = ControllerConfig.for_robot(panda, position_weight=200.0)
    assert (cfg.nx, cfg.nu) == (14, 7)
    np.testing.assert_array_equal(cfg.u_max, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_array_equal(np.diag(cfg.Q)[:4], [200, 10, 200, 10])
    with pytest.raises(InputError, match="is for 2 joints but the arm has 7"):
        LQ(ControllerConfig(), panda)
    with pytest.raises(InputError, match=r"u_max must have shape \(2,\), one limit per joint of Q and R, got \(7,\)"):
        ControllerConfig(u_max=[1.0] * 7)
    with pytest.raises(InputError, match="is for 12 states"):
        LQ(ControllerConfig.for_robot(panda), panda, linalg=CycleLinearAlgebra(nx=12, nu=6))
    lq = LQ(ControllerConfig.for_robot(ur5), ur5)
    x = np.zeros(12)
    with pytest.raises(InputError, match=r"dx must have shape \(12,\)"):
        lq.compute(np.zeros(14), x=x, u_prev=np.zeros(6))
    with pytest.raises(InputError, match=r"u_prev must have shape \(6,\)"):
        lq.compute(np.zeros(12), x=x, u_prev=np.zeros(2))


def test_a_disturbance_sized_for_another_arm_is_refused_before_the_run(panda):
    traj = QuinticTrajectory((0.0,) * 7, (0.1,) * 7, 0.0, 1.0)
    with pytest.raises(InputError, match="needs 14"):
        simulate(
            panda, LQ(ControllerConfig.for_robot(panda), panda), traj, Disturbance("state", 0.1, 0.2, (0.1,) * 4), 1.0
        )
    with pytest.raises(InputError, match="has 2 joints, the arm 7"):
        nominal(panda, QuinticTrajectory((0.0, 0.0), (0.1, 0.1)), 10)


def test_the_input_contract_bounds_each_joints_angle_and_rate(panda):
    """[angle, rate] per joint: 20 rad/s is a rate (inside 50), 10 rad an angle past 3 pi (refused),
    in the Python pipeline's checks, in the compiled model and in the C cycle alike."""
    x = np.zeros(14)
    x[1::2] = 20.0  # every joint at 20 rad/s
    u = np.zeros(7)
    panda.step(x, u)  # accepted
    lq_c = LQ(ControllerConfig.for_robot(panda), panda, backend="c")
    lq_py = LQ(ControllerConfig.for_robot(panda), panda, backend="python")
    for lq in (lq_c, lq_py):
        lq.compute(np.zeros(14), x=x, u_prev=u)
    bad = x.copy()
    bad[12] = 10.0  # panda_joint7's angle
    with pytest.raises(InputError, match=r"x\[12\]"):
        panda.step(bad, u)
    for lq in (lq_c, lq_py):
        with pytest.raises(InputError, match=r"x\[12\]"):
            lq.compute(np.zeros(14), x=bad, u_prev=u)


@pytest.mark.parametrize("step", [3, 35])
def test_the_lq_plan_is_checked_over_the_whole_horizon_on_seven_joints(panda, step):
    """The nominal window leaves joint 1 no room at one predicted step only, early or late: the LQ
    plan breaks the limit there (computed here with scipy), so neither backend may accept it."""
    from robotmpc.control.base import warm_up_model

    cfg = ControllerConfig.for_robot(panda)
    A, B = warm_up_model(7)
    A = np.eye(14) + 0.5 * (A - np.eye(14))  # slower modes: the plan's step 35 is not negligible
    P = sla.solve_discrete_are(A, B, cfg.Q, cfg.R)
    K = np.linalg.solve(cfg.R + B.T @ P @ B, B.T @ P @ A)
    dx = np.tile([0.01, 0.05], 7)
    du = [-K @ np.linalg.matrix_power(A - B @ K, i) @ dx for i in range(cfg.horizon)]
    j = 0  # joint 1
    U = np.zeros((cfg.horizon, 7))
    U[step, j] = np.sign(du[step][j]) * (cfg.u_max[j] - 0.5 * abs(du[step][j]))
    assert abs(U[step, j] + du[step][j]) > cfg.u_max[j]  # the plan breaks the limit there only
    for i, d in enumerate(du):
        if i != step:
            assert np.all(np.abs(U[i] + d) < cfg.u_max)
    statuses = {}
    for backend in ("c", "python"):
        statuses[backend] = LM(cfg, panda, backend=backend).compute(dx, U, model=(A, B)).status.value
    assert statuses["c"] == statuses["python"] != "optimal-unconstrained", statuses
