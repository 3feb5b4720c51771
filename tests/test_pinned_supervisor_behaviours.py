"""Supervisor behaviours an audit's own mutants broke with the whole suite green (issue 33, items 5 and 6).

5. The measurement supervisor's consecutive-fault count clears on every
   believed measurement: ``max_consecutive - 1`` faults in a row, any number
   of times, and faults spread over the run never stop it; ``max_consecutive``
   in a row stop it at the last of them. Oracle: the fault pattern itself.
6. A glitch at the very first period (k = 0): the supervisor believes the
   plan's start (the run starts on the plan), so a NaN, an out-of-range value
   or a jump of more than ``jump_bound`` from the plan's start is a fault like
   any other: the controller is not asked, the nominal torque U_N,0 is held
   (computed here from the trajectory and the inverse dynamics), the
   controller's first cycle is at k = 1 with ``u_prev`` that torque (and the
   offset-free observer first updates at k = 2); with ``max_consecutive = 1``
   the run stops before any period, with its reason.

Items 4 and 7: tests/test_pinned_loop_behaviours.py, tests/test_pinned_bool_inputs.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_pinned_loop_behaviours import D_TRUE, LATE, U_MAX, N, T, _observer_step

from robotmpc.control import LMT, ControllerConfig, ControlResult, ControlStatus, OffsetFree, PhaseTimes
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.plants import ModelPlant, PlantSpec
from robotmpc.sim.simulation import MEASUREMENT_FAULT, simulate
from robotmpc.sim.supervisor import MeasurementSupervisor, SupervisorConfig


# ============================================================ 5. the supervisor's consecutive-fault count
class GlitchySensor(ModelPlant):
    """The arm's own plant whose sensor is wrong at given periods: a value in
    place of x[i] (``("set", i, v)``) or added to it (``("add", i, v)``).
    With ``offset`` its joints feel ``u + offset``."""

    def __init__(self, arm, periods, glitch, offset=None):
        super().__init__(PlantSpec(), arm.params, arm=arm)
        self.periods, self.glitch, self.k = set(periods), glitch, 0
        self.offset = None if offset is None else np.asarray(offset, dtype=float)

    def _advance(self, x, u):
        return super()._advance(x, u if self.offset is None else u + self.offset)

    def measure(self, x):
        k, self.k = self.k, self.k + 1
        y = np.array(x, dtype=float)
        if k in self.periods:
            how, i, v = self.glitch
            y[i] = v if how == "set" else y[i] + v
        return y


GLITCHES = {
    "nan": (("set", 1, np.nan), "the measurement is not finite"),
    "out-of-range": (("set", 1, 1e4), "the measurement is outside the state bounds (|x[1]| = 10000 > 50)"),
    "jump": (("add", 0, 1.0), "the measurement jumps from the model's prediction (|x[0] - predicted| = "),
}
K_RUN = 100  # periods of each run (1 s)


def _loop(arm, la, periods, glitch, max_consecutive, duration=K_RUN * T, controller=None, offset=None):
    ctrl = controller or LMT(LATE.controller_config, arm=arm, linalg=la)
    plant = GlitchySensor(arm, periods, glitch, offset)
    sup = SupervisorConfig(max_consecutive=max_consecutive)
    return simulate(arm, ctrl, LATE.trajectory, Disturbance(), duration, LATE.stability, plant, sup)


def _bursts(start: int, length: int, gap: int, until: int) -> list[int]:
    """Bursts of ``length`` faulty periods from ``start``, ``gap`` believed periods between them."""
    out, k = [], start
    while k + length <= until:
        out += range(k, k + length)
        k += length + gap
    return out


def _runs_on(res, periods):
    s = res.summary
    assert s.stop_reason is None and s.diverged_at is None and s.steps == K_RUN, s.stop_reason
    assert s.measurement_faults == len(periods)
    assert [k for k, st in enumerate(res.trace.status) if st == MEASUREMENT_FAULT] == sorted(periods)


@pytest.mark.parametrize("glitch", GLITCHES.keys())
@pytest.mark.parametrize("m", [2, 3, 5])
def test_bursts_one_short_of_max_consecutive_never_stop_the_run(arm, la, m, glitch):
    for start in (0, 7):  # from the very first period on, and later
        periods = _bursts(start, m - 1, 1, K_RUN - 5)  # m - 1 faults, one believed period, m - 1 faults, ...
        assert len(periods) >= 3 * m  # many times max_consecutive in all
        _runs_on(_loop(arm, la, periods, GLITCHES[glitch][0], m), periods)


@pytest.mark.parametrize("glitch", GLITCHES.keys())
@pytest.mark.parametrize("m", [2, 3, 5])
def test_faults_spread_over_the_run_never_stop_it(arm, la, m, glitch):
    rng = np.random.default_rng(100 + m)
    # Every other period, then a seeded pattern with runs of at most m - 1 faults.
    pattern = [k for k in range(1, K_RUN - 2, 2)]
    runs, k = [], 0
    while k < K_RUN - m:
        r = int(rng.integers(1, m))  # 1 .. m - 1 faults
        runs += range(k, k + r)
        k += r + int(rng.integers(1, 4))
    for periods in (pattern, runs):
        assert len(periods) > 5 * m
        _runs_on(_loop(arm, la, periods, GLITCHES[glitch][0], m), periods)


@pytest.mark.parametrize("glitch", GLITCHES.keys())
@pytest.mark.parametrize("m", [1, 2, 3, 5])
@pytest.mark.parametrize("before", ["clean", "after-short-bursts"])
def test_max_consecutive_faults_in_a_row_stop_the_run_at_the_last(arm, la, m, glitch, before):
    spec, reason = GLITCHES[glitch]
    start = 40
    # Before it, bursts of m - 1 (with a believed period between) up to the period just before
    # the last believed one: the count must start from zero again at `start`.
    earlier = _bursts(10, m - 1, 1, start - 1) if before != "clean" and m > 1 else []
    assert not earlier or earlier[-1] <= start - 2  # a believed period just before the burst
    periods = earlier + list(range(start, start + m))
    res = _loop(arm, la, periods, spec, m)
    s, last = res.summary, start + m - 1
    assert s.verdict == "diverged" and s.steps == last and s.diverged_at == pytest.approx(last * T)
    assert s.measurement_faults == len(periods)
    assert s.stop_reason.startswith(
        f"measurement supervisor: {m} consecutive faults, the last at t = {last * T:.2f} s: {reason}"
    )
    assert [k for k, st in enumerate(res.trace.status) if st == MEASUREMENT_FAULT] == periods[:-1]


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("m", [1, 2, 4])
def test_the_supervisor_counts_only_faults_in_a_row(arm, m, seed):
    """Seeded fault patterns on the supervisor alone: reject() says stop at the
    first period that ends m faults in a row, and never before."""
    rng = np.random.default_rng(seed)
    faulty = rng.random(120) < 0.45
    x0 = np.array([0.3, 0.1, -0.2, 0.0])
    sup = MeasurementSupervisor(arm, SupervisorConfig(max_consecutive=m))
    sup.reset(x0)
    run, total = 0, 0
    expected_stop = next((k for k in range(m - 1, 120) if faulty[k - m + 1 : k + 1].all()), None)
    for k, bad in enumerate(faulty):
        if bad:
            assert sup.check(np.full(4, np.nan)) == "the measurement is not finite"
            stop = sup.reject()
            run, total = run + 1, total + 1
            assert stop == (k == expected_stop), f"period {k}"
            if stop:
                break
        else:
            assert sup.check(x0) is None
            sup.accept(x0)
            run = 0
        assert (sup.consecutive, sup.faults) == (run, total), f"period {k}"
    assert k == (expected_stop if expected_stop is not None else 119)


# ========================================================================= 6. a glitch at k = 0
class Recording:
    """A controller double: du = 0, records what the loop hands it."""

    def __init__(self, horizon: int = N):
        self.config = ControllerConfig(horizon=horizon)
        self.calls: list[dict] = []
        self.resets = 0

    def reset(self):
        self.resets += 1

    def compute(self, dx, u_nominal=None, *, x=None, u_prev=None, model=None, x_nominal=None):
        self.calls.append({"x": np.array(x), "u_prev": np.array(u_prev), "dx": np.array(dx)})
        return ControlResult(np.zeros(2), 0.0, 0.0, ControlStatus.OPTIMAL_UNCONSTRAINED, 0.0, 0.0, "not-run", 0,
                             PhaseTimes(1, 2, 3, 4, 5))  # fmt: skip


def _plan_start(arm):
    """x_N,0 and U_N,0 by hand: the trajectory at t = 0 and the arm's inverse dynamics there."""
    q, dq, ddq = LATE.trajectory.sample(np.array([0.0]))
    x = np.array([q[0, 0], dq[0, 0], q[0, 1], dq[0, 1]])
    return x, np.array(arm.inverse_dynamics(q[0], dq[0], ddq[0]), dtype=float)


