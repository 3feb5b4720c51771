"""Branches of the C cycle no other test pins (issue 33, items 1, 2, 3, 13, 14).

Each test drives the generated C cycle (robotmpc/native/csrc/) into one
branch and checks it against an oracle that is not the code under test. All
inputs are seeded; the numbers below were measured with these seeds.

1. ``test_a_bound_broken_only_by_the_last_predicted_state_is_seen_by_the_c``
   (LM, LMT): a state-bounded layout (horizon 12, both rates bounded), 25
   seeded cases each whose LQ plan (scipy's DARE gain, rolled out in numpy)
   keeps every input row and every state row of x_1 .. x_11 by 0.1 or more
   and misses one rate bound of x_12 alone (``X_nominal`` chosen so), all
   checked by hand. The C cycle must not return the LQ plan: same status
   and command as the Python pipeline, and, where the oracle QP
   (tests/oracles, independent of the pipeline) is strictly feasible (50 of
   50 cases; at least 20 of 25 asserted), optimal-constrained, meeting the
   last row and costing the exact optimum (1e-6). The same cases kept inside
   that bound by the same margin are the LQ plan on both backends.
2. ``test_a_recovery_takes_the_cost_minimum_strictly_inside_its_segment``:
   OSQP capped at one iteration, 150 seeded 8-cycle histories whose
   deviation alternates between two sizes, so that OSQP's iterate often
   lands outside the simplex and the recovery searches the segments from
   each feasible vertex towards the clipped iterate. The recovery is redone
   by hand on the oracle QP from the Python pipeline's OSQP iterate: the
   ratio test, the minimiser ``t* = -(f + H v)'d / d'H d`` of the cost
   along the segment, the cheapest candidate; both backends must give that
   point (1e-6) in every recovery the hand rule decides unambiguously (459
   measured, 300 asserted). In 9 of them (at least 6 asserted; 10 to 13 with
   other seeds) the point is strictly inside its segment
   (``0.02 < t* < s - 0.02``), where a wrong curvature rule no longer gives
   the bound's point.
3. ``test_the_c_clock_guard_skips_every_solve_once_the_cycle_is_late``:
   ``deadline_clock`` on the C backend, whose cycle reads CLOCK_MONOTONIC
   itself: a child process runs with an LD_PRELOAD shim (compiled here)
   whose ``clock_gettime`` advances a fixed step per reading while the test
   asks it to. Four families (LMT and LM saturate, LMT soft, LMT rollout of
   every constrained cycle), 25 seeded two-cycle instances each. At 2 ms per
   reading the C starts no main QP solve, no soft solve and ranks no rollout
   candidate (deadline-fallback with no iteration: 22, 21, 32 and 32 of the
   50 cycles), exactly as the Python pipeline under the same late clock
   (monkeypatched): same status, solver status, iterations, command. With
   deadline_clock off that clock changes nothing, and a clock of 50 us per
   reading (at most 9 readings before the C's last check: 0.45 ms, under
   the 1 ms deadline) changes nothing either: both bit for bit as the plain
   clock with the flag off.
13. ``test_two_contexts_of_one_lmt_layout_alternating_each_equal_itself_alone``:
   two seeded 40-cycle histories on the default layout (the QP solved: 16
   and 15 cycles optimal-constrained) and on the one-iteration layout (16
   and 16 cycles recovered from OSQP's iterate, which carries over from
   cycle to cycle); at least 30 % asserted. Two contexts run them in
   alternating cycles; each equals itself run alone, bit for bit (command,
   split, cost, violation, status, solver status, iterations, tail).
14. ``test_a_singular_r_is_refused_by_the_c_and_changes_nothing``: past the
   config's own check, exactly singular PSD weights (diag(1, 0), diag(0,
   0.1), zero, [[1, 2], [2, 4]] and 20 seeded rank-1 ``s v v'`` with s a
   power of 4, whose Cholesky pivot is exactly 0; det 0 checked in exact
   rational arithmetic) are refused by the C for LQ, LM and LMT; a context
   running QP cycles across the refused creates equals a twin that saw
   none, and one created after them equals a fresh one. R at the config's
   documented bounds (eigenvalues 1e-6, condition 1e8) is accepted by the C
   as by the config. ``test_an_exactly_singular_r_with_a_rounded_pivot_is_refused_by_the_c``:
   ``s v v'`` with s = 2 * 4^k is exactly singular too, but its pivot rounds
   positive (4.4e-16 for [[2, 2], [2, 2]]); the C accepted it until its check
   asked every pivot for half of max(1e-6, max R_ii / 1e8), the least pivot
   an R inside the contract has. ``test_an_r_outside_the_contracts_conditioning_is_refused_by_the_c``:
   diag(1, 1e-300) and others the config refuses, refused by the C too.

About 12 s for the module once the two layouts it borrows from
tests/test_cycle_c_equivalence.py are built (in the background from the
session's start, about 15 s).
"""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from conftest import background_job, random_arm_point
from oracles.interpolation import Model, build_qp, next_tail, theta_of
from oracles.lq import dare_gain
from test_controllers_qp import random_dx, random_instance, random_U
from test_cycle_c_equivalence import bounded_soft_config, one_iteration_config

