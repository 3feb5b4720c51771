"""The rollout policy on the Python pipeline (the C cycle against it: test_rollout_c.py).

The oracle is written apart from robotmpc.control.rollout and the pipeline's
prediction: scipy's DARE gains, each candidate held by its own loop (its
split of the state re-applied every step, LMT's tail carried), clipped,
rolled out on the linear model with the terminal cost, and the least cost
over its own grid of the simplex. The controller's
choice must cost (by the oracle) no more than the oracle's best.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from rollout_cases import A0, B0, kicked_window  # the model and the cases (shared with test_rollout_c.py)

from robotmpc.control import LM, LMT, ControllerConfig, ControlStatus
from robotmpc.experiments.scenarios import load_scenario

ROLLOUT = ControllerConfig(policy="rollout")
N = ROLLOUT.horizon
U_MAX = np.asarray(ROLLOUT.u_max)


_GAINS = {}


def _gains(A, B, cfg):
    """scipy's DARE solutions: P_LQ, K_LQ and K_ML (kept per model and weights)."""
    key = (A.tobytes(), B.tobytes(), cfg.Q.tobytes(), cfg.R.tobytes(), cfg.ml_factor)
    if key not in _GAINS:
        Q, R = np.asarray(cfg.Q), np.asarray(cfg.R)
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        R_ml = R * cfg.ml_factor
        P_ml = scipy.linalg.solve_discrete_are(A, B, Q, R_ml)
        _GAINS[key] = (P, K, np.linalg.solve(R_ml + B.T @ P_ml @ B, B.T @ P_ml @ A))
    return _GAINS[key]


def _oracle_costs(A, B, cfg, dx, tail, U, thetas, n):
    """J of each candidate (rows of thetas) by an independent loop (the module
    docstring), candidates as the columns of the state."""
    Q, R = np.asarray(cfg.Q), np.asarray(cfg.R)
    P, K, K_ml = _gains(A, B, cfg)
    F = A - B @ K
    th = np.atleast_2d(np.asarray(thetas, dtype=float))
    a = th[:, 0]
    b = th[:, 1] if n == 2 else np.zeros_like(a)
    X = np.repeat(dx[:, None], th.shape[0], axis=1)
    T = np.repeat((dx if (n == 1 or tail is None) else tail)[:, None], th.shape[0], axis=1)
    J = np.zeros(th.shape[0])
    for i in range(N):
        # the candidate held: its split of the state re-applied every step, LMT's tail carried along
        W = (1.0 - a - b) * X + (a * T if n == 2 else 0.0)
        DU = -K @ W - K_ml @ (X - W)
        DU = np.clip(U[i][:, None] + DU, -U_MAX[:, None], U_MAX[:, None]) - U[i][:, None]
        J += np.sum(X * (Q @ X), axis=0) + np.sum(DU * (R @ DU), axis=0)
        X = A @ X + B @ DU
        T = F @ W
    return J + np.sum(X * (P @ X), axis=0)


def _oracle_cost(A, B, cfg, dx, tail, U, theta, n):
    """J of one candidate, and the LQ gain."""
    return float(_oracle_costs(A, B, cfg, dx, tail, U, [theta], n)[0]), _gains(A, B, cfg)[1]


def _grid(n):
    pts = [(i / 10,) for i in range(11)] if n == 1 else [(i / 10, j / 10) for i in range(11) for j in range(11 - i)]
    return [np.array(p) for p in pts]


def _infeasible_case(rng):
    """A kick and a window near the limits that no plan of the simplex meets."""
    return kicked_window(rng, hard=True)


