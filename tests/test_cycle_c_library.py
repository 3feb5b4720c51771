"""The generated C cycle of LM and LMT against the Python pipeline off the paper's runs (issue 10).

What the C library does with what it is handed, and with itself: a
non-finite model or window refused by both backends (the context still
usable), a Riccati the cold doubling cannot converge (an error in both) or
solves only warm, the largest mean-level factor without scipy, contexts
sharing a library independent of each other, `reset` equal to a fresh
context, LQ in the default library whatever the layout, and a layout that
was not built falling back to the Python pipeline with a warning. The paper's
runs and the layouts built for the comparison: tests/test_cycle_c_equivalence.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_cycle_c_equivalence import OPT, _run

from robotmpc.control import LMT, LQ, ControllerConfig
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.model.contract import InputError
from robotmpc.sim.simulation import simulate


@pytest.mark.parametrize("which", ["A", "B"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_model_is_refused_by_both_backends_naming_it(arm, which, bad):
    A = np.eye(4) + 0.01 * np.eye(4, k=1)
    B = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])
    model = {"A": A.copy(), "B": B.copy()}
    model[which][1, 1] = bad
    for backend in ("python", "c"):
        ctrl = LMT(arm=arm, backend=backend)
        with pytest.raises(ValueError, match=f"^{which} contains NaN or inf"):
            ctrl.compute(np.full(4, 0.1), np.zeros((50, 2)), model=(model["A"], model["B"]))
        ok = ctrl.compute(np.full(4, 0.1), np.zeros((50, 2)), model=(A, B))  # still usable
        assert ok.status in OPT


def test_a_non_finite_window_is_refused_in_c_and_the_context_stays_usable(arm):
    c = LMT(arm=arm, backend="c")
    x, u, dx = np.array([0.3, 0.1, -0.4, 0.2]), np.array([30.0, 5.0]), np.array([0.05, 0.8, -0.05, 0.6])
    U = np.tile([85.0, 14.0], (50, 1))
    first = c.compute(dx, U, x=x, u_prev=u)
    c.reset()
    bad = U.copy()
    bad[49, 1] = np.inf
    with pytest.raises(ValueError, match="^u_nominal contains NaN or inf"):
        c.compute(dx, bad, x=x, u_prev=u)
    again = c.compute(dx, U, x=x, u_prev=u)
    np.testing.assert_array_equal(again.du, first.du)
    assert (again.status, again.alpha, again.beta) == (first.status, first.alpha, first.beta)


# q1's mode is uncontrollable at 0.99999 per period: 2^16 doubled terms
# still leave 0.99999^65536 ~ 0.5 of it (stabilisable: scipy solves it).
SLOW = np.diag([0.99999, 0.9, 1.0, 0.95]) + np.diag([0.0, 0.0, 0.01], k=1)
A_OK = np.eye(4) + np.array([[0, 0.01, 0, 0], [0.4, 0, 0, 0], [0, 0, 0, 0.01], [0, 0, 0.4, 0]])
B_OK = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])


def _both(arm, la, models):
    U = np.tile([80.0, 13.0], (50, 1))
    py, c = LMT(arm=arm, linalg=la, backend="python"), LMT(arm=arm, linalg=la, backend="c")
    paths = []
    for model, dx in models:
        a, b = py.compute(dx, U, model=model), c.compute(dx, U, model=model)
        assert b.status is a.status
        np.testing.assert_allclose(b.du, a.du, rtol=0, atol=1e-7)
        assert (b.alpha, b.beta) == pytest.approx((a.alpha, a.beta), abs=1e-6)
        assert (b.gains_path, b.newton_steps) == (a.gains_path, a.newton_steps)
        paths.append(b.gains_path)
    return (py, c), paths


def test_a_riccati_the_cold_doubling_cannot_converge_is_an_error_in_both_backends(arm, la):
    """A mode with a time constant of minutes and a hundredth of the control
    authority: the warm start's gain does not stabilise it and the cold
    doubling leaves its indicator large after its bounded steps. Both
    backends refuse the cycle with the contract's error naming the model
    (no scipy in the cycle),
    leave the warm start as it was, and go on warm afterwards."""
    weak = (SLOW, 0.01 * B_OK)
    U = np.tile([80.0, 13.0], (50, 1))
    (py, c), paths = _both(arm, la, (((A_OK, B_OK), np.full(4, 0.3)),))
    kept = c._cycle.warm_p
    for ctl in (py, c):
        with pytest.raises(InputError, match="^model .*the Riccati solver did not converge in its 20"):
            ctl.compute(np.full(4, 0.2), U, model=weak)
    np.testing.assert_array_equal(c._cycle.warm_p, kept)
    np.testing.assert_array_equal(py._P_warm, kept)
    a, b = (ctl.compute(np.full(4, 0.3), U, model=(A_OK, B_OK)) for ctl in (py, c))
    np.testing.assert_allclose(b.du, a.du, rtol=0, atol=1e-7)
    assert paths == ["cold"] and a.gains_path == b.gains_path == "warm"


def test_a_slow_mode_the_cold_doubling_cannot_converge_is_solved_warm(arm, la):
    """The same slow mode with the authority intact: from the last cycle's P
    the Newton steps' direct Stein solves do not depend on how slow a mode
    is, so both backends take it warm; from cold (a fresh controller) both
    stop with the error."""
    before = la.fallbacks
    _, paths = _both(arm, la, (((A_OK, B_OK), np.full(4, 0.3)), ((SLOW, B_OK), np.full(4, 0.2))))
    assert paths == ["cold", "warm"]
    U = np.tile([80.0, 13.0], (50, 1))
    for backend in ("python", "c"):
        with pytest.raises(InputError, match="^model .*the Riccati solver did not converge"):
            LMT(arm=arm, linalg=la, backend=backend).compute(np.full(4, 0.2), U, model=(SLOW, B_OK))
    assert la.fallbacks == before  # scipy was never called


def test_the_largest_mean_level_factor_runs_without_scipy_on_both_backends(arm, la):
    """ml_factor = 1e6, the largest allowed: the mean-level closed loop is
    slow (spectral radius up to 0.99983 on the paper runs), and its doubling
    solves converge within their bounded steps, so lmt-late flies to its end
    on both backends alike and no solve falls back to scipy."""
    base = next(s for s in paper_scenarios() if s.name == "lmt-late")
    sc = dataclasses.replace(base, controller_config=dataclasses.replace(base.controller_config, ml_factor=1e6))
    before = la.fallbacks
    runs = {b: _run(arm, la, sc, b)[0] for b in ("python", "c")}
    assert la.fallbacks == before
    py, c = runs["python"], runs["c"]
    assert c.trace.status == py.trace.status and "infeasible-recovered" in py.trace.status
    np.testing.assert_allclose(c.trace.u_command, py.trace.u_command, rtol=0, atol=1e-7)
    assert c.summary.J == pytest.approx(py.summary.J, rel=1e-8)


def test_contexts_sharing_a_library_are_independent(arm, la):
    """Two LMT controllers of one layout (one library, one OSQP workspace in
    C) flying two scenarios in alternating cycles give bit for bit what each
    gives flying alone; a third with other weights does not disturb them."""
    late, early = (next(s for s in paper_scenarios() if s.name == n) for n in ("lmt-late", "lmt-early"))
    alone = [_run(arm, la, sc, "c")[0] for sc in (late, early)]
    from robotmpc.sim.simulation import ClosedLoop

    other = LMT(ControllerConfig(Q=np.diag([3000.0, 40.0, 1000.0, 10.0])), arm=arm, backend="c")
    loops = [
        ClosedLoop(
            arm,
            LMT(sc.controller_config, arm=arm, backend="c"),
            sc.trajectory,
            sc.disturbance,
            sc.duration,
            sc.stability,
        )
        for sc in (late, early)
    ]
    k = 0
    while not all(lp.done for lp in loops):
        for lp in loops:
            if not lp.done:
                lp.step()
        other.compute(np.full(4, 0.3), np.tile([80.0, 13.0], (50, 1)), x=np.zeros(4), u_prev=np.zeros(2))
        k += 1
    for lp, ref in zip(loops, alone):
        res = lp.result()
        assert res.trace.status == ref.trace.status
        np.testing.assert_array_equal(res.trace.u_command, ref.trace.u_command)
        assert res.summary.J == ref.summary.J


@pytest.mark.parametrize(
    "backend, polish", [("c", True), ("python", True), ("python", False)], ids=["c", "python", "python-unpolished"]
)
def test_reset_equals_a_fresh_controller_bit_for_bit(arm, la, backend, polish):
    """After a whole run, reset gives a fresh controller's run bit for bit. On the Python
    backend that needs OSQP's instances set up anew. Polished answers are the active set's
    exact point whatever iterate OSQP started from, so a reset that kept the last run's
    iterate would pass on them: the unpolished run is the one where OSQP's history shows
    (the bundled C layouts polish, so that run is the Python backend's)."""
    sc = next(s for s in paper_scenarios() if s.name == "lmt-late")
    cfg = sc.controller_config
    cfg = dataclasses.replace(cfg, osqp=dataclasses.replace(cfg.osqp, polish=polish))

    def run(ctrl):
        return simulate(arm, ctrl, sc.trajectory, sc.disturbance, sc.duration, sc.stability)

    used = LMT(cfg, arm=arm, linalg=la, backend=backend)
    first = run(used)
    assert first.trace.status.count("optimal-constrained") >= 3  # the QP ran before the reset
    used.reset()
    if backend == "c":
        assert used._cycle.tail is None
    again = run(used)
    fresh = run(LMT(cfg, arm=arm, linalg=la, backend=backend))
    np.testing.assert_array_equal(again.trace.u_command, fresh.trace.u_command)
    assert again.trace.status == fresh.trace.status and again.summary.J == fresh.summary.J


def test_lq_in_any_layout_runs_in_the_default_library(arm):
    """LQ ignores horizon and policy: no library per layout for it."""
    a = LQ(ControllerConfig(horizon=7, policy="soft"), arm=arm, backend="c")
    b = LQ(arm=arm, backend="c")
    x, u, dx = np.array([0.3, 0.1, -0.4, 0.2]), np.array([30.0, 5.0]), np.array([0.05, 0.8, -0.05, 0.6])
    np.testing.assert_array_equal(a.compute(dx, x=x, u_prev=u).du, b.compute(dx, x=x, u_prev=u).du)
    assert a._cycle.prefix == b._cycle.prefix


def test_a_layout_that_was_not_built_warns_with_the_way_to_build_it_and_runs_python(arm, la):
    """The default backend is C; a layout with no build says so once, names
    how to build it and runs the reference pipeline (the same answers)."""
    cfg = ControllerConfig(horizon=9)
    with pytest.warns(RuntimeWarning, match=r"lmt: no C cycle is built .*horizon 9.*build_cycle"):
        ctrl = LMT(cfg, arm=arm, linalg=la)
    assert ctrl.backend == "python" and ctrl._cycle is None
    ref = LMT(cfg, arm=arm, linalg=la, backend="python")
    x, u, dx = np.array([0.3, 0.1, -0.4, 0.2]), np.array([80.0, 13.0]), np.array([0.05, 0.8, -0.05, 0.6])
    U = np.tile(u, (9, 1))
    np.testing.assert_array_equal(ctrl.compute(dx, U, x=x, u_prev=u).du, ref.compute(dx, U, x=x, u_prev=u).du)
