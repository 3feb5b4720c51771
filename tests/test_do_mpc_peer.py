"""The do-mpc peer (`robotmpc.control.do_mpc_peer.DoMPC`): a nonlinear MPC
by do-mpc (collocation, IPOPT) behind the closed loop's controller interface.

Oracles independent of the peer: the static equilibrium of the plan at rest
(U_N there is gravity by Newton-Euler, so the optimum is du = 0), the plan's
own timing (a window off by one period costs ten times the discretisation
mismatch of an aligned one), robotmpc's LQ (its unclipped command says when
the box must bind; its closed loop is the tracking yardstick), the torque
limits themselves and IPOPT's iteration cap (a solve that must fail).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import warnings

import numpy as np
import pytest
from peer_cases import peer_cycle

with warnings.catch_warnings():  # do-mpc warns on import about its optional extras (PyTorch, ONNX, opcua)
    warnings.simplefilter("ignore")
    pytest.importorskip("do_mpc")

from robotmpc.control import LQ, ControllerConfig, ControlStatus  # noqa: E402
from robotmpc.control.do_mpc_peer import HORIZON, DoMPC  # noqa: E402
from robotmpc.experiments.scenarios import paper_scenarios  # noqa: E402
from robotmpc.sim.disturbance import Disturbance  # noqa: E402
from robotmpc.sim.simulation import simulate, tracking_error  # noqa: E402
from robotmpc.sim.trajectory import nominal  # noqa: E402


@pytest.fixture(scope="module")
def scenario():
    return paper_scenarios()[0]


@pytest.fixture(scope="module")
def peer(arm, scenario):
    return DoMPC(scenario.controller_config, arm=arm)


@pytest.fixture(scope="module")
def nom(arm, scenario):
    return nominal(arm, scenario.trajectory, 700)


def test_at_rest_on_the_plan_the_command_is_the_nominal_torque(peer, nom):
    """Before the motion (t < 0.5 s) the plan is a static equilibrium: x_N
    constant and U_N the gravity torque (Newton-Euler). Zero cost is reached
    at u = U_N, so du = 0 to IPOPT's tolerance (stated bound 1e-6 N m; seen
    ~2e-11)."""
    assert np.all(nom.x[10 : 10 + HORIZON + 1, [1, 3]] == 0.0)  # at rest over the whole window
    peer.reset()
    r = peer_cycle(peer, nom, 10, np.zeros(4))
    assert r.status is ControlStatus.OPTIMAL_CONSTRAINED
    assert r.solver_status == "Solve_Succeeded"
    np.testing.assert_allclose(r.du, 0.0, atol=1e-6)
    assert r.cost == pytest.approx(0.0, abs=1e-8)
    assert r.times.qp > 0 and r.times.total >= r.times.qp


def test_a_small_deviation_at_rest_gets_the_finite_horizon_lq_command(arm, peer, nom):
    """Near the equilibrium the NMPC is the 30-step LQ problem of the
    linearised arm with the same weights and terminal weight Q: its first
    gain, by the backward Riccati recursion (numpy here, on the compiled
    RK4 model's A, B), gives the command. Stated bound 2e-4 N m on a command
    of 0.19 N m (seen 3.5e-5: collocation vs RK4, and the O(dx^2) terms)."""
    k = 10
    A, B = arm.linearize(nom.x[k], nom.u[k])
    Q, R = peer.config.Q, peer.config.R
    P = Q.copy()
    for _ in range(30):  # N = 30 periods, written out (not read from the peer)
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A - B @ K)
    dx = 1e-3 * np.array([1.0, 5.0, -1.0, 5.0])
    peer.reset()
    r = peer_cycle(peer, nom, k, dx)
    assert r.status is ControlStatus.OPTIMAL_CONSTRAINED
    np.testing.assert_allclose(r.du, -K @ dx, rtol=0, atol=2e-4)
    assert np.abs(K @ dx).max() > 0.1  # the bound is tight against the command


@pytest.mark.parametrize("k", [200, 260, 320])
def test_on_the_moving_plan_the_window_is_read_in_step(peer, nom, k):
    """Mid-motion with dx = 0 the NMPC stays within 0.1 N m of U_N (what is
    left is collocation vs the sampled, zero-order-held plan: seen <= 0.05),
    while the same plan read one period late asks for > 0.3 N m: a window
    misread by one step (x_nominal rows taken as x_N,k..) would fail here."""
    peer.reset()
    aligned = peer_cycle(peer, nom, k, np.zeros(4))
    assert aligned.status is ControlStatus.OPTIMAL_CONSTRAINED
    assert np.abs(aligned.du).max() <= 0.1
    peer.reset()
    late = peer_cycle(peer, nom, k, np.zeros(4), shift=1)
    assert np.abs(late.du).max() > 0.3


def test_a_large_deviation_puts_the_torque_exactly_on_the_limit(arm, peer, nom):
    """A kick of 2 rad/s on both joints: LQ's unclipped command on joint 2 is
    twice the 15 N m limit, so the box binds; the NMPC's torque is inside the
    limits (1e-6 N m) and on the limit of joint 2, on LQ's side."""
    k, dx = 200, np.array([0.3, 2.0, 0.3, 2.0])
    cfg = peer.config
    lq = LQ(cfg, arm=arm).compute(dx, nom.u[k : k + cfg.horizon], x=nom.x[k] + dx, u_prev=nom.u[k])
    u_lq = nom.u[k] + lq.du
    assert abs(u_lq[1]) > 1.5 * cfg.u_max[1]
    peer.reset()
    r = peer_cycle(peer, nom, k, dx)
    assert r.status is ControlStatus.OPTIMAL_CONSTRAINED
    u = nom.u[k] + r.du
    assert np.all(np.abs(u) <= cfg.u_max + 1e-6)
    assert abs(abs(u[1]) - cfg.u_max[1]) <= 1e-6
    assert np.sign(u[1]) == np.sign(u_lq[1])
    assert r.max_violation <= 1e-6


def test_a_short_closed_loop_tracks_as_well_as_lq(arm, scenario):
    """40 cycles (0.4 s) of the first paper scenario, its motion started at
    t = 0 and its disturbance (the paper's a = 0.32 rad/s per period on both
    joints) moved to 0.05-0.15 s so that the 40 cycles see both. The NMPC's
    largest tracking error and J stay within 1.25x LQ's (seen 1.11x, 1.02x),
    against 1.09 rad for no feedback at all (5x LQ's)."""
    traj = dataclasses.replace(scenario.trajectory, t_start=0.0)
    a = scenario.disturbance.amplitude
    dist = Disturbance(scenario.disturbance.channel, 0.05, 0.15, a)
    cfg = scenario.controller_config
    runs = {}
    for ctrl in (LQ(cfg, arm=arm), DoMPC(cfg, arm=arm)):
        r = simulate(arm, ctrl, traj, dist, 0.4, scenario.stability)
        assert r.summary.steps == 40
        runs[ctrl.name] = (tracking_error(r.trace.x, r.trace.x_nominal), r)
    e_lq, lq = runs["lq"]
    e_nl, nl = runs["do-mpc"]
    assert e_lq.max() > 0.1  # the disturbance really moved the arm
    assert set(nl.trace.status) == {"optimal-constrained"}
    assert e_nl.max() <= 1.25 * e_lq.max()
    assert nl.summary.J <= 1.25 * lq.summary.J
    assert np.all(np.abs(nl.trace.u_command) <= cfg.u_max + 1e-6)


def test_bad_inputs_are_refused(arm, peer, nom):
    N = peer.config.horizon
    args = (np.zeros(4), nom.u[10 : 10 + N])
    kw = dict(x=nom.x[10], x_nominal=nom.x[11 : 11 + N])
    with pytest.raises(ValueError, match="model="):
        peer.compute(*args, model=(np.eye(4), np.zeros((4, 2))), **kw)
    with pytest.raises(ValueError, match="state bounds"):
        DoMPC(ControllerConfig(x_min=[-np.inf] * 4, x_max=[np.inf] * 4), arm=arm)
    with pytest.raises(ValueError, match="x .the measured state"):
        peer.compute(*args, x_nominal=kw["x_nominal"])
    with pytest.raises(ValueError, match="x_nominal"):
        peer.compute(*args, x=kw["x"])
    with pytest.raises(ValueError, match="u_nominal"):
        peer.compute(np.zeros(4), nom.u[10 : 10 + HORIZON - 1], **kw)
    with pytest.raises(ValueError, match="NaN"):
        peer.compute([np.nan, 0, 0, 0], nom.u[10 : 10 + N], **kw)
    with pytest.raises(ValueError, match="config.horizon"):
        DoMPC(ControllerConfig(horizon=HORIZON - 1), arm=arm)


def test_a_failed_solve_returns_the_nominal_torque_clipped_into_the_limits(arm, nom):
    """IPOPT capped at one iteration cannot converge: the cycle says so and
    applies du = 0 clipped so that U_N + du is inside the limits (here U_N,k
    is set past both limits, so the clip shows)."""
    ctrl = DoMPC(arm=arm, ipopt_options={"ipopt.max_iter": 1})
    N = ctrl.config.horizon
    U = np.tile([100.0, -20.0], (N, 1))
    dx = np.array([0.3, 2.0, 0.3, 2.0])
    r = ctrl.compute(dx, U, x=nom.x[200] + dx, x_nominal=nom.x[201 : 201 + N])
    assert r.status is ControlStatus.SOLVER_FAILED_RECOVERED
    assert r.solver_status == "Maximum_Iterations_Exceeded"
    np.testing.assert_allclose(r.du, [-10.0, 5.0])
    assert np.isnan(r.cost)


def test_reset_makes_a_cycle_repeat_and_nothing_is_printed(peer, nom, capfd):
    """After `reset` the same cycle gives the same command (no warm start
    carried over); neither IPOPT nor do-mpc writes to stdout or stderr."""
    capfd.readouterr()
    peer.warm_up()
    dx = [0.05, 0.3, -0.05, 0.3]
    first = peer_cycle(peer, nom, 250, dx)
    peer_cycle(peer, nom, 251, [0.2, 1.0, 0.2, 1.0])  # leaves another warm start behind
    peer.reset()
    again = peer_cycle(peer, nom, 250, dx)
    np.testing.assert_allclose(again.du, first.du, rtol=0, atol=1e-12)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_robotmpc_imports_without_do_mpc_and_the_peer_names_the_extra(monkeypatch):
    """robotmpc (and the peer's module) import without do-mpc; constructing
    the peer then raises ImportError with the install command."""
    code = (
        "import sys, robotmpc, robotmpc.control, robotmpc.control.do_mpc_peer, robotmpc.sim.simulation\n"
        "assert 'do_mpc' not in sys.modules, 'do_mpc imported eagerly'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    monkeypatch.setitem(sys.modules, "do_mpc", None)  # makes `import do_mpc` fail
    with pytest.raises(ImportError, match=r"pip install robotmpc\[peers\]"):
        DoMPC()