# A glitch at k = 0 that is a fault: the two kinds judged without a belief, and a jump from the
# plan's start just past each documented bound (0.25 rad on an angle, 20 rad/s on a rate).
FIRST_FAULTS = {
    "nan": ("set", 1, np.nan),
    "out-of-range": ("set", 3, -60.0),
    "angle-jump": ("add", 0, 0.26),
    "rate-jump": ("add", 3, -20.5),
}
FIRST_BELIEVED = {"angle-inside": ("add", 2, 0.24), "rate-inside": ("add", 1, 19.5)}
K0 = 12


@pytest.mark.parametrize("glitch", FIRST_FAULTS.values(), ids=FIRST_FAULTS.keys())
def test_a_fault_at_the_first_period_holds_the_nominal_torque_and_the_controller_starts_at_k_1(arm, glitch):
    ctrl = Recording()
    res = simulate(arm, ctrl, LATE.trajectory, Disturbance(), K0 * T, LATE.stability, GlitchySensor(arm, [0], glitch))
    s = res.summary
    assert s.stop_reason is None and s.steps == K0 and s.measurement_faults == 1
    assert res.trace.status[0] == MEASUREMENT_FAULT and MEASUREMENT_FAULT not in res.trace.status[1:]
    x0, u0 = _plan_start(arm)
    applied = np.clip(u0, -U_MAX, U_MAX)
    np.testing.assert_allclose(res.trace.x[0], x0, rtol=0, atol=1e-15)  # the run starts on the plan
    np.testing.assert_allclose(res.trace.u[0], applied, rtol=1e-13, atol=1e-12)  # U_N,0 held, du = 0
    # The controller was not asked at k = 0: its first cycle is at k = 1, on the state the held
    # torque drove the plant to, with that torque as the last applied one.
    assert ctrl.resets == 1 and len(ctrl.calls) == K0 - 1
    x1 = np.array(arm.plant_step(res.trace.x[0], res.trace.u[0]), dtype=float)
    np.testing.assert_array_equal(res.trace.x[1], x1)
    np.testing.assert_array_equal(ctrl.calls[0]["x"], x1)
    np.testing.assert_array_equal(ctrl.calls[0]["u_prev"], res.trace.u[0])
    for k, call in enumerate(ctrl.calls, start=1):
        np.testing.assert_array_equal(call["x"], res.trace.x[k])  # every later measurement believed