from robotmpc import ArmParams
from robotmpc.control import LM, LMT, ControllerConfig, ControlStatus
from robotmpc.control.cycle_c import CCycle
from robotmpc.problem.layout import TIE_REL

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
OPT_C = ControlStatus.OPTIMAL_CONSTRAINED
OPT_U = ControlStatus.OPTIMAL_UNCONSTRAINED
D = ControlStatus.DEADLINE_FALLBACK


# The two layouts of tests/test_cycle_c_equivalence.py (built there in the
# background from the session's start; importing that module registers the jobs).
@pytest.fixture(scope="module")
def bounded_soft(request, arm):
    """Horizon 12, state bounds on both rates, the soft policy."""
    assert arm.params == ArmParams()
    return bounded_soft_config(), background_job(request, "bounded_soft")


@pytest.fixture(scope="module")
def one_iteration(request, arm):
    """OSQP capped at one iteration: every QP is cut, the recovery decides."""
    assert arm.params == ArmParams()
    return one_iteration_config(), background_job(request, "one_iteration")


def _same(a, b) -> None:
    """Two results of the same cycle, bit for bit."""
    np.testing.assert_array_equal(a.du, b.du)
    assert (a.alpha, a.beta, a.cost) == (b.alpha, b.beta, b.cost)
    assert a.max_violation == b.max_violation or (np.isnan(a.max_violation) and np.isnan(b.max_violation))
    assert (a.status, a.solver_status, a.qp_iterations) == (b.status, b.solver_status, b.qp_iterations)
    assert (a.gains_path, a.newton_steps) == (b.gains_path, b.newton_steps)


# ------------------------------------------------- 1. the last state row
def _plan(A, B, Q, R, dx, n):
    """A plan by scipy's DARE gain for (Q, R): du_0 .. du_n-1 and x_1 .. x_n."""
    K, _ = dare_gain(A, B, Q, R)
    Phi, x, du, xs = A - B @ K, dx.copy(), [], []
    for _ in range(n):
        du.append(-K @ x)
        x = Phi @ x
        xs.append(x)
    return K, np.array(du), np.array(xs)


def _last_row_cases(arm, cfg, rng, n):
    """Seeded (A, B, dx, U, X_broken, X_inside, K_LQ, excess): the LQ plan
    keeps every input row and the state rows of x_1 .. x_N-1 by at least
    0.1 and misses one rate bound of x_N by ``excess`` (X_broken) or keeps
    it by ``excess`` (X_inside); all checked here in numpy. The bound is the
    one the mean-level plan (scipy's gain for R * ml_factor) keeps better,
    by more than ``excess``, so that the QP is mostly feasible."""
    N, u_max, Q, R = cfg.horizon, np.asarray(cfg.u_max), np.array(cfg.Q), np.array(cfg.R)
    bounded = np.flatnonzero(np.isfinite(cfg.x_max))
    cases = []
    while len(cases) < n:
        x, u = random_arm_point(rng)
        A, B = arm.linearize(x, u)
        dx = random_dx(rng, ang=(0.02, 0.2), rate=0.5)
        U = rng.uniform(-0.3, 0.3, (N, 2)) * u_max
        K, du, xs = _plan(A, B, Q, R, dx, N)
        gap = _plan(A, B, Q, R * cfg.ml_factor, dx, N)[2][-1] - xs[-1]  # ML's x_N - LQ's
        j = int(bounded[np.argmax(np.abs(gap[bounded]))])
        if (np.abs(U + du) > 0.8 * u_max).any() or abs(gap[j]) < 0.02:
            continue
        side, excess = -int(np.sign(gap[j])), float(rng.uniform(0.1, 0.6) * abs(gap[j]))
        bound = cfg.x_max[j] if side > 0 else cfg.x_min[j]
        X = -xs + rng.uniform(-0.3, 0.3, xs.shape)
        broken, inside = X.copy(), X.copy()
        broken[-1, j] = bound - xs[-1, j] + side * excess
        inside[-1, j] = bound - xs[-1, j] - side * excess
        # the rows by hand: x_min <= X_i + x_i+1 <= x_max, |U_i + du_i| <= u_max
        for XX, sign in ((broken, 1), (inside, -1)):
            total = XX + xs
            margin = np.minimum(total - np.asarray(cfg.x_min), np.asarray(cfg.x_max) - total)
            assert (margin[:-1] >= 0.1).all() and (np.delete(margin[-1], j) >= 0.1).all()
            assert margin[-1, j] == pytest.approx(-sign * excess, abs=1e-12)
        cases.append((A, B, dx, U, broken, inside, K, excess))
    return cases


