"""The closed loop's wiring, observed with recording doubles.

A recording controller returns scripted commands and records what the loop
hands it; a recording arm returns scripted plant states and records what the
loop (and a real controller) call it with. Every expectation is computed here
by hand from the trajectory's own samples and the arm's inverse dynamics, not
with the loop's helpers (`nominal`, `window_steps`, `tracking_error`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotmpc.control import LMT, LQ, ControllerConfig, ControlResult, ControlStatus, PhaseTimes
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.simulation import ClosedLoop, StabilityCriterion, simulate
from robotmpc.sim.trajectory import QuinticTrajectory

TRAJ = QuinticTrajectory((-0.8, 0.6), (0.9, -0.9), 0.02, 1.0)  # moves from the third period on, inside the limits
N = 5
U_MAX = (90.0, 15.0)


def plan(arm, k: int):
    """x_N,k and U_N,k by hand: the trajectory sampled at t = k T and the
    arm's Newton-Euler torque there."""
    q, dq, ddq = TRAJ.sample(np.array([k * arm.dt]))
    x = np.array([q[0, 0], dq[0, 0], q[0, 1], dq[0, 1]])
    return x, arm.inverse_dynamics(q[0], dq[0], ddq[0])


class RecordingArm:
    """The real arm's model; a scripted plant that records its inputs.

    ``script(k, x, u)`` gives the state the plant returns at call k; without a
    script the real ``plant_step`` runs.
    """

    def __init__(self, arm, script=None):
        self.real, self.script = arm, script
        self.dt, self.params = arm.dt, arm.params
        self.plant_calls: list[tuple[np.ndarray, np.ndarray]] = []
        self.linearize_calls: list[tuple[np.ndarray, np.ndarray]] = []

    def inverse_dynamics(self, q, dq, ddq, out=None):
        return self.real.inverse_dynamics(q, dq, ddq, out=out)

    def step(self, x, u, out=None):  # the measurement supervisor's prediction
        return self.real.step(x, u, out=out)

    def linearize(self, x, u, out=None):
        self.linearize_calls.append((np.array(x, dtype=float), np.array(u, dtype=float)))
        return self.real.linearize(x, u, out=out)

    def plant_step(self, x, u):
        k = len(self.plant_calls)
        self.plant_calls.append((np.array(x, dtype=float), np.array(u, dtype=float)))
        return self.real.plant_step(x, u) if self.script is None else self.script(k, x, u)


class RecordingController:
    """Returns ``du_script[k]`` and ``status_script[k]``; records each call."""

    def __init__(self, du_script, status_script=None, horizon: int = N):
        self.config = ControllerConfig(horizon=horizon)
        self.du_script = np.asarray(du_script, dtype=float)
        self.status_script = status_script
        self.calls: list[dict] = []
        self.resets = 0

    def reset(self):
        self.resets += 1

    def compute(self, dx, u_nominal=None, *, x=None, u_prev=None, model=None, x_nominal=None):
        k = len(self.calls)
        self.calls.append(
            {
                "dx": np.array(dx),
                "u_nominal": np.array(u_nominal),
                "x": np.array(x),
                "u_prev": np.array(u_prev),
                "x_nominal": np.array(x_nominal),
                "model": model,
            }
        )
        status = ControlStatus.OPTIMAL_UNCONSTRAINED if self.status_script is None else self.status_script[k]
        return ControlResult(
            self.du_script[k].copy(),
            0.25 * (k % 3),
            0.125 * (k % 2),
            status,
            0.0,
            0.0,
            "not-run",
            0,
            PhaseTimes(1, 2, 3, 4, 5),
        )


def scripted_states(arm, K, seed=7):
    """Plant states the double returns: the plan plus seeded offsets."""
    rng = np.random.default_rng(seed)
    return [plan(arm, k)[0] + rng.uniform(-0.01, 0.01, 4) for k in range(K + 1)]


def run(arm, K, du, disturbance=Disturbance(), statuses=None, stability=None):
    states = scripted_states(arm, K)
    rarm = RecordingArm(arm, lambda k, x, u: states[k + 1].copy())
    ctrl = RecordingController(du, statuses)
    res = simulate(rarm, ctrl, TRAJ, disturbance, K * arm.dt, stability)
    return res, rarm, ctrl, states


def _clip(v, lim):
    return min(max(v, -lim), lim)


