"""The (alpha, beta) interpolation QP of LM and LMT against an exact oracle.

Every instance is produced by driving the real controllers (arm
linearisations, binding torque limits, a tail from a previous cycle). The QP
is then rebuilt independently (``tests/oracles/interpolation.py``: scipy's
DARE gains, Kronecker Stein solves of the cost matrix, explicit predictions),
solved by the exact active-set enumerator of ``tests/oracles/qp_exact.py``,
with feasibility margins from an LP (scipy's HiGHS), also independent of OSQP.

The instance generators here (`random_dx`, `random_U`, `random_instance`)
also drive tests/test_controllers_qp_failures.py (OSQP failures, the soft
policy, state bounds), tests/test_deadline.py and the C cycle's branch tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from conftest import random_arm_point
from oracles.interpolation import Model, OracleQP, build_qp, next_tail, theta_of

from robotmpc.control import LM, LMT, ControllerConfig, ControlStatus

OPT = (ControlStatus.OPTIMAL_UNCONSTRAINED, ControlStatus.OPTIMAL_CONSTRAINED)
N = 50


# --------------------------------------------------------------- instances
def random_dx(rng, ang=(0.05, 0.5), rate=1.0):
    s = rng.choice([-1.0, 1.0], size=2)
    return np.array(
        [s[0] * rng.uniform(*ang), rng.uniform(-rate, rate), s[1] * rng.uniform(*ang), rng.uniform(-rate, rate)]
    )


def random_U(rng, cfg, n=N, frac=0.8):
    c = rng.uniform(-frac, frac, 2) * cfg.u_max
    return np.clip(c + rng.uniform(-0.05, 0.05, (n, 2)) * cfg.u_max, -0.99 * cfg.u_max, 0.99 * cfg.u_max)


def random_instance(rng, arm, cfg):
    """Two consecutive cycles: models at a random arm point and a nearby one."""
    x, u = random_arm_point(rng)
    x2 = x + np.array([0.01, 0.05, 0.01, 0.05]) * rng.normal(size=4)
    m1 = arm.linearize(x, u)
    m2 = arm.linearize(x2, u)
    return m1, m2, random_dx(rng), random_dx(rng), random_U(rng, cfg), random_U(rng, cfg)


@dataclass
class Record:
    kind: str
    cycle: int
    instance: int
    dx: np.ndarray
    U: np.ndarray
    model: Model
    qp: OracleQP
    result: object


N_INSTANCES = 200
# These tests ask for the QP's exact optimum, however many iterations OSQP
# needs; the default 1 ms deadline cuts a few of these random instances
# short (that is tested in tests/test_deadline.py).
NO_DEADLINE = 1e7


@pytest.fixture(scope="module", params=["python", "c"])
def records(la, arm, request):
    """200 seeded instances x 2 cycles, through LM and LMT (same inputs), on
    each backend: the Python pipeline and the generated C cycle."""
    cfg = ControllerConfig(horizon=N, deadline_us=NO_DEADLINE)
    be = request.param
    ctl = {"lm": LM(cfg, arm=arm, linalg=la, backend=be), "lmt": LMT(cfg, arm=arm, linalg=la, backend=be)}
    rng = np.random.default_rng(20240601)
    out = []
    for k in range(N_INSTANCES):
        (A1, B1), (A2, B2), dx1, dx2, U1, U2 = random_instance(rng, arm, cfg)
        M1, M2 = Model(A1, B1, cfg), Model(A2, B2, cfg)
        for kind, c in ctl.items():
            c.reset()
            r1 = c.compute(dx1, U1, model=(A1, B1))
            q1 = build_qp(M1, kind, dx1, U1)
            r2 = c.compute(dx2, U2, model=(A2, B2))
            q2 = build_qp(M2, kind, dx2, U2, tail=next_tail(M1, kind, q1, r1))
            out.append(Record(kind, 1, k, dx1, U1, M1, q1, r1))
            out.append(Record(kind, 2, k, dx2, U2, M2, q2, r2))
    return out


def compare_to_oracle(rec: Record, problems: list, counts: dict):
    """Shared checks of one controller answer against the exact QP."""
    q, r, kind = rec.qp, rec.result, rec.kind
    tag = f"{kind} instance {rec.instance} cycle {rec.cycle}"
    theta = theta_of(kind, r)
    o = q.solve()
    margin = q.min_violation() if not o.feasible or r.status not in OPT else None
    if o.feasible and (margin is None or margin < 1e-7):
        counts["feasible"] += 1
        if r.status not in OPT:
            problems.append(
                f"{tag}: feasible QP (LP margin {margin:.3g}) but status {r.status.value} "
                f"({r.solver_status}); cost {r.cost:.8g} vs optimum {q.J0 + o.objective:.8g}"
            )
            return
        counts[r.status.value] += 1
        J_star = q.J0 + o.objective
        if abs(r.cost - J_star) > 1e-6 * abs(J_star):
            problems.append(f"{tag}: cost {r.cost!r} vs exact optimum {J_star!r}")
        # The reported cost is the cost of the chosen split.
        if abs(r.cost - q.cost(theta)) > 1e-8 * abs(q.cost(theta)):
            problems.append(f"{tag}: reported cost {r.cost!r} != [w;z]'P[w;z] = {q.cost(theta)!r}")
        if np.linalg.cond(q.H) < 1e8:
            counts["theta_compared"] += 1
            if np.abs(theta - o.x).max() > 1e-4:
                problems.append(f"{tag}: theta {theta} vs exact {o.x}")
        if kind == "lm" and r.beta != 0.0:
            problems.append(f"{tag}: LM beta = {r.beta}")
    elif not o.feasible and q.min_violation() > 1e-6:
        counts["infeasible"] += 1
        if r.status is not ControlStatus.INFEASIBLE_RECOVERED:
            problems.append(
                f"{tag}: infeasible QP (least worst violation {q.min_violation():.4g}) "
                f"but status {r.status.value} ({r.solver_status})"
            )
    else:
        counts["borderline"] += 1


@pytest.mark.parametrize("kind", ["lm", "lmt"])
def test_qp_solution_equals_exact_oracle(records, kind):
    problems, counts = (
        [],
        {
            "feasible": 0,
            "infeasible": 0,
            "borderline": 0,
            "theta_compared": 0,
            ControlStatus.OPTIMAL_CONSTRAINED.value: 0,
            ControlStatus.OPTIMAL_UNCONSTRAINED.value: 0,
        },
    )
    recs = [r for r in records if r.kind == kind]
    assert len(recs) == 2 * N_INSTANCES
    for rec in recs:
        compare_to_oracle(rec, problems, counts)
    # Not vacuous: many QPs actually had binding constraints, and many were compared in theta.
    assert counts[ControlStatus.OPTIMAL_CONSTRAINED.value] >= 150, counts
    assert counts["theta_compared"] >= 100, counts
    assert counts["infeasible"] >= 10, counts
    assert not problems, f"{len(problems)} mismatches ({counts}):\n" + "\n".join(problems[:20])


@pytest.mark.parametrize("kind", ["lm", "lmt"])
def test_optimal_plans_satisfy_every_horizon_constraint(records, kind):
    """Recompute the chosen plan's inputs with the oracle gains: within limits."""
    checked = 0
    for rec in records:
        if rec.kind != kind or rec.result.status not in OPT:
            continue
        q, r = rec.qp, rec.result
        v = q.s0 + q.S @ theta_of(kind, r)
        du, _ = rec.model.predict(v, N)
        total = rec.U + du
        excess = np.max(np.abs(total) - rec.model.cfg.u_max)
        assert excess <= 1e-6, f"instance {rec.instance} cycle {rec.cycle}: torque limit exceeded by {excess}"
        # The command is the plan's first input, and max_violation agrees.
        np.testing.assert_allclose(r.du, du[0], rtol=0, atol=1e-6)
        assert r.max_violation <= 1e-6
        checked += 1
    assert checked >= 250