@pytest.mark.parametrize("cls", [LM, LMT])
def test_a_bound_broken_only_by_the_last_predicted_state_is_seen_by_the_c(arm, la, bounded_soft, cls):
    cfg, d = bounded_soft
    py = cls(cfg, arm=arm, linalg=la, backend="python")
    c = cls(cfg, arm=arm, linalg=la, backend="c", directory=d)
    assert c.backend == "c"
    tol, kind = cfg.osqp.constraint_tol, cls.name
    constrained = 0
    for A, B, dx, U, broken, inside, K, excess in _last_row_cases(arm, cfg, np.random.default_rng(33), 25):
        # inside the bound: the LQ plan on both backends
        for ctl in (py, c):
            ctl.reset()
            r = ctl.compute(dx, U, model=(A, B), x_nominal=inside)
            assert r.status is OPT_U and (r.alpha, r.beta) == (0.0, 0.0)
            np.testing.assert_allclose(r.du, -K @ dx, rtol=0, atol=1e-9)
        # the last row broken: not the LQ plan
        py.reset()
        c.reset()
        a = py.compute(dx, U, model=(A, B), x_nominal=broken)
        b = c.compute(dx, U, model=(A, B), x_nominal=broken)
        q = build_qp(Model(A, B, cfg), kind, dx, U, X_nom=broken)
        assert q.violation(np.zeros(q.n)) == pytest.approx(excess, abs=1e-9)  # the oracle sees that row alone
        assert a.status is not OPT_U
        assert b.status is a.status, (a.solver_status, b.solver_status)
        assert b.solver_status == a.solver_status
        np.testing.assert_allclose(b.du, a.du, rtol=0, atol=1e-7)
        assert (b.alpha, b.beta) == pytest.approx((a.alpha, a.beta), abs=1e-6)
        theta = theta_of(kind, b)
        assert q.violation(theta) <= excess + 1e-9  # never worse than the LQ plan
        if q.min_violation() < -1e-6:  # strictly feasible: the QP's exact optimum, which meets the last row
            constrained += 1
            assert b.status is OPT_C and np.abs(theta).max() > 1e-3
            assert q.violation(theta) <= tol
            assert b.cost == pytest.approx(q.J0 + q.solve().objective, rel=1e-6)
    assert constrained >= 20


# ---------------------------------------- 2. a recovery's interior minimum
def _project(t, tol):
    """The nearest simplex point of t when within tol of the simplex, else None."""
    if t.min() < -tol or t.max() > 1.0 + tol or t.sum() > 1.0 + tol:
        return None
    p = np.clip(t, 0.0, 1.0)
    return p / p.sum() if p.sum() > 1.0 else p


