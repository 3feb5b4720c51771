"""Loop behaviours an audit's own mutants broke with the whole suite green (issue 33, items 4-7).

4. Offset-free tracking across a cycle that does not chain (``model=`` without
   both ``x`` and ``u_prev``): the estimate is left as it was and the chain
   breaks, so the next chained cycle does not update either (there is no
   previous measurement to predict from). Oracle: the observer equation of
   robotmpc/control/offset_free.py's docstring, ``d <- clip(d + gain B^+ (x_k -
   F(x_{k-1}, u_{k-1} + d)))``, computed here with numpy's pseudo-inverse, and
   a twin of the inner controller fed by hand the shifted inputs the docstring
   says the wrapper hands it.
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
7. A bool inside a nested list (a row of ``u_nominal`` or ``x_nominal``, a row
   of a model matrix given as lists) is refused like a flat one (numpy would
   read ``True`` as 1.0), on every array argument of ``compute``, on both
   backends, plain and offset-free; and the refused calls change no state: the
   later results are bit for bit those of a twin that never saw them.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from robotmpc.control import LM, LMT, LQ, ControllerConfig, ControlResult, ControlStatus, OffsetFree, PhaseTimes
from robotmpc.control.mpc import MPC
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.model.contract import InputError
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.plants import ModelPlant, PlantSpec
from robotmpc.sim.simulation import MEASUREMENT_FAULT, simulate
from robotmpc.sim.supervisor import MeasurementSupervisor, SupervisorConfig

N = ControllerConfig().horizon
U_MAX = np.array([90.0, 15.0])
GAIN = ControllerConfig().observer_gain
T = 0.01
LATE = next(s for s in paper_scenarios() if s.name == "lmt-late")
CLASSES = {"lq": LQ, "lm": LM, "lmt": LMT, "mpc": MPC}


def _make(name, arm, la, backend, offset_free=False):
    cls = CLASSES[name]
    inner = cls(arm=arm, backend=backend) if cls is MPC else cls(arm=arm, linalg=la, backend=backend)
    assert inner.backend == backend  # no silent fallback: both backends really run
    return OffsetFree(inner) if offset_free else inner


def _same(a: ControlResult, b: ControlResult, where: str) -> None:
    assert a.status is b.status, where
    np.testing.assert_array_equal(a.du, b.du, err_msg=where)
    assert (a.alpha, a.beta, a.cost) == (b.alpha, b.beta, b.cost), where
    np.testing.assert_array_equal(a.u, b.u, err_msg=where)
    if a.torque_offset is None or b.torque_offset is None:
        assert a.torque_offset is None and b.torque_offset is None, where
    else:
        np.testing.assert_array_equal(a.torque_offset, b.torque_offset, err_msg=where)


# ====================================================================== 4. offset-free: the chain breaks
D_TRUE = np.array([-6.0, 2.0])  # N m: the plant feels u + D_TRUE


def _plant_cycles(arm, seed: int, n: int):
    """Seeded chained cycles of a plant that feels ``u + D_TRUE``: per cycle
    (dx, U, x_k, u_{k-1}) with x_k = F(x_{k-1}, u_{k-1} + D_TRUE) + noise."""
    rng = np.random.default_rng(seed)
    x = np.array([0.4, 0.2, -0.3, -0.1]) + rng.normal(scale=0.05, size=4)
    u = np.array([20.0, 3.0]) + rng.normal(scale=2.0, size=2)
    cycles = []
    for _ in range(n):
        dx = rng.normal(scale=[0.02, 0.2, 0.02, 0.2])
        U = np.clip(u + rng.normal(scale=2.0, size=(N, 2)), -0.97 * U_MAX, 0.97 * U_MAX)
        cycles.append((dx, U, x.copy(), u.copy()))
        u = np.clip(U[0] + rng.normal(scale=3.0, size=2), -U_MAX, U_MAX)
        x = np.array(arm.step(x, u + D_TRUE), dtype=float) + rng.normal(scale=[1e-4, 2e-3, 1e-4, 2e-3])
    return cycles


def _observer_step(arm, d, x_prev, u_applied, x):
    """The module docstring's update, by hand: B^+ by numpy's pinv, F and B the arm's."""
    v = u_applied + d
    pred = np.array(arm.step(x_prev, v), dtype=float)
    B = np.array(arm.linearize(x_prev, v)[1], dtype=float)
    return np.clip(d + GAIN * np.linalg.pinv(B) @ (x - pred), -U_MAX, U_MAX)


