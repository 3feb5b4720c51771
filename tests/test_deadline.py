"""The deadline (issue 11): every QP solve capped by what the cycle's budget pays for.

Expectations come from the documented rule, worked out here by hand: a budget
of ``int(deadline_us * 1000) - 100000`` ns, ``100 + 20 m`` ns per ADMM
iteration of an instance with m constraint rows (LMT, N = 50: the compact
instance has 12 + 3 rows, the full one 100 + 3), and from the oracle QP of
tests/oracles (an independent build of each cycle's problem).
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles.interpolation import Model, build_qp, next_tail, theta_of
from test_controllers_qp import random_instance

from robotmpc.control import LMT, ControllerConfig, ControlStatus

N = 50
# deadline 400 us: budget 300000 ns; full: 300000 // 2160 = 138 iterations; compact: 300000 // 400 = 750.
TIGHT, FULL_CAP, COMPACT_CAP = 400.0, 138, 750
D = ControlStatus.DEADLINE_FALLBACK


def _instances(arm, cfg, n, seed):
    rng = np.random.default_rng(seed)
    return [random_instance(rng, arm, cfg) for _ in range(n)]


def _instance_of(ctrl):
    """The C cycle's QP instance of its last cycle (1 compact, 2 full), read now."""
    return int(ctrl._cycle.last.qp_instance) if getattr(ctrl, "_cycle", None) is not None else None


def _second_cycles(ctrl, cfg, instances, first=None):
    """Reset, two cycles per instance; the second's result, its oracle QP and
    its QP instance (``first``: a list that gets the first cycles' results)."""
    out = []
    for (A1, B1), (A2, B2), dx1, dx2, U1, U2 in instances:
        ctrl.reset()
        r1 = ctrl.compute(dx1, U1, model=(A1, B1))
        if first is not None:
            first.append(r1)
        M1, M2 = Model(A1, B1, cfg), Model(A2, B2, cfg)
        q1 = build_qp(M1, "lmt", dx1, U1)
        r2 = ctrl.compute(dx2, U2, model=(A2, B2))
        out.append((r2, build_qp(M2, "lmt", dx2, U2, tail=next_tail(M1, "lmt", q1, r1)), _instance_of(ctrl)))
    return out


@pytest.fixture(scope="module")
def tight_runs(arm, la):
    cfg = ControllerConfig(horizon=N, deadline_us=TIGHT)
    inst = _instances(arm, cfg, 250, 77)
    return {be: _second_cycles(LMT(cfg, arm=arm, linalg=la, backend=be), cfg, inst) for be in ("python", "c")}, cfg


def test_both_backends_cut_at_the_same_iteration_and_fall_back_alike(tight_runs):
    """Same status, iterations and command. A polished answer agrees to 1e-7
    N m (issue 10's bound); an ADMM iterate cut short carries the roundoff of
    the two OSQP builds (embedded and Python: measured 1.1e-7 in alpha, 5.7e-6
    N m in du on instance 161), so those are held to issue 10's 1e-6 on
    alpha and beta."""
    runs, _ = tight_runs
    fallbacks = 0
    for (a, _, _), (b, _, _) in zip(runs["python"], runs["c"]):
        assert a.status is b.status and a.solver_status == b.solver_status and a.qp_iterations == b.qp_iterations
        if a.status is D:
            fallbacks += 1
            assert abs(a.alpha - b.alpha) <= 1e-6 and abs(a.beta - b.beta) <= 1e-6
        else:
            np.testing.assert_allclose(b.du, a.du, rtol=0, atol=1e-7)
    assert fallbacks >= 3  # the tight deadline really cuts


def test_no_solve_runs_past_its_cap(tight_runs):
    runs, _ = tight_runs
    full = 0
    for r, _, inst in runs["c"]:
        cap = FULL_CAP if inst == 2 else COMPACT_CAP
        assert r.qp_iterations <= cap
        full += inst == 2 and r.qp_iterations == FULL_CAP
    assert full >= 3  # the full instance's cap is reached, exactly


def test_a_fallback_command_is_checked(tight_runs):
    """The command of a deadline-fallback cycle meets the horizon rows
    whenever a pure candidate does (the oracle's rows, not the controller's),
    and never violates them more than the least-violating pure candidate."""
    runs, cfg = tight_runs
    tol = cfg.osqp.constraint_tol
    seen = 0
    for r, q, _ in runs["python"] + runs["c"]:
        if r.status is not D:
            continue
        seen += 1
        assert np.isfinite(r.du).all()
        th = theta_of("lmt", r)
        vertices = [np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 1.0])]
        best = min(q.violation(v) for v in vertices)
        assert q.violation(th) <= max(best, 0.0) + tol
        assert abs(r.max_violation - q.violation(th)) <= 1e-9 * max(1.0, q.violation(th))
    assert seen >= 6