def _segment(q, v, p):
    """The segment from the feasible v towards p by hand on the oracle QP:
    the ratio test against the rows gives the feasible part [0, s]; the cost
    along it is the parabola J(v) + t (f + H v)'d + t^2 d'H d / 2, d = p - v,
    least at t* = -(f + H v)'d / d'H d. Returns (its cheapest point, t*, s)."""
    d = p - v
    g_v, g_d = q.off + q.rows @ v, q.rows @ d
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(g_d > 0, (q.hi - g_v) / g_d, np.inf)
        down = np.where(g_d < 0, (q.lo - g_v) / g_d, np.inf)
    s = max(min(1.0, float(up.min()), float(down.min())), 0.0)
    curv, slope = float(d @ q.H @ d), float((q.f + q.H @ v) @ d)
    t_star = -slope / curv if curv > 0 else np.inf
    return v + min(max(t_star, 0.0), s) * d, t_star, s


def _recovery(q, raw, cfg):
    """The recovery from OSQP's iterate ``raw`` redone by hand: the feasible
    vertices, OSQP's point if it projects and is feasible, else the segments
    from each feasible vertex towards the clipped iterate; the cheapest.
    Returns (point, t*, s) (t*, s None for a vertex or OSQP's point) and
    whether the choice is unambiguous (every other point costs 1e-7 more)."""
    tol = cfg.osqp.constraint_tol
    vertices = [v for v in q.vertices() if q.violation(v) <= tol]
    theta = _project(raw, cfg.osqp.simplex_tol)
    theta_ok = theta is not None and q.violation(theta) <= tol
    cands = [(v, None, None) for v in vertices] + ([(theta, None, None)] if theta_ok else [])
    if not cands:  # no feasible candidate: the infeasibility policy decides
        return (None, None, None), False
    if not theta_ok:
        p = np.clip(raw, 0.0, 1.0)
        p = p / p.sum() if p.sum() > 1.0 else p
        for v in vertices:
            point, t_star, s = _segment(q, v, p)
            if q.violation(point) <= tol:
                cands.append((point, t_star, s))
    J = np.array([q.cost(c[0]) for c in cands])
    best = int(np.argmin(J))
    others = [J[i] for i in range(len(cands)) if np.abs(cands[i][0] - cands[best][0]).max() > 1e-9]
    return cands[best], not others or min(others) - J[best] > max(1e-7, 10 * TIE_REL) * abs(J[best])


def test_a_recovery_takes_the_cost_minimum_strictly_inside_its_segment(arm, la, one_iteration):
    cfg, d = one_iteration
    py = LMT(cfg, arm=arm, linalg=la, backend="python")
    c = LMT(cfg, arm=arm, linalg=la, backend="c", directory=d)
    assert c.backend == "c"
    solves = []
    solve = py._solve

    def spy(qp, *data, refine=False):  # the Python pipeline's OSQP iterates (its last is the one recovered from)
        sol = solve(qp, *data, refine=refine)
        solves.append(sol)
        return sol

    py._solve = spy
    rng = np.random.default_rng(2033)
    checked = interior = 0
    for _ in range(150):
        py.reset()
        c.reset()
        x, u = random_arm_point(rng)
        A, B = arm.linearize(x, u)
        M = Model(A, B, cfg)
        dx0, U, tail = 2.0 * random_dx(rng), random_U(rng, cfg), None
        for k in range(8):
            dx = dx0 * (1.0 if k % 2 else 0.5)
            solves.clear()
            a = py.compute(dx, U, model=(A, B))
            b = c.compute(dx, U, model=(A, B))
            assert b.status is a.status
            q = build_qp(M, "lmt", dx, U, tail=tail)
            tail = next_tail(M, "lmt", q, a)
            if a.status is not ControlStatus.SOLVER_FAILED_RECOVERED or not solves or solves[-1].theta is None:
                continue
            (point, t_star, s), clear = _recovery(q, solves[-1].theta, cfg)
            if point is None or not clear:
                continue
            checked += 1
            np.testing.assert_allclose(theta_of("lmt", a), point, rtol=0, atol=1e-6)
            np.testing.assert_allclose(theta_of("lmt", b), point, rtol=0, atol=1e-6)
            if t_star is not None and 0.02 < t_star < s - 0.02:
                interior += 1  # strictly inside: not a bound, where a wrong curvature rule agrees
    assert checked >= 300 and interior >= 6, (checked, interior)


# ------------------------------------------------- 3. the C's clock guard
SHIM = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdint.h>
#include <time.h>
/* clock_gettime for the tests: the real clock while rmpc_test_clock_step is 0,
   else a clock that advances by that many ns at every reading. */