# What a non-chaining cycle is given besides model=(A, B): nothing, x alone, u_prev alone.
BREAKS = {"model-only": (), "model-and-x": ("x",), "model-and-u_prev": ("u_prev",)}
# Where the non-chaining cycles come: after the first cycle (before any update), in the middle,
# two in a row, and several separate breaks.
SCRIPTS = {
    "after-first": "CBCCCCC",
    "middle": "CCCCBCCCC",
    "two-in-a-row": "CCCBBCCC",
    "repeated": "CCBCBCCBCC",
}


@pytest.mark.parametrize("script", SCRIPTS.values(), ids=SCRIPTS.keys())
@pytest.mark.parametrize("brk", BREAKS.keys())
@pytest.mark.parametrize("backend", ["python", "c"])
@pytest.mark.parametrize("name", ["lq", "lmt", "mpc"])
def test_a_cycle_that_does_not_chain_breaks_the_offset_free_chain(arm, la, name, backend, brk, script):
    ctrl = _make(name, arm, la, backend, offset_free=True)
    twin = _make(name, arm, la, backend)  # the inner controller, fed the shifted inputs by hand
    cycles = iter(_plant_cycles(arm, seed=33 + len(script), n=len(script)))
    d, x_last = np.zeros(2), None  # the estimate and the stored measurement, by hand
    updates = 0
    for i, event in enumerate(script):
        dx, U, x, u = next(cycles)
        if event == "C":
            if x_last is not None:
                d_new = _observer_step(arm, d, x_last, u, x)
                updates += 1
                assert np.abs(d_new - d).max() > 1e-3, "the observer step must move the estimate"
                d = d_new
            x_last = x
            res = ctrl.compute(dx, U, x=x, u_prev=u)
        else:
            model = arm.linearize(x, u)
            given = {k: v for k, v in (("x", x), ("u_prev", u)) if k in BREAKS[brk]}
            res = ctrl.compute(dx, U, model=model, **given)
            x_last = None  # the chain breaks: the next chained cycle has no previous measurement
        where = f"cycle {i} ({event}) of {script}"
        np.testing.assert_allclose(res.torque_offset, d, rtol=1e-10, atol=1e-10, err_msg=where)
        np.testing.assert_array_equal(ctrl.torque_offset, res.torque_offset, err_msg=where)
        # The inner controller saw U_N - d and, on a chained cycle, the model at (x, u_prev + d).
        d_c = res.torque_offset
        if event == "C":
            ref = twin.compute(dx, U - d_c, x=x, u_prev=u + d_c)
        else:
            ref = twin.compute(dx, U - d_c, model=model, **given)
        np.testing.assert_array_equal(res.du, ref.du - d_c, err_msg=where)
        assert (res.status, res.alpha, res.beta) == (ref.status, ref.alpha, ref.beta), where
    # Every chained cycle but the first after a start or a break updated the estimate.
    assert updates == sum(1 for a, b in zip(script, script[1:]) if a + b == "CC")


# Cycles before the chained ones that leave the estimate at 0 and break the chain (or never start it).
PREFIXES = {"chain-then-break": "CB", "break-first": "B", "two-breaks": "CBB", "break-chain-break": "BCB"}


@pytest.mark.parametrize("prefix", PREFIXES.values(), ids=PREFIXES.keys())
@pytest.mark.parametrize("brk", BREAKS.keys())
def test_after_a_break_the_estimates_are_those_of_a_fresh_observer_fed_the_cycles_after_it(arm, la, brk, prefix):
    """The estimate depends on the observer's state alone (d and the stored
    measurement), not on the inner controller's: with d still 0 at the break,
    every later estimate equals, bit for bit, that of a fresh OffsetFree fed
    only the chained cycles after the break."""
    cycles = _plant_cycles(arm, seed=11, n=len(prefix) + 8)
    ctrl = _make("lmt", arm, la, "c", offset_free=True)
    for event, (dx, U, x, u) in zip(prefix, cycles):
        if event == "C":
            ctrl.compute(dx, U, x=x, u_prev=u)
        else:
            given = {k: v for k, v in (("x", x), ("u_prev", u)) if k in BREAKS[brk]}
            ctrl.compute(dx, U, model=arm.linearize(x, u), **given)
    np.testing.assert_array_equal(ctrl.torque_offset, np.zeros(2))
    fresh = _make("lmt", arm, la, "python", offset_free=True)  # the other backend: its inner state differs too
    for i, (dx, U, x, u) in enumerate(cycles[len(prefix) :]):
        a = ctrl.compute(dx, U, x=x, u_prev=u)
        b = fresh.compute(dx, U, x=x, u_prev=u)
        np.testing.assert_array_equal(a.torque_offset, b.torque_offset, err_msg=f"cycle {i} after the break")
    assert np.abs(a.torque_offset).max() > 1.0  # the observer ran: 7 updates towards D_TRUE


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