def test_the_deadline_changes_only_the_cycles_it_cuts(arm, la):
    """Against the same cycles without a deadline: every cycle the deadline
    did not cut is bit for bit the same; the others are deadline-fallback."""
    free = ControllerConfig(horizon=N, deadline_us=1e7)
    tight = ControllerConfig(horizon=N, deadline_us=TIGHT)
    inst = _instances(arm, free, 250, 77)
    a1, b1 = [], []
    a = _second_cycles(LMT(free, arm=arm, linalg=la, backend="c"), free, inst, a1)
    b = _second_cycles(LMT(tight, arm=arm, linalg=la, backend="c"), tight, inst, b1)
    cut = same = 0
    for (ra, _, ia), (rb, _, _), _fa, fb in zip(a, b, a1, b1):
        if fb.status is D:
            continue  # the second cycle continues another plan
        cap = FULL_CAP if ia == 2 else COMPACT_CAP
        if rb.status is D:
            cut += 1
            assert ra.qp_iterations >= cap
        elif ra.qp_iterations < cap:
            same += 1
            np.testing.assert_array_equal(ra.du, rb.du)
            assert ra.status is rb.status
    assert cut >= 2 and same >= 200


def test_the_clock_guard_skips_a_solve_once_the_cycle_is_late(arm, la, monkeypatch):
    """deadline_clock: a cycle whose clock is past the deadline starts no
    solve (Python pipeline, its clock made to jump 150 us per reading: the
    rows, at the 5th reading, still fit with their cost of one step; the QP's
    reading is the 7th). Every other phase: tests/test_cycle_c_clock_guard.py."""
    import robotmpc.control.answer as answer
    import robotmpc.control.base as base
    import robotmpc.control.interpolation as interp

    cfg = ControllerConfig(horizon=N, deadline_clock=True)
    ctrl = LMT(cfg, arm=arm, linalg=la, backend="python")
    inst = _instances(arm, cfg, 40, 79)
    t = [0]

    def late_clock():
        t[0] += 150_000
        return t[0]

    for module in (interp, base, answer):
        monkeypatch.setattr(module, "_clock", late_clock)
    res = [r for r, _, _ in _second_cycles(ctrl, cfg, inst)]
    skipped = [r for r in res if r.solver_status.startswith("OSQP_TIME_LIMIT_REACHED")]
    assert len(skipped) >= 10 and all(r.status is D and r.qp_iterations == 0 for r in skipped)
    assert all(r.deadline_phase == "qp" for r in skipped)
    assert all(r.deadline_phase in ("", "qp") for r in res)  # no other phase was late
    assert ControllerConfig().deadline_clock is False  # off by default: results reproduce


@pytest.mark.parametrize(
    "value, message",
    [(100.0, r"deadline_us must be >= 150"), (True, "real number"), (2e7, r"deadline_us must be <= 1e\+07")],
)
def test_the_deadline_is_checked(value, message):
    with pytest.raises(ValueError, match=message):
        ControllerConfig(deadline_us=value)
    with pytest.raises(ValueError, match="deadline_clock must be a bool"):
        ControllerConfig(deadline_clock=1)


def test_the_solves_of_one_cycle_share_one_budget(arm, la):
    """Every OSQP call of a cycle (solve, refine, soft solve) gets the cap
    that what is left of the budget pays for, by hand: (300000 ns - what the
    cycle's earlier calls spent) // (100 + 20 m)."""
    cfg = ControllerConfig(horizon=N, deadline_us=TIGHT, policy="soft")
    ctrl = LMT(cfg, arm=arm, linalg=la, backend="python")
    calls = []

    def spy(qp):
        solve, refine = qp.solve, qp.refine

        def s(*data, max_iter=None):
            r = solve(*data, max_iter=max_iter)
            calls.append((max_iter, r.iterations, 100 + 20 * qp.m))
            return r

        def f(eps=1e-10, max_iter=None):
            r = refine(eps, max_iter=max_iter)
            calls.append((max_iter, r.iterations, 100 + 20 * qp.m))
            return r

        qp.solve, qp.refine = s, f

    for qp in ctrl._qp_instances():
        spy(qp)
    several = 0
    for (A1, B1), (A2, B2), dx1, dx2, U1, U2 in _instances(arm, cfg, 800, 80):
        ctrl.reset()
        for dx, U, model in ((dx1, U1, (A1, B1)), (dx2, U2, (A2, B2))):
            calls.clear()
            ctrl.compute(dx, U, model=model)
            left = 300_000
            for cap, iters, per in calls:
                assert cap == left // per and iters <= cap
                left -= iters * per
            assert left >= 0
            several += len(calls) >= 2 and calls[0][1] > 0
    assert several >= 3  # cycles with a second call after a first that spent something