volatile int64_t rmpc_test_clock_step = 0;
static int64_t fake_ns = 1000000000LL;
int clock_gettime(clockid_t id, struct timespec* ts) {
    static int (*real)(clockid_t, struct timespec*) = 0;
    if (!rmpc_test_clock_step) {
        if (!real) real = (int (*)(clockid_t, struct timespec*))dlsym(RTLD_NEXT, "clock_gettime");
        return real(id, ts);
    }
    fake_ns += rmpc_test_clock_step;
    ts->tv_sec = (time_t)(fake_ns / 1000000000LL);
    ts->tv_nsec = (long)(fake_ns % 1000000000LL);
    return 0;
}
"""
LATE_NS, ON_TIME_NS = 2_000_000, 50_000  # per clock reading; the deadline is 1 ms
CLOCK_FAMILIES = {
    "lmt-saturate": ("lmt", {}),
    "lm-saturate": ("lm", {}),
    "lmt-soft": ("lmt", {"policy": "soft"}),
    "lmt-rollout-constrained": ("lmt", {"policy": "rollout", "rollout_scope": "constrained"}),
}


def _clock_child(shim: str, out: str) -> None:
    """Run in a child process preloaded with `SHIM`: every family's seeded
    two-cycle instances through five runs (see the test), written to ``out``."""
    import robotmpc.control.answer as answer
    import robotmpc.control.base as base
    import robotmpc.control.interpolation as interp
    from robotmpc import Arm
    from robotmpc.control import CONTROLLERS, CycleLinearAlgebra

    step = ctypes.c_int64.in_dll(ctypes.CDLL(shim), "rmpc_test_clock_step")
    arm, la = Arm(ArmParams()), CycleLinearAlgebra()
    fake = [0]

    def late_clock():  # the Python pipeline's clock, LATE_NS per reading
        fake[0] += LATE_NS
        return fake[0]

    def run(kind, cfg, backend, inst, per_reading):
        ctrl = CONTROLLERS[kind](cfg, arm=arm, linalg=la, backend=backend)
        assert ctrl.backend == backend
        clocks = [(m, m._clock) for m in (answer, base, interp)]
        rows = []
        try:
            if backend == "python" and per_reading:
                for m, _ in clocks:
                    m._clock = late_clock
            for (A1, B1), (A2, B2), dx1, dx2, U1, U2 in inst:
                ctrl.reset()
                for dx, U, model in ((dx1, U1, (A1, B1)), (dx2, U2, (A2, B2))):
                    step.value = per_reading if backend == "c" else 0
                    r = ctrl.compute(dx, U, model=model)
                    step.value = 0
                    rows.append(
                        [r.status.value, r.solver_status, r.qp_iterations, r.du.tolist(), r.alpha, r.beta, r.cost]
                    )
        finally:
            step.value = 0
            for m, f in clocks:
                m._clock = f
        return rows

    results = {}
    for name, (kind, extra) in CLOCK_FAMILIES.items():
        on, off = ControllerConfig(deadline_clock=True, **extra), ControllerConfig(**extra)
        rng = np.random.default_rng(331)
        inst = [random_instance(rng, arm, on) for _ in range(25)]
        results[name] = {
            "late_c": run(kind, on, "c", inst, LATE_NS),
            "late_python": run(kind, on, "python", inst, LATE_NS),
            "late_c_clock_off": run(kind, off, "c", inst, LATE_NS),
            "on_time_c": run(kind, on, "c", inst, ON_TIME_NS),
            "plain_c": run(kind, off, "c", inst, 0),
        }
    Path(out).write_text(json.dumps(results))


def test_the_c_clock_guard_skips_every_solve_once_the_cycle_is_late(arm, tmp_path):
    """deadline_clock on the C backend (see the module docstring): late, the
    C skips what the Python pipeline skips under its late clock; off or on
    time, the clock changes nothing."""
    from robotmpc.control import CONTROLLERS

    for kind, extra in CLOCK_FAMILIES.values():  # libraries built (if stale) here, not under the shim
        assert CONTROLLERS[kind](ControllerConfig(**extra), arm=arm, backend="c").backend == "c"
    src, shim = tmp_path / "clock_shim.c", tmp_path / "clock_shim.so"
    src.write_text(SHIM)
    subprocess.run(
        [os.environ.get("CC", "gcc"), "-O2", "-fPIC", "-shared", str(src), "-o", str(shim), "-ldl"], check=True
    )
    out = tmp_path / "clock.json"
    code = f"import sys; sys.path.insert(0, {str(TESTS)!r}); import {__name__} as m; m._clock_child(sys.argv[1], sys.argv[2])"
    env = dict(os.environ, LD_PRELOAD=" ".join(filter(None, [str(shim), os.environ.get("LD_PRELOAD")])))
    proc = subprocess.run(
        [sys.executable, "-c", code, str(shim), str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-5000:]
    results = json.loads(out.read_text())
    for name, runs in results.items():
        late, py = runs["late_c"], runs["late_python"]
        assert len(late) == len(py) == 50
        skipped = 0
        for a, b in zip(py, late):
            assert b[:3] == a[:3], (name, a[:3], b[:3])  # status, solver status, iterations
            np.testing.assert_allclose(b[3], a[3], rtol=0, atol=1e-9)
            assert b[4:6] == pytest.approx(a[4:6], abs=1e-12)
            if b[0] == D.value:
                skipped += 1
                assert b[2] == 0, (name, b)
                assert "OSQP_TIME_LIMIT_REACHED" in b[1] or "rollout: no budget" in b[1], (name, b[1])
            else:  # no solve was started: the LQ plan, or a row no simplex point meets (saturate)
                assert b[0] in (OPT_U.value, ControlStatus.INFEASIBLE_RECOVERED.value) and b[2] == 0, (name, b)
        assert skipped >= 10, (name, skipped)
        # the flag off, or a clock that is not late: nothing changes
        assert runs["late_c_clock_off"] == runs["plain_c"], name
        assert runs["on_time_c"] == runs["plain_c"], name
        assert sum(r[0] == D.value for r in runs["plain_c"]) < skipped, name
        assert any(r[2] > 0 for r in runs["plain_c"]) or name.endswith("constrained"), name


# ------------------------------------- 13. contexts sharing OSQP's state
def _history(rng, arm, cfg, n):
    """n cycles around one arm point: (model, dx, U) with kicks that bind."""
    x, u = random_arm_point(rng)
    out = []
    for _ in range(n):
        A, B = arm.linearize(x + 0.03 * rng.normal(size=4), u)
        out.append(((A, B), random_dx(rng), random_U(rng, cfg)))
    return out


@pytest.mark.parametrize("layout", ["default", "one-iteration"])
def test_two_contexts_of_one_lmt_layout_alternating_each_equal_itself_alone(arm, la, request, layout):
    cfg, d = (ControllerConfig(), None) if layout == "default" else request.getfixturevalue("one_iteration")
    rng = np.random.default_rng(1313)
    histories = [_history(rng, arm, cfg, 40) for _ in range(2)]

    def fresh():
        ctrl = LMT(cfg, arm=arm, linalg=la, backend="c", directory=d)
        assert ctrl.backend == "c"
        return ctrl

    alone = []
    for h in histories:
        ctrl = fresh()
        alone.append([(ctrl.compute(dx, U, model=m), ctrl._cycle.tail) for m, dx, U in h])
    for runs in alone:
        statuses = [r.status for r, _ in runs]
        wanted = OPT_C if layout == "default" else ControlStatus.SOLVER_FAILED_RECOVERED
        assert statuses.count(wanted) >= 0.3 * len(statuses), statuses  # the QP really ran
    pair = [fresh(), fresh()]
    for k in range(40):
        for ctrl, h, ref in zip(pair, histories, alone):
            m, dx, U = h[k]
            r = ctrl.compute(dx, U, model=m)
            _same(r, ref[k][0])
            np.testing.assert_array_equal(ctrl._cycle.tail, ref[k][1])


# ------------------------------------------------ 14. a singular R in C
def _bypassed(R) -> ControllerConfig:
    """The default config with R set past its own checks (a C user has no Python config)."""
    cfg = ControllerConfig()
    object.__setattr__(cfg, "R", np.asarray(R, dtype=float))
    return cfg


def _exactly_singular(R) -> bool:
    """det R == 0 and R symmetric PSD, in exact rational arithmetic of its float entries."""
    a, b, c, e = (Fraction(float(v)) for v in np.asarray(R).ravel())
    return b == c and a >= 0 and e >= 0 and a * e - b * c == 0


def _singular_family(rng, n, scales):
    """Seeded rank-1 weights s v v' (v small integers, s from ``scales``) and the plain cases."""
    out = [np.diag([1.0, 0.0]), np.diag([0.0, 0.1]), np.zeros((2, 2)), np.array([[1.0, 2.0], [2.0, 4.0]])]
    while len(out) < n:
        v = rng.integers(-3, 4, size=2)
        if v.any():
            out.append(float(rng.choice(scales)) * np.outer(v, v).astype(float))
    return out