# ==================================================================== 7. a bool inside a nested list
A_OK = np.eye(4) + np.array([[0, 0.01, 0, 0], [0.4, 0, 0, 0], [0, 0, 0, 0.01], [0, 0, 0.4, 0]])
B_OK = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])
BOOLS = {"True": True, "False": False, "np.True_": np.True_, "np.False_": np.False_}


def _good(seed: int, n: int):
    """Seeded chained cycles near the torque limits: (dx, U, X, x, u)."""
    rng = np.random.default_rng(seed)
    x, u = np.array([0.5, 0.3, -0.4, 0.2]), np.array([60.0, -8.0])
    out = []
    for _ in range(n):
        dx = rng.normal(scale=[0.05, 0.8, 0.05, 0.6])
        U = np.clip(u + rng.normal(scale=4.0, size=(N, 2)), -0.97 * U_MAX, 0.97 * U_MAX)
        X = np.tile(x, (N, 1)) + rng.normal(scale=0.01, size=(N, 4))
        out.append((dx, U, X, x.copy(), u.copy()))
        x = x + rng.normal(scale=[0.01, 0.05, 0.01, 0.05])
        u = np.clip(U[0] + rng.normal(scale=3.0, size=2), -U_MAX, U_MAX)
    return out


def _with_bool(arr: np.ndarray, index: tuple, value, rows_as: str):
    """``arr`` as nested lists (or a list of ndarray rows) with a bool at ``index``.
    Its value as numpy would read it is within the contract, so only the kind refuses it."""
    if rows_as == "lists":
        out = arr.tolist()
        if arr.ndim == 1:
            out[index[0]] = value
        else:
            out[index[0]][index[1]] = value
        return out
    # a list of rows, the bool's row an ndarray of bools (np.asarray makes the whole a float array)
    rows = [r.copy() for r in arr]
    rows[index[0]] = np.array([bool(v) for v in arr[index[0]]])
    rows[index[0]][index[1]] = bool(value)
    return rows