@pytest.mark.parametrize("cls", [LM, LMT], ids=["lm", "lmt"])
def test_the_rollout_choice_is_the_argmin_of_an_independent_rollout(la, cls):
    rng = np.random.default_rng(23)
    n = 1 if cls is LM else 2
    ctrl = cls(ROLLOUT, linalg=la, backend="python")
    seen = 0
    for case in range(120):
        ctrl.reset()
        tail = None
        for _ in range(2):  # the second cycle has the first one's tail
            dx, U = _infeasible_case(rng)
            res = ctrl.compute(dx, U, model=(A0, B0))
            theta = np.array([res.alpha] if n == 1 else [res.alpha, res.beta])
            if res.status is ControlStatus.INFEASIBLE_RECOVERED:
                seen += 1
                costs = _oracle_costs(A0, B0, ROLLOUT, dx, tail, U, _grid(n), n)
                chosen, K = _oracle_cost(A0, B0, ROLLOUT, dx, tail, U, theta, n)
                assert chosen <= min(costs) * (1 + 1e-8) + 1e-9, (case, theta, chosen, min(costs))
                assert any(np.allclose(theta, g, atol=1e-12) for g in _grid(n)), theta
                assert res.solver_status.endswith("; rollout")
            else:
                K = _oracle_cost(A0, B0, ROLLOUT, dx, tail, U, theta, n)[1]
            if n == 2:
                t = dx if tail is None else tail
                w0 = (1.0 - theta[0] - theta[1]) * dx + theta[0] * t
                tail = (A0 - B0 @ K) @ w0
    assert seen >= 60  # the cases are mostly infeasible by construction


def test_the_rollout_choice_differs_from_saturate_where_the_clipped_command_matters(la):
    """Not a restatement of saturate: on these cases it picks other points, and never a worse one."""
    rng = np.random.default_rng(5)
    sat = LM(ControllerConfig(), linalg=la, backend="python")
    rol = LM(ROLLOUT, linalg=la, backend="python")
    differ = 0
    for _ in range(60):
        dx, U = _infeasible_case(rng)
        a, b = sat.compute(dx, U, model=(A0, B0)), rol.compute(dx, U, model=(A0, B0))
        if a.status is ControlStatus.INFEASIBLE_RECOVERED:
            ja = _oracle_cost(A0, B0, ROLLOUT, dx, None, U, np.array([a.alpha]), 1)[0]
            jb = _oracle_cost(A0, B0, ROLLOUT, dx, None, U, np.array([b.alpha]), 1)[0]
            assert jb <= ja * (1 + 1e-8) + 1e-9
            differ += abs(a.alpha - b.alpha) > 1e-9
        sat.reset()
        rol.reset()
    assert differ >= 5


def test_a_scenario_file_takes_the_policy(tmp_path):
    from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR

    text = (PAPER_SCENARIO_DIR / "lmt-late.toml").read_text()
    assert 'policy = "saturate"' in text
    path = tmp_path / "lmt-late-rollout.toml"
    path.write_text(text.replace('policy = "saturate"', 'policy = "rollout"', 1))
    assert load_scenario(path).controller_config.policy.value == "rollout"
    path.write_text(text.replace('policy = "saturate"', 'policy = "rollout"\nrollout_scope = "constrained"', 1))
    assert load_scenario(path).controller_config.rollout_scope.value == "constrained"
    path.write_text(text.replace('policy = "saturate"', 'rollout_scope = "constrained"', 1))
    with pytest.raises(ValueError, match="rollout_scope"):
        load_scenario(path)


RANKED = ControllerConfig(policy="rollout", rollout_scope="constrained")
# The candidates in the policy's documented order (robotmpc.problem.layout.rollout_grid),
# written out here: the vertices, then the rest of the 0.1 grid row by row.
ORDER = {
    1: [(0.0,), (1.0,)] + [(i / 10,) for i in range(1, 10)],
    2: [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]
    + [(i / 10, j / 10) for i in range(11) for j in range(11 - i) if (i, j) not in ((0, 0), (10, 0), (0, 10))],
}


def test_the_grid_is_the_documented_list_in_its_order():
    from robotmpc.problem.layout import rollout_grid

    assert rollout_grid(1) == ORDER[1]
    assert len(ORDER[2]) == 66 and rollout_grid(2) == ORDER[2]


def _constrained_case(rng):
    """A kick whose LQ plan breaks a row, mostly with a feasible point somewhere."""
    return kicked_window(rng, hard=False, bound=0.9)