REFUSED = "the C cycle refused the .* settings: R must be finite, symmetric and positive definite"


def test_a_singular_r_is_refused_by_the_c_and_changes_nothing(arm):
    # with s a power of 4 the Cholesky pivot of s v v' is exactly 0.0 in floating point
    family = _singular_family(np.random.default_rng(14), 24, [4.0**e for e in range(-3, 4)])
    rng = np.random.default_rng(1414)
    inst = [random_instance(rng, arm, ControllerConfig()) for _ in range(6)]
    used, twin = (LMT(arm=arm, backend="c") for _ in range(2))

    def cycles(ctrl, part):
        out = []
        for (A1, B1), (A2, B2), dx1, dx2, U1, U2 in part:
            out += [ctrl.compute(dx1, U1, model=(A1, B1)), ctrl.compute(dx2, U2, model=(A2, B2))]
        return out

    first = cycles(twin, inst[:3])
    assert [r.status for r in first].count(OPT_C) >= 2  # the shared OSQP instances are in use
    for a, b in zip(cycles(used, inst[:3]), first):
        _same(a, b)
    for R in family:
        assert _exactly_singular(R), R
        assert np.linalg.eigvalsh(R).min() >= -1e-12  # PSD, rank-deficient
        for controller in ("lq", "lm", "lmt"):
            with pytest.raises(ValueError, match=REFUSED):
                CCycle(arm.params, controller, _bypassed(R))
    for a, b in zip(cycles(used, inst[3:]), cycles(twin, inst[3:])):
        _same(a, b)
    late = LMT(arm=arm, backend="c")  # created after the refusals: a fresh context
    for a, b in zip(cycles(late, inst[:3]), first):
        _same(a, b)
    # the config's documented bounds (eigenvalues >= 1e-6, condition <= 1e8) are no reason to refuse
    for R in (np.diag([1e-6, 1e-6]), np.diag([1e2, 1e-6]), np.diag([1e-6, 1e2])):
        cfg = ControllerConfig(R=R)
        for controller in ("lq", "lm", "lmt"):
            CCycle(arm.params, controller, cfg)