def test_lmt_cost_not_above_lm_cost(records):
    """Same state (and LMT's tail): LMT's feasible set contains LM's."""
    by_key = {(r.kind, r.instance, r.cycle): r for r in records}
    compared = strict = 0
    for (kind, k, cyc), lm in by_key.items():
        if kind != "lm" or lm.result.status not in OPT:
            continue
        lmt = by_key[("lmt", k, cyc)]
        assert lmt.result.cost <= lm.result.cost * (1 + 1e-9), (
            f"instance {k} cycle {cyc}: LMT cost {lmt.result.cost!r} ({lmt.result.status.value}, "
            f"{lmt.result.solver_status}) > LM cost {lm.result.cost!r} ({lm.result.status.value})"
        )
        compared += 1
        strict += lmt.result.cost < lm.result.cost * (1 - 1e-6)
    assert compared >= 250
    assert strict >= 10  # the tail really helps somewhere


# ------------------------------------------------- known hard instances
# Found with a seeded search; round numbers so they can be quoted. Both cycles
# on the same arm linearisation, constant nominal torques.
SLOW_FEASIBLE = dict(
    x=[-0.13, 1.57, 0.26, -1.02],
    u=[71.4, -10.6],
    dx1=[-0.38, -0.83, 0.32, 0.92],
    dx2=[-0.43, -0.86, 0.48, -0.44],
    U=[-10.3, 8.9],
)
CLEARLY_INFEASIBLE = dict(
    x=[1.19, 1.6, 0.6, -0.95],
    u=[65.1, -12.6],
    dx1=[0.46, -0.74, -0.1, -0.83],
    dx2=[0.35, -0.58, 0.26, 0.3],
    U=[54.7, 1.4],
)


def _two_cycles(arm, la, case, cfg=None):
    cfg = cfg or ControllerConfig(horizon=N)
    A, B = arm.linearize(np.array(case["x"]), np.array(case["u"]))
    U = np.tile(case["U"], (N, 1))
    M = Model(A, B, cfg)
    c = LMT(cfg, linalg=la, backend="python")
    dx1, dx2 = np.array(case["dx1"]), np.array(case["dx2"])
    r1 = c.compute(dx1, U, model=(A, B))
    q1 = build_qp(M, "lmt", dx1, U)
    r2 = c.compute(dx2, U, model=(A, B))
    q2 = build_qp(M, "lmt", dx2, U, tail=next_tail(M, "lmt", q1, r1))
    return r1, r2, q2


def test_lmt_feasible_qp_is_solved_to_optimality_known_instance(arm, la):
    r1, r2, q = _two_cycles(arm, la, SLOW_FEASIBLE)
    assert r1.status in OPT
    o = q.solve()
    assert o.feasible and q.min_violation() < -1e-3
    J_star = q.J0 + o.objective
    assert r2.status in OPT, (
        f"status {r2.status.value} ({r2.solver_status}, {r2.qp_iterations} iterations): "
        f"cost {r2.cost:.6g} vs optimum {J_star:.6g} at theta {o.x}"
    )
    assert abs(r2.cost - J_star) <= 1e-6 * J_star


def test_lmt_clearly_infeasible_qp_is_reported_infeasible_known_instance(arm, la):
    _, r2, q = _two_cycles(arm, la, CLEARLY_INFEASIBLE)
    assert not q.solve().feasible and q.min_violation() > 1.0
    assert r2.status is ControlStatus.INFEASIBLE_RECOVERED, (r2.status.value, r2.solver_status)