def _positions(shape):
    """Every entry of a small array; the first, second, middle and last rows of a window."""
    if len(shape) == 1:
        return [(i,) for i in range(shape[0])]
    rows = range(shape[0]) if shape[0] <= 4 else sorted({0, 1, shape[0] // 2, shape[0] - 1})
    return [(r, c) for r in rows for c in range(shape[1])]


def _refused_calls(dx, U, X, x, u):
    """(argument, label, args, kwargs): a bool inside each array argument of compute."""
    model = (A_OK, B_OK)
    calls = []
    for (_, bval), rows_as in [(b, "lists") for b in BOOLS.items()] + [(("True", True), "ndarray-rows")]:
        for p in _positions(U.shape):
            calls.append(("u_nominal", (dx, _with_bool(U, p, bval, rows_as)), {"x": x, "u_prev": u}))
        for p in _positions(X.shape):
            calls.append(("x_nominal", (dx, U), {"x": x, "u_prev": u, "x_nominal": _with_bool(X, p, bval, rows_as)}))
        for p in _positions(A_OK.shape):
            calls.append(("A", (dx, U), {"model": (_with_bool(A_OK, p, bval, rows_as), B_OK)}))
        for p in _positions(B_OK.shape):
            calls.append(("B", (dx, U), {"model": (A_OK, _with_bool(B_OK, p, bval, rows_as))}))
        if rows_as == "lists":  # the flat ones, as lists
            for p in _positions((4,)):
                calls.append(("dx", (_with_bool(dx, p, bval, rows_as), U), {"x": x, "u_prev": u}))
                calls.append(("x", (dx, U), {"x": _with_bool(x, p, bval, rows_as), "u_prev": u}))
                calls.append(("dx", (_with_bool(dx, p, bval, rows_as), U), {"model": model}))
            for p in _positions((2,)):
                calls.append(("u_prev", (dx, U), {"x": x, "u_prev": _with_bool(u, p, bval, rows_as)}))
        # the model as a tuple of tuples, and as a state-space object (.A, .B, dt) holding lists
        A_t = tuple(tuple(r) for r in _with_bool(A_OK, (3, 1), bval, "lists"))
        calls.append(("A", (dx, U), {"model": (A_t, B_OK)}))
        ss = SimpleNamespace(A=A_OK, B=_with_bool(B_OK, (2, 0), bval, rows_as), dt=T)
        calls.append(("B", (dx, U), {"model": ss}))
    return calls


def _pair(model):
    if model is None:
        return None, None
    return (model.A, model.B) if isinstance(model, SimpleNamespace) else model


def _as_read(value):
    """What numpy would make of the refused input (the bool read as 0.0 or 1.0)."""
    return np.asarray(value, dtype=float)


def test_every_refused_input_is_within_the_contract_once_numpy_has_read_it():
    """The oracle's premise: each refused input is finite, of the right shape and inside its bound
    once numpy has turned its bool into a number -- only its kind makes it wrong."""
    dx, U, X, x, u = _good(1, 1)[0]
    shapes = {"u_nominal": (N, 2), "x_nominal": (N, 4), "A": (4, 4), "B": (4, 2), "dx": (4,), "x": (4,), "u_prev": (2,)}
    calls = _refused_calls(dx, U, X, x, u)
    assert len(calls) == 306
    for argument, args, kwargs in calls:
        value = {
            "dx": args[0],
            "u_nominal": args[1],
            "x_nominal": kwargs.get("x_nominal"),
            "x": kwargs.get("x"),
            "u_prev": kwargs.get("u_prev"),
            "A": _pair(kwargs.get("model"))[0],
            "B": _pair(kwargs.get("model"))[1],
        }[argument]
        arr = _as_read(value)
        assert arr.shape == shapes[argument] and np.isfinite(arr).all() and np.abs(arr).max() <= 100.0


@pytest.mark.parametrize("offset_free", [False, True], ids=["plain", "offset-free"])
@pytest.mark.parametrize("backend", ["python", "c"])
@pytest.mark.parametrize("name", ["lq", "lm", "lmt", "mpc"])
def test_a_bool_inside_a_nested_list_is_refused_and_changes_no_state(arm, la, name, backend, offset_free):
    ctrl = _make(name, arm, la, backend, offset_free)
    twin = _make(name, arm, la, backend, offset_free)
    good = _good(47, 4)
    refused = 0
    for i, (dx, U, X, x, u) in enumerate(good):
        a = ctrl.compute(dx, U, x=x, u_prev=u, x_nominal=X)
        b = twin.compute(dx, U, x=x, u_prev=u, x_nominal=X)
        _same(a, b, f"cycle {i}")
        ga, gb = ctrl.gains(), twin.gains()
        np.testing.assert_array_equal(ga.K_lq, gb.K_lq)
        pa, pb = ctrl.prediction(), twin.prediction()
        np.testing.assert_array_equal(pa.du, pb.du)
        np.testing.assert_array_equal(pa.dx, pb.dx)
        if i == len(good) - 1:
            break
        for argument, args, kwargs in _refused_calls(*good[i + 1]):
            with pytest.raises(InputError, match=r"must be real numbers") as info:
                ctrl.compute(*args, **kwargs)
                pytest.fail(f"cycle {i}: a bool inside {argument} was accepted ({kwargs.keys()})")
            assert info.value.argument == argument
            refused += 1
    assert refused == 3 * 306
    if offset_free:
        assert np.any(ctrl.torque_offset != 0.0)  # the observer was running


@pytest.mark.parametrize("name", ["lm", "lmt"])
def test_a_bool_inside_a_window_that_is_read_is_refused(arm, la, name):
    """With state bounds LM and LMT read x_nominal (and always u_nominal): a
    bool in a row they read is refused, not read as 1.0 into a constraint.
    (Python backend: no C cycle is built for a state-bounded layout.)"""
    cfg = ControllerConfig(x_min=[-np.inf, -3.0, -np.inf, -3.0], x_max=[np.inf, 3.0, np.inf, 3.0])
    ctrl, fresh = (CLASSES[name](cfg, arm=arm, linalg=la, backend="python") for _ in range(2))
    (dx, U, X, x, u), (dx2, U2, X2, x2, u2) = _good(5, 2)
    _same(ctrl.compute(dx, U, x=x, u_prev=u, x_nominal=X), fresh.compute(dx, U, x=x, u_prev=u, x_nominal=X), "first")
    for p in _positions(X2.shape):
        with pytest.raises(InputError, match=r"^x_nominal must be real numbers"):
            ctrl.compute(dx2, U2, x=x2, u_prev=u2, x_nominal=_with_bool(X2, p, True, "lists"))
        with pytest.raises(InputError, match=r"^u_nominal must be real numbers"):
            ctrl.compute(dx2, _with_bool(U2, (p[0], p[1] % 2), False, "lists"), x=x2, u_prev=u2, x_nominal=X2)
    _same(
        ctrl.compute(dx2, U2, x=x2, u_prev=u2, x_nominal=X2),
        fresh.compute(dx2, U2, x=x2, u_prev=u2, x_nominal=X2),
        "after the refusals",
    )
