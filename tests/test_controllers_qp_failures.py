"""The (alpha, beta) QP of LM and LMT when OSQP fails or the horizon has state bounds.

Injected failures (an OSQP failure recovered and never reported optimal, a
loosely solved answer rechecked before it is called optimal, a non-finite
OSQP point reported unusable), the soft policy on infeasible instances (no
worse than saturate's choice on the same QP), and state bounds that hold
when binding and need the nominal states. The instances are
tests/test_controllers_qp.py's (`random_instance`: real controllers driven
through arm linearisations), the QP rebuilt by the independent oracle of
``tests/oracles/interpolation.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_arm_point
from oracles.interpolation import Model, build_qp, next_tail, theta_of
from test_controllers_qp import NO_DEADLINE, OPT, N, random_dx, random_instance, random_U

from robotmpc.control import LM, LMT, ControllerConfig, ControlStatus, OSQPSettings


# ------------------------------------------------------ failure injection
def _policy_runs(arm, la, cfg_variant, n_inst, seed):
    """Second cycles of the saturate (default) controller and of a variant on
    the same inputs; each with the oracle QP of its own tail."""
    base = ControllerConfig(horizon=N, deadline_us=NO_DEADLINE)
    out = []
    ctl = {
        kind: (C(base, linalg=la, backend="python"), C(cfg_variant, linalg=la, backend="python"))
        for kind, C in (("lm", LM), ("lmt", LMT))
    }
    rng = np.random.default_rng(seed)
    for k in range(n_inst):
        (A1, B1), (A2, B2), dx1, dx2, U1, U2 = random_instance(rng, arm, base)
        M1, M2 = Model(A1, B1, base), Model(A2, B2, base)
        q1 = {kind: build_qp(M1, kind, dx1, U1) for kind in ctl}
        for kind, pair in ctl.items():
            second = []
            for c in pair:
                c.reset()
                r1 = c.compute(dx1, U1, model=(A1, B1))
                r2 = c.compute(dx2, U2, model=(A2, B2))
                second.append((build_qp(M2, kind, dx2, U2, tail=next_tail(M1, kind, q1[kind], r1)), r2))
            out.append((kind, k, M2, second[0], second[1]))
    return out


def test_osqp_failure_is_recovered_never_reported_optimal(arm, la):
    """max_iter=1: OSQP cannot converge; the answer must be a certified recovery."""
    variant = ControllerConfig(horizon=N, osqp=OSQPSettings(max_iter=1))
    recovered = 0
    for kind, k, M, _, (q, r) in _policy_runs(arm, la, variant, 60, 77):
        if r.status is ControlStatus.OPTIMAL_UNCONSTRAINED:
            continue  # no QP was run
        theta = theta_of(kind, r)
        assert np.all(np.isfinite(r.du))
        assert np.all(theta >= -1e-12) and theta.sum() <= 1 + 1e-12
        if r.status is ControlStatus.OPTIMAL_CONSTRAINED:
            o = q.solve()
            assert o.feasible and abs(r.cost - (q.J0 + o.objective)) <= 1e-6 * abs(q.J0 + o.objective)
            continue
        assert r.status in (ControlStatus.SOLVER_FAILED_RECOVERED, ControlStatus.INFEASIBLE_RECOVERED), r.status
        recovered += 1
        least_bad = min(q.violation(v) for v in q.vertices())
        assert q.violation(theta) <= least_bad + 1e-6, (kind, k, q.violation(theta), least_bad)
        assert r.max_violation == pytest.approx(q.violation(theta), rel=1e-6, abs=1e-6)
        assert r.cost == pytest.approx(q.cost(theta), rel=1e-8)
        # The command is the first input of the chosen plan.
        du, _ = M.predict(q.s0 + q.S @ theta, 1)
        np.testing.assert_allclose(r.du, du[0], rtol=0, atol=1e-6)
    assert recovered >= 30


def test_a_loosely_solved_answer_is_rechecked_before_it_is_called_optimal(arm, la):
    """eps = 0.1 without polishing: OSQP says "solved" on points that violate
    the horizon rows by far more than constraint_tol. Every answer reported
    optimal must still meet the rows (by the oracle's own violation; at this
    eps it is only near the optimum, so optimality is not asserted); the rest
    must be certified recoveries."""
    variant = ControllerConfig(horizon=N, osqp=OSQPSettings(eps_abs=0.1, eps_rel=0.1, polish=False))
    tol = variant.osqp.constraint_tol
    optimal = 0
    for kind, k, _M, _, (q, r) in _policy_runs(arm, la, variant, 60, 91):
        if r.status is ControlStatus.OPTIMAL_UNCONSTRAINED:
            continue
        theta = theta_of(kind, r)
        if r.status is ControlStatus.OPTIMAL_CONSTRAINED:
            optimal += 1
            assert q.violation(theta) <= tol, (kind, k, q.violation(theta))
            assert r.cost == pytest.approx(q.cost(theta), rel=1e-8)
        else:
            assert r.status in (ControlStatus.SOLVER_FAILED_RECOVERED, ControlStatus.INFEASIBLE_RECOVERED)
    assert optimal >= 10


def test_soft_policy_on_infeasible_instances(arm, la):
    variant = ControllerConfig(horizon=N, policy="soft", deadline_us=NO_DEADLINE)
    infeasible = same = 0
    for kind, k, _M, (q0, sat), (q, soft) in _policy_runs(arm, la, variant, 80, 78):
        if soft.status in OPT:
            # The hard QP is solved first: with a feasible QP the policy plays no part.
            o = q.solve()
            assert o.feasible and soft.cost == pytest.approx(q.J0 + o.objective, rel=1e-6)
            same += 1
            continue
        if not (q.solve().feasible is False and q.min_violation() > 1e-6):
            continue
        infeasible += 1
        assert soft.status is ControlStatus.INFEASIBLE_RECOVERED, (kind, k, soft.status, soft.solver_status)
        assert np.all(np.isfinite(soft.du))
        theta = theta_of(kind, soft)
        assert np.all(theta >= -1e-9) and theta.sum() <= 1 + 1e-9
        assert soft.max_violation == pytest.approx(q.violation(theta), rel=1e-6, abs=1e-6)
        # No worse than the saturate policy's choice on the same QP.
        sat_choice = min(q.vertices(), key=lambda v: (round(q.violation(v), 9), q.cost(v)))
        assert soft.max_violation <= q.violation(sat_choice) + 1e-6, (kind, k, soft.max_violation)
        if q0 is not None and sat.status is ControlStatus.INFEASIBLE_RECOVERED and np.allclose(q0.S, q.S):
            assert soft.max_violation <= sat.max_violation + 1e-6
    assert infeasible >= 10
    assert same >= 50


# ------------------------------------------------------------ state bounds
def test_state_bounds_hold_when_binding(arm, la):
    cfg = ControllerConfig(horizon=30, x_min=[-np.inf, -2.0, -np.inf, -2.0], x_max=[np.inf, 2.0, np.inf, 2.0])
    n_h = cfg.horizon
    ctl = {"lm": LM(cfg, linalg=la, backend="python"), "lmt": LMT(cfg, linalg=la, backend="python")}
    rng = np.random.default_rng(91)
    binding = compared = 0
    problems = []
    for k in range(120):
        x, u = random_arm_point(rng)
        A, B = arm.linearize(x, u)
        M = Model(A, B, cfg)
        dx = random_dx(rng, ang=(0.1, 0.6), rate=0.5)
        U = random_U(rng, cfg, n_h, frac=0.3)
        X_nom = np.zeros((n_h, 4))
        X_nom[:, [1, 3]] = rng.uniform(-1.0, 1.0, 2)
        for kind, c in ctl.items():
            c.reset()
            r = c.compute(dx, U, model=(A, B), x_nominal=X_nom)
            q = build_qp(M, kind, dx, U, X_nom=X_nom)
            state_rows = slice(2 * n_h, None)
            lq_x = q.off[state_rows]
            if not (np.any(lq_x < q.lo[state_rows]) or np.any(lq_x > q.hi[state_rows])):
                continue
            if r.status not in OPT:
                continue
            binding += 1
            theta = theta_of(kind, r)
            du, xs = M.predict(q.s0 + q.S @ theta, n_h + 1)
            du, total_x = du[:n_h], X_nom + xs[1:]
            ex = max(np.max(cfg.x_min - total_x), np.max(total_x - cfg.x_max))
            eu = np.max(np.abs(U + du) - cfg.u_max)
            if ex > 1e-6 or eu > 1e-6:
                problems.append(f"{kind} {k}: state excess {ex}, torque excess {eu}")
            o = q.solve()
            if o.feasible:
                compared += 1
                if abs(r.cost - (q.J0 + o.objective)) > 1e-6 * (q.J0 + o.objective):
                    problems.append(f"{kind} {k}: cost {r.cost} vs oracle {q.J0 + o.objective}")
    assert binding >= 20, binding
    assert not problems, "\n".join(problems[:20])


def test_state_bounds_need_x_nominal(la):
    cfg = ControllerConfig(horizon=10, x_min=[-1, -2, -1, -2], x_max=[1, 2, 1, 2])
    A = np.eye(4) + 0.01 * np.diag(np.ones(3), 1)
    B = np.vstack([np.zeros((1, 2)), [[0.01, 0.0]], np.zeros((1, 2)), [[0.0, 0.01]]])
    U = np.zeros((10, 2))
    for C in (LM, LMT):
        c = C(cfg, linalg=la, backend="python")
        with pytest.raises(ValueError, match="x_nominal"):
            c.compute(np.full(4, 0.1), U, model=(A, B))
        with pytest.raises(ValueError, match="x_nominal"):
            c.compute(np.full(4, 0.1), U, model=(A, B), x_nominal=np.zeros((9, 4)))
        with pytest.raises(ValueError, match="x_nominal"):
            c.compute(np.full(4, 0.1), U, model=(A, B), x_nominal=np.full((10, 4), np.nan))
        r = c.compute(np.full(4, 0.1), U, model=(A, B), x_nominal=np.zeros((10, 4)))
        assert np.all(np.isfinite(r.du))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_osqp_point_is_reported_unusable(bad):
    """OSQP 1.1.3 returns finite (if huge) points even when it gives up, so
    this path is reached only through a stand-in for OSQP's answer: a point
    with NaN/inf must come back as theta None, never as a plan."""
    from types import SimpleNamespace

    from robotmpc.problem.qp import SimplexQP, Status

    qp = SimplexQP(2, 3, OSQPSettings())
    answer = SimpleNamespace(x=np.array([0.2, bad]), info=SimpleNamespace(status_val=Status.OSQP_SOLVED.value, iter=7))
    qp.solver = SimpleNamespace(solve=lambda raise_error: answer)
    sol = qp._run()
    assert sol.theta is None and sol.status is Status.OSQP_SOLVED and sol.iterations == 7
    answer.x = np.array([0.2, 0.3])
    np.testing.assert_array_equal(qp._run().theta, [0.2, 0.3])