@pytest.mark.parametrize("cls", [LM, LMT], ids=["lm", "lmt"])
def test_the_constrained_scope_ranks_every_constrained_cycle_without_a_qp(la, cls):
    """Every cycle whose LQ plan breaks a row is ranked (feasible or not), by
    the oracle's argmin; the others stay plain LQ."""
    rng = np.random.default_rng(2323)
    n = 1 if cls is LM else 2
    ctrl = cls(RANKED, linalg=la, backend="python")
    qp = cls(ROLLOUT, linalg=la, backend="python")
    ranked = feasible_elsewhere = 0
    for case in range(200):
        dx, U = _constrained_case(rng)
        ctrl.reset()
        qp.reset()
        res, ref = ctrl.compute(dx, U, model=(A0, B0)), qp.compute(dx, U, model=(A0, B0))
        if ref.status is ControlStatus.OPTIMAL_UNCONSTRAINED:
            assert res.status is ControlStatus.OPTIMAL_UNCONSTRAINED
            np.testing.assert_allclose(res.du, ref.du, rtol=0, atol=1e-12)
            continue
        assert res.status is ControlStatus.ROLLOUT_RANKED, (case, res.status)
        assert res.qp_iterations == 0 and res.solver_status.startswith("not-run (ranked by rollout)")
        ranked += 1
        feasible_elsewhere += ref.status is ControlStatus.OPTIMAL_CONSTRAINED
        theta = np.array([res.alpha] if n == 1 else [res.alpha, res.beta])
        # (the cost, not the point: without a tail LMT's alpha is void, so points tie)
        costs = _oracle_costs(A0, B0, RANKED, dx, None, U, ORDER[n], n)
        chosen = _oracle_cost(A0, B0, RANKED, dx, None, U, theta, n)[0]
        assert tuple(theta.tolist()) in ORDER[n] and chosen <= min(costs) * (1 + 1e-9), (case, theta)
    assert ranked >= 40 and feasible_elsewhere >= 12, (ranked, feasible_elsewhere)


def test_the_deadline_pays_for_whole_candidates_the_vertices_first(la):
    """deadline_us = 150 leaves 50 us after the 100 us reserve; a paper-sized
    candidate is budgeted 50 steps x (20 + 3*16 + 3*8 + 4) ns = 4.8 us, and the
    setup one candidate, so 9 are ranked: the argmin over the first 9 of the
    list, marked as cut."""
    rng = np.random.default_rng(77)
    cut = LMT(
        ControllerConfig(policy="rollout", rollout_scope="constrained", deadline_us=150.0), linalg=la, backend="python"
    )
    seen = differs = 0
    for _ in range(150):
        # a first, unconstrained cycle leaves a tail, so that alpha is not void
        cut.reset()
        dx1 = rng.normal(scale=[0.01, 0.1, 0.01, 0.1])
        if cut.compute(dx1, np.zeros((N, 2)), model=(A0, B0)).status is not ControlStatus.OPTIMAL_UNCONSTRAINED:
            continue
        K = _oracle_cost(A0, B0, RANKED, dx1, None, np.zeros((N, 2)), np.zeros(2), 2)[1]
        tail = (A0 - B0 @ K) @ dx1
        dx, U = _infeasible_case(rng)
        res = cut.compute(dx, U, model=(A0, B0))
        if res.status is ControlStatus.OPTIMAL_UNCONSTRAINED:
            continue
        assert res.status is ControlStatus.DEADLINE_FALLBACK, res.status
        assert res.solver_status.endswith("; rollout: 9 of 66 paid")
        costs = list(_oracle_costs(A0, B0, RANKED, dx, tail, U, ORDER[2], 2))
        chosen = _oracle_cost(A0, B0, RANKED, dx, tail, U, np.array([res.alpha, res.beta]), 2)[0]
        assert (res.alpha, res.beta) in ORDER[2][:9] and chosen <= min(costs[:9]) * (1 + 1e-9)
        seen += 1
        differs += min(costs) < min(costs[:9]) * (1 - 1e-6)
    assert seen >= 30 and differs >= 3, (seen, differs)


def test_another_scope_needs_the_rollout_policy():
    from robotmpc.model.contract import InputError

    with pytest.raises(InputError, match="rollout_scope.*rollout policy only"):
        ControllerConfig(rollout_scope="constrained")
    with pytest.raises(InputError, match="rollout_scope.*must be one of"):
        ControllerConfig(policy="rollout", rollout_scope="everywhere")
    assert ControllerConfig(policy="rollout", rollout_scope="constrained").to_dict()["rollout_scope"] == "constrained"