def test_an_exactly_singular_r_with_a_rounded_pivot_is_refused_by_the_c(arm):
    """s v v' with s = 2 * 4^k is exactly singular, but its Cholesky pivot rounds positive
    (R = [[2, 2], [2, 2]]: 4.4e-16). The C accepted it while its error code promised to refuse
    an R that is not positive definite; the first cycle then failed in the Riccati solve."""
    family = [np.array([[2.0, 2.0], [2.0, 2.0]])]
    family += _singular_family(np.random.default_rng(15), 24, [2.0 * 4.0**e for e in range(-3, 4)])
    accepted = []
    for R in family:
        assert _exactly_singular(R), R
        try:
            CCycle(arm.params, "lq", _bypassed(R))
            accepted.append(R.tolist())
        except ValueError:
            pass
    assert not accepted, accepted


@pytest.mark.parametrize(
    "R",
    [np.diag([1.0, 1e-300]), np.diag([1e-7, 1e-7]), np.diag([1e3, 1e-6]), np.diag([1e-300, 1e-300])],
    ids=["tiny-pivot", "below-weight-min", "condition-1e9", "both-tiny"],
)
def test_an_r_outside_the_contracts_conditioning_is_refused_by_the_c(arm, R):
    """Positive definite in exact arithmetic, but outside what the config allows (eigenvalues
    >= 1e-6, condition number <= 1e8) by more than the C's factor-two slack."""
    assert np.linalg.eigvalsh(R).min() > 0
    with pytest.raises(Exception, match="R"):
        ControllerConfig(R=R)  # the config refuses it too
    for controller in ("lq", "lm", "lmt"):
        with pytest.raises(ValueError, match=REFUSED):
            CCycle(arm.params, controller, _bypassed(R))