@pytest.mark.parametrize("glitch", FIRST_BELIEVED.values(), ids=FIRST_BELIEVED.keys())
def test_a_first_measurement_within_the_jump_bound_of_the_plan_start_is_believed(arm, glitch):
    ctrl = Recording()
    res = simulate(arm, ctrl, LATE.trajectory, Disturbance(), K0 * T, LATE.stability, GlitchySensor(arm, [0], glitch))
    assert res.trace.status[0] != MEASUREMENT_FAULT
    x0, _ = _plan_start(arm)
    how, i, v = glitch
    seen = x0.copy()
    seen[i] += v
    np.testing.assert_allclose(ctrl.calls[0]["x"], seen, rtol=0, atol=1e-14)  # the controller's cycle at k = 0


@pytest.mark.parametrize("glitch", FIRST_FAULTS.keys())
def test_with_max_consecutive_one_a_fault_at_the_first_period_stops_the_run_before_it(arm, glitch):
    ctrl = Recording()
    plant = GlitchySensor(arm, [0], FIRST_FAULTS[glitch])
    sup = SupervisorConfig(max_consecutive=1)
    res = simulate(arm, ctrl, LATE.trajectory, Disturbance(), K0 * T, LATE.stability, plant, sup)
    s = res.summary
    assert s.verdict == "diverged" and not s.stable
    assert s.steps == 0 and s.diverged_at == 0.0 and s.measurement_faults == 1
    reason = "the measurement is not finite" if glitch == "nan" else "the measurement "
    assert s.stop_reason.startswith(f"measurement supervisor: 1 consecutive faults, the last at t = 0.00 s: {reason}")
    assert ctrl.calls == [] and res.trace.status == [] and len(res.trace.u) == 0


@pytest.mark.parametrize("backend", ["python", "c"])
def test_after_a_first_period_fault_the_observer_first_updates_at_k_2(arm, la, backend):
    ctrl = OffsetFree(LMT(LATE.controller_config, arm=arm, linalg=la, backend=backend))
    res = _loop(arm, la, [0], FIRST_FAULTS["rate-jump"], 5, duration=K0 * T, controller=ctrl, offset=D_TRUE)
    tr = res.trace
    assert tr.status[0] == MEASUREMENT_FAULT and res.summary.steps == K0
    np.testing.assert_array_equal(tr.torque_offset[:2], np.zeros((2, 2)))  # no cycle at 0, no update at 1
    d = np.zeros(2)
    for k in range(2, K0):  # from (x_{k-1}, u_{k-1}, x_k): the first pair the controller saw both ends of
        d = _observer_step(arm, d, tr.x[k - 1], tr.u[k - 1], tr.x[k])
        np.testing.assert_allclose(tr.torque_offset[k], d, rtol=1e-9, atol=1e-12, err_msg=f"k = {k}")
    assert np.abs(d - D_TRUE).max() < 0.7 * np.abs(D_TRUE).max()  # the observer ran, towards the plant's offset
