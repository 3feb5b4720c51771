"""Loop behaviours an audit's own mutants broke with the whole suite green (issue 33, item 4).

4. Offset-free tracking across a cycle that does not chain (``model=`` without
   both ``x`` and ``u_prev``): the estimate is left as it was and the chain
   breaks, so the next chained cycle does not update either (there is no
   previous measurement to predict from). Oracle: the observer equation of
   robotmpc/control/offset_free.py's docstring, ``d <- clip(d + gain B^+ (x_k -
   F(x_{k-1}, u_{k-1} + d)))``, computed here with numpy's pseudo-inverse, and
   a twin of the inner controller fed by hand the shifted inputs the docstring
   says the wrapper hands it.

The helpers of the loop (`_make`, `_same`) and item 4's observer by hand are
shared with items 5-7: tests/test_pinned_supervisor_behaviours.py (the
supervisor's fault count, a glitch at k = 0) and tests/test_pinned_bool_inputs.py
(a bool inside a nested list).
"""

from __future__ import annotations

import numpy as np
import pytest

from robotmpc.control import LM, LMT, LQ, ControllerConfig, ControlResult, OffsetFree
from robotmpc.control.mpc import MPC
from robotmpc.experiments.scenarios import paper_scenarios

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
