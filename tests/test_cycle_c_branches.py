"""Branches of the C cycle no other test pins (issue 33, items 1 and 2).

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

Items 3, 13 and 14 (the C's clock guard; two contexts of one layout, a
singular R): tests/test_cycle_c_clock_guard.py, tests/test_cycle_c_contexts.py,
which take `_same` and the `one_iteration` layout from here.

The two layouts it borrows from tests/test_cycle_c_equivalence.py are built
in the background from the session's start (about 15 s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import background_job, random_arm_point
from oracles.interpolation import Model, build_qp, next_tail, theta_of
from oracles.lq import dare_gain
from test_controllers_qp import random_dx, random_U
from test_cycle_c_equivalence import bounded_soft_config, one_iteration_config

from robotmpc import ArmParams
from robotmpc.control import LM, LMT, ControlStatus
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