def test_the_controller_sees_the_deviation_the_window_and_the_last_applied_torque(arm):
    K = 12
    rng = np.random.default_rng(3)
    du = rng.uniform(-5, 5, (K, 2))
    res, rarm, ctrl, states = run(arm, K, du)
    assert ctrl.resets == 1 and len(ctrl.calls) == K
    x_start, u_start = plan(arm, 0)
    for k, call in enumerate(ctrl.calls):
        x_k = x_start if k == 0 else states[k]  # the run starts on the plan
        xN_k, _ = plan(arm, k)
        np.testing.assert_allclose(call["x"], x_k, rtol=0, atol=1e-15)
        np.testing.assert_allclose(call["dx"], x_k - xN_k, rtol=0, atol=1e-15)
        window_u = np.array([plan(arm, k + i)[1] for i in range(N)])  # U_N,k .. U_N,k+N-1
        window_x = np.array([plan(arm, k + 1 + i)[0] for i in range(N)])  # x_N,k+1 .. x_N,k+N
        assert call["u_nominal"].shape == (N, 2) and call["x_nominal"].shape == (N, 4)
        np.testing.assert_allclose(call["u_nominal"], window_u, rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(call["x_nominal"], window_x, rtol=0, atol=1e-15)
        # u_{k-1}: the torque applied in the previous period; u_{-1} = U_N,0.
        u_prev = u_start if k == 0 else rarm.plant_calls[k - 1][1]
        np.testing.assert_array_equal(call["u_prev"], u_prev)
        assert call["model"] is None  # the controller linearises itself, at (x, u_prev)
    # The plan moves, so a window shifted by one period would not match.
    assert np.abs(plan(arm, 6)[1] - plan(arm, 5)[1]).max() > 1e-3


def test_the_plant_gets_the_clipped_command_and_each_clip_is_counted(arm):
    K = 8
    U = [plan(arm, k)[1] for k in range(K)]
    # Total commands to ask for, per period (N m): inside, on, just past the
    # 1e-9 N m counting tolerance, and far past either limit.
    wanted = [
        (10.0, 1.0),
        (90.0, -15.0),
        (95.0, 2.0),
        (0.0, -15.5),
        (-200.0, 40.0),
        (90.0 + 5e-10, 15.0),
        (89.0, 15.0 + 2e-9),
        (-90.0, 14.0),
    ]
    du = np.array([np.array(w) - U[k] for k, w in enumerate(wanted)])
    res, rarm, ctrl, _ = run(arm, K, du)
    for k in range(K):
        command = U[k] + du[k]
        applied = [_clip(command[i], U_MAX[i]) for i in range(2)]
        np.testing.assert_array_equal(rarm.plant_calls[k][1], applied)
        np.testing.assert_array_equal(res.trace.u[k], applied)
        np.testing.assert_array_equal(res.trace.u_command[k], command)
    # Periods 2, 3, 4 and 6 clip by more than 1e-9 N m; 5 is within it.
    assert res.summary.saturated_steps == 4
    np.testing.assert_array_equal(res.trace.u[4], [-90.0, 15.0])


def test_infeasible_statuses_are_counted_and_traced(arm):
    K = 6
    S = ControlStatus
    statuses = [
        S.OPTIMAL_UNCONSTRAINED,
        S.INFEASIBLE_RECOVERED,
        S.OPTIMAL_CONSTRAINED,
        S.INFEASIBLE_RECOVERED,
        S.SOLVER_FAILED_RECOVERED,
        S.INFEASIBLE_RECOVERED,
    ]
    res, _, _, _ = run(arm, K, np.zeros((K, 2)), statuses=statuses)
    assert res.summary.infeasible_steps == 3
    assert res.trace.status == [s.value for s in statuses]
    np.testing.assert_array_equal(res.trace.alpha, [0.25 * (k % 3) for k in range(K)])
    np.testing.assert_array_equal(res.trace.beta, [0.125 * (k % 2) for k in range(K)])


# Windows in periods, worked out by hand from t_on <= k T < t_off with T = 10 ms.
WINDOWS = [
    (0.05, 0.10, range(5, 10)),
    (0.055, 0.10, range(6, 10)),  # t_on between two periods: the first one after it
    (0.05, 0.101, range(5, 11)),  # t_off just past a period: that period is in
    (0.75, 0.95, range(75, 95)),  # the paper's early window
    (3.2, 3.4, range(320, 340)),  # the paper's late window
]


@pytest.mark.parametrize("t_on, t_off, periods", WINDOWS)
@pytest.mark.parametrize("channel", ["state", "torque", "measurement"])
def test_the_disturbance_enters_exactly_in_its_periods(arm, channel, t_on, t_off, periods):
    K = periods.stop + 3
    d = (0.0, 0.3, 0.0, -0.2) if channel != "torque" else (2.0, -1.0)
    res, rarm, ctrl, states = run(arm, K, np.zeros((K, 2)), Disturbance(channel, t_on, t_off, d))
    d = np.array(d)
    x_start = plan(arm, 0)[0]
    inside = set(periods)
    for k in range(K):
        true_x = x_start if k == 0 else states[k] + (d if channel == "state" and k - 1 in inside else 0.0)
        seen = true_x + (d if channel == "measurement" and k in inside else 0.0)
        x_plant, u_plant = rarm.plant_calls[k]
        np.testing.assert_array_equal(x_plant, true_x)
        np.testing.assert_array_equal(ctrl.calls[k]["x"], seen)
        np.testing.assert_array_equal(res.trace.x[k], true_x)
        # The actuator clips U_N,k + du_k (du = 0 here); a torque disturbance
        # comes after the clip, on the joints only.
        U = plan(arm, k)[1]
        applied = np.array([_clip(U[i], U_MAX[i]) for i in range(2)])
        np.testing.assert_allclose(res.trace.u_command[k], U, rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(res.trace.u[k], applied, rtol=1e-14, atol=1e-12)
        np.testing.assert_array_equal(u_plant, res.trace.u[k] + (d if channel == "torque" and k in inside else 0.0))


@pytest.mark.parametrize("backend", ["python", "c"])
def test_a_real_controller_linearises_at_the_state_and_the_last_applied_torque(arm, backend):
    """LMT and LQ linearise once a cycle at (x_k, u_{k-1}): the Python
    pipeline through the arm's linearize, the C cycle inside its one call
    (recorded at that call)."""
    sc = next(s for s in paper_scenarios() if s.name == "lmt-late")
    for cls in (LMT, LQ):
        rarm = RecordingArm(arm)
        d = Disturbance("state", 0.05, 0.12, (0.0, 0.4, 0.0, 0.4))  # makes LMT constrained and clipping
        # The C cycle linearises the compiled arm's parameters itself (a
        # recording model is for the Python pipeline), so it is recorded at its call.
        ctrl = cls(sc.controller_config, arm=rarm if backend == "python" else arm, backend=backend)
        assert ctrl.backend == backend
        if backend == "c":
            cycle = ctrl._cycle.cycle

            def recorded(dx, x, u_prev, *rest):
                rarm.linearize_calls.append((np.array(x, dtype=float), np.array(u_prev, dtype=float)))
                return cycle(dx, x, u_prev, *rest)

            ctrl._cycle.cycle = recorded
        res = simulate(rarm, ctrl, TRAJ, d, 0.3)
        K = res.summary.steps
        assert len(rarm.linearize_calls) == K == 30
        u_start = plan(arm, 0)[1]
        for k, (x, u) in enumerate(rarm.linearize_calls):
            np.testing.assert_array_equal(x, res.trace.x[k])
            np.testing.assert_array_equal(u, u_start if k == 0 else res.trace.u[k - 1])
        # The torques moved, so linearising at any other torque would show.
        assert np.abs(np.diff(res.trace.u, axis=0)).max() > 1.0


# ------------------------------------------------------------- stopping the run


@pytest.mark.parametrize("joint", [0, 2])
@pytest.mark.parametrize("error, stopped", [(3.0 - 1e-6, False), (3.0 + 1e-6, True)])
def test_the_run_is_stopped_just_past_the_abort_bound(arm, joint, error, stopped):
    K = 10

    def script(k, x, u):
        x_next = plan(arm, k + 1)[0]
        if k == 4:
            x_next[joint] += error
        return x_next

    loop = ClosedLoop(RecordingArm(arm, script), RecordingController(np.zeros((K, 2))), TRAJ, Disturbance(), K * arm.dt)
    while not loop.done:
        loop.step()
    res = loop.result()
    if stopped:
        # Stopped after the period that produced the error (k = 4 -> x_5 at 0.05 s).
        assert res.summary.steps == 5 and res.summary.diverged_at == pytest.approx(0.05)
        assert res.summary.verdict == "diverged"
    else:
        assert res.summary.steps == K and res.summary.diverged_at is None
        assert res.summary.verdict == "excursion"
        assert res.summary.max_tracking_error == pytest.approx(error, abs=1e-12)


# ----------------------------------------------------- the stability criterion

T = np.round(np.arange(600) * 0.01, 10)


def _err(**at):
    e = np.zeros(600)
    for k, v in at.items():
        e[int(k[1:])] = v
    return e


DEFAULT = StabilityCriterion()


@pytest.mark.parametrize(
    "error, verdict",
    [
        (_err(), "stable"),
        (_err(k500=0.02), "stable"),  # on the settle bound: settled
        (_err(k500=0.02 + 1e-9), "not-settled"),  # just above it
        (_err(k439=0.5), "stable"),  # 4.39 s: before t_off + settle_time = 4.4 s
        (_err(k440=0.021), "not-settled"),  # 4.40 s: the first checked sample
        (_err(k599=0.021), "not-settled"),  # the last sample counts
        (_err(k330=1.0), "stable"),  # on the diverge bound: no excursion
        (_err(k330=1.0 + 1e-9), "excursion"),  # just past it
        (_err(k100=2.9, k500=0.5), "excursion"),  # an excursion outranks not settling
    ],
)
def test_verdicts_at_the_boundaries_of_the_default_criterion(error, verdict):
    assert DEFAULT.verdict(T, error, disturbance_end=3.4) == verdict


def test_verdicts_of_stopped_incomplete_and_undisturbed_runs():
    assert DEFAULT.verdict(T, _err(), 3.4, stopped=True) == "diverged"
    assert DEFAULT.verdict(T[:100], _err()[:100], 3.4, complete=False) == "incomplete"
    # Without a disturbance the check starts at settle_time = 1 s.
    assert DEFAULT.verdict(T, _err(k99=0.5), 0.0) == "stable"
    assert DEFAULT.verdict(T, _err(k100=0.5), 0.0) == "not-settled"
    # A run that ends before the check starts cannot be called settled.
    assert DEFAULT.verdict(T[:440], _err()[:440], 3.4) == "not-settled"


def test_other_bounds_move_the_verdicts():
    c = StabilityCriterion(settle_time=0.5, settle_bound=0.05, diverge_bound=0.8, abort_bound=2.0)
    assert c.verdict(T, _err(k390=0.5), 3.4) == "not-settled"  # 3.9 s is checked now
    assert c.verdict(T, _err(k389=0.5), 3.4) == "stable"
    assert c.verdict(T, _err(k500=0.04), 3.4) == "stable"
    assert c.verdict(T, _err(k300=0.81), 3.4) == "excursion"


def test_the_default_criterion_is_the_documented_one():
    """README: never past 1 rad; below 0.02 rad from 1 s after the
    disturbance; stopped past 3 rad."""
    c = StabilityCriterion()
    assert (c.settle_time, c.settle_bound, c.diverge_bound, c.abort_bound) == (1.0, 0.02, 1.0, 3.0)


@pytest.mark.parametrize("sc", paper_scenarios(), ids=lambda s: s.name)
def test_every_paper_scenario_uses_the_documented_criterion(sc):
    s = sc.stability
    assert (s.settle_time, s.settle_bound, s.diverge_bound, s.abort_bound) == (1.0, 0.02, 1.0, 3.0)


def test_the_loop_judges_by_the_scenario_criterion_not_the_default(arm):
    """A run that ends 0.03 rad off the plan: not settled by the default
    0.02 rad, stable under a 0.05 rad bound."""
    K = 150

    def script(k, x, u):
        x_next = plan(arm, k + 1)[0]
        x_next[2] += 0.03
        return x_next

    for crit, verdict in (
        (None, "not-settled"),
        (StabilityCriterion(settle_bound=0.05), "stable"),
        (StabilityCriterion(diverge_bound=0.025, abort_bound=3.0), "excursion"),
    ):
        res = simulate(
            RecordingArm(arm, script), RecordingController(np.zeros((K, 2))), TRAJ, Disturbance(), K * arm.dt, crit
        )
        assert res.summary.verdict == verdict
        assert res.summary.stable is (verdict == "stable")
        assert res.summary.max_tracking_error == pytest.approx(0.03, abs=1e-12)
        assert math.isclose(res.summary.final_tracking_error, 0.03, abs_tol=1e-12)
