"""Tests for the exact tiny-QP oracle ``tests.oracles.qp_exact``."""

import numpy as np
import pytest
from scipy.optimize import minimize

from tests.oracles.qp_exact import ExactQPResult, solve_qp_exact

SIMPLEX_G = np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]])
SIMPLEX_H = np.array([0.0, 0.0, 1.0])
FEAS_TOL = 1e-9


def _obj(H, f, x):
    return 0.5 * x @ H @ x + f @ x


def _is_feasible(G, h, x, tol=FEAS_TOL):
    return bool(np.all(G @ x <= h + tol * (1.0 + np.abs(h))))


def _random_instance(rng):
    kind = rng.integers(3)  # 0: full rank, 1: rank 1, 2: zero Hessian
    if kind == 0:
        L = rng.normal(size=(2, 2))
    elif kind == 1:
        L = rng.normal(size=(2, 1))
    else:
        L = np.zeros((2, 1))
    H = L @ L.T * rng.uniform(0.1, 10.0)
    if rng.random() < 0.5:  # stationary point(s) near a random simplex point
        f = -H @ rng.dirichlet(np.ones(3))[:2] + 0.01 * rng.normal(size=2)
    else:
        f = rng.normal(size=2) * rng.uniform(0.1, 5.0)
    k = rng.integers(0, 6)
    normals = rng.normal(size=(k, 2))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    anchors = rng.dirichlet(np.ones(3), size=k)[:, :2]  # points in the simplex
    offsets = rng.uniform(-0.15, 0.5, size=k)
    G = np.vstack([SIMPLEX_G, normals])
    h = np.concatenate([SIMPLEX_H, np.einsum("ij,ij->i", normals, anchors) + offsets])
    return H, f, G, h


@pytest.fixture(scope="module")
def simplex_grid():
    t = np.linspace(0.0, 1.0, 2001)
    A, B = np.meshgrid(t, t, indexing="ij")
    mask = A + B <= 1.0 + 1e-12
    return A[mask], B[mask]


def _grid_best(H, f, G, h, grid):
    a, b = grid
    ok = np.ones(a.shape, dtype=bool)
    for g, hi in zip(G[3:], h[3:]):  # grid already satisfies the simplex rows
        ok &= g[0] * a + g[1] * b <= hi
    if not ok.any():
        return None
    a, b = a[ok], b[ok]
    vals = 0.5 * (H[0, 0] * a * a + 2.0 * H[0, 1] * a * b + H[1, 1] * b * b) + f[0] * a + f[1] * b
    return float(vals.min())


def _slsqp_best(H, f, G, h, rng, n_starts=5):
    cons = [{"type": "ineq", "fun": lambda x: h - G @ x, "jac": lambda x: -G}]
    starts = [np.array([1 / 3, 1 / 3])] + list(rng.dirichlet(np.ones(3), size=n_starts - 1)[:, :2])
    best = None
    for x0 in starts:
        res = minimize(
            lambda x: _obj(H, f, x),
            x0,
            jac=lambda x: H @ x + f,
            method="SLSQP",
            constraints=cons,
            options={"ftol": 1e-14, "maxiter": 500},
        )
        if res.success and _is_feasible(G, h, res.x, tol=1e-8):
            val = _obj(H, f, res.x)
            best = val if best is None else min(best, val)
    return best


def test_random_instances_vs_grid_and_slsqp(simplex_grid):
    rng = np.random.default_rng(20240611)
    n_feasible = n_infeasible = n_slsqp = 0
    for _ in range(200):
        H, f, G, h = _random_instance(rng)
        res = solve_qp_exact(H, f, G, h)
        grid = _grid_best(H, f, G, h, simplex_grid)
        if grid is not None:
            assert res.feasible
        if not res.feasible:
            assert grid is None and res.x is None and np.isnan(res.objective)
            n_infeasible += 1
            continue
        n_feasible += 1
        assert _is_feasible(G, h, res.x)
        assert res.objective == pytest.approx(_obj(H, f, res.x), rel=1e-12, abs=1e-12)
        if grid is not None:
            assert res.objective <= grid + 1e-9 * (1.0 + abs(grid))
        slsqp = _slsqp_best(H, f, G, h, rng)
        if slsqp is not None:
            n_slsqp += 1
            assert abs(res.objective - slsqp) <= 1e-6 * max(1.0, abs(slsqp))
    assert n_feasible >= 100 and n_infeasible >= 1 and n_slsqp >= 100


def _simplex_case(H, f):
    return solve_qp_exact(np.asarray(H, float), np.asarray(f, float), SIMPLEX_G, SIMPLEX_H)


def test_unconstrained_optimum_inside_simplex():
    res = _simplex_case(np.eye(2), [-0.2, -0.3])
    assert isinstance(res, ExactQPResult) and res.feasible
    np.testing.assert_allclose(res.x, [0.2, 0.3], atol=1e-12)
    assert res.objective == pytest.approx(-0.065, abs=1e-12)


def test_optimum_on_edge():
    res = _simplex_case(np.eye(2), [-0.8, -0.8])
    np.testing.assert_allclose(res.x, [0.5, 0.5], atol=1e-12)
    assert res.objective == pytest.approx(-0.55, abs=1e-12)


def test_optimum_at_vertex():
    res = _simplex_case(np.eye(2), [-2.0, 1.0])
    np.testing.assert_allclose(res.x, [1.0, 0.0], atol=1e-12)
    assert res.objective == pytest.approx(-1.5, abs=1e-12)


@pytest.mark.parametrize("f, x_star, obj", [([1.0, 2.0], [0.0, 0.0], 0.0), ([-1.0, -2.0], [0.0, 1.0], -2.0)])
def test_zero_hessian_lp(f, x_star, obj):
    res = _simplex_case(np.zeros((2, 2)), f)
    np.testing.assert_allclose(res.x, x_star, atol=1e-12)
    assert res.objective == pytest.approx(obj, abs=1e-12)


def test_rank_one_hessian_line_of_minimisers():
    res = _simplex_case([[1.0, 0.0], [0.0, 0.0]], [-0.3, 0.0])
    assert res.feasible and _is_feasible(SIMPLEX_G, SIMPLEX_H, res.x)
    assert res.x[0] == pytest.approx(0.3, abs=1e-12)
    assert res.objective == pytest.approx(-0.045, abs=1e-12)


def test_rank_one_hessian_unbounded_direction_cut_by_simplex():
    # Objective decreases without bound along beta; simplex caps it at alpha+beta=1.
    res = _simplex_case([[1.0, 0.0], [0.0, 0.0]], [0.0, -1.0])
    np.testing.assert_allclose(res.x, [0.0, 1.0], atol=1e-12)
    assert res.objective == pytest.approx(-1.0, abs=1e-12)


def test_degenerate_feasible_segment():
    G = np.vstack([SIMPLEX_G, [[-1.0, -1.0]]])
    h = np.concatenate([SIMPLEX_H, [-1.0]])  # forces alpha + beta == 1
    res = solve_qp_exact(np.eye(2), np.array([0.0, 0.0]), G, h)
    np.testing.assert_allclose(res.x, [0.5, 0.5], atol=1e-12)


@pytest.mark.parametrize("extra_g, extra_h", [([-1.0, -1.0], -2.0), ([0.0, 0.0], -1.0), ([1.0, 0.0], -0.1)])
def test_infeasible(extra_g, extra_h):
    G = np.vstack([SIMPLEX_G, [extra_g]])
    h = np.concatenate([SIMPLEX_H, [extra_h]])
    res = solve_qp_exact(np.eye(2), np.zeros(2), G, h)
    assert not res.feasible and res.x is None and np.isnan(res.objective)


@pytest.mark.parametrize(
    "H, f, G, h, x_star, obj",
    [
        ([[2.0]], [-1.0], [[-1.0], [1.0]], [0.0, 1.0], 0.5, -0.25),
        ([[2.0]], [-1.0], [[-1.0], [1.0]], [0.0, 0.3], 0.3, -0.21),
        ([[0.0]], [1.0], [[-1.0], [1.0]], [1.0, 2.0], -1.0, -1.0),
        ([[0.0]], [-1.0], [[-2.0], [4.0], [0.0]], [2.0, 8.0, 1.0], 2.0, -2.0),
    ],
)
def test_one_dimensional(H, f, G, h, x_star, obj):
    res = solve_qp_exact(*(np.asarray(a, float) for a in (H, f, G, h)))
    assert res.feasible
    np.testing.assert_allclose(res.x, [x_star], atol=1e-12)
    assert res.objective == pytest.approx(obj, abs=1e-12)


def test_one_dimensional_infeasible():
    res = solve_qp_exact(np.array([[1.0]]), np.array([0.0]), np.array([[1.0], [-1.0]]), np.array([0.0, -1.0]))
    assert not res.feasible and res.x is None and np.isnan(res.objective)


I2, Z2 = np.eye(2), np.zeros(2)


@pytest.mark.parametrize(
    "H, f, G, h, tol",
    [
        (np.eye(3), np.zeros(3), np.zeros((1, 3)), np.zeros(1), 1e-9),  # n = 3
        (np.ones((2, 3)), Z2, SIMPLEX_G, SIMPLEX_H, 1e-9),  # H not square
        (I2, np.zeros(3), SIMPLEX_G, SIMPLEX_H, 1e-9),  # f wrong length
        (I2, Z2, np.ones((3, 3)), SIMPLEX_H, 1e-9),  # G wrong columns
        (I2, Z2, SIMPLEX_G, np.zeros(2), 1e-9),  # h wrong length
        (I2, Z2, np.zeros((0, 2)), np.zeros(0), 1e-9),  # no constraints
        (I2, Z2, SIMPLEX_G[0], SIMPLEX_H[:1], 1e-9),  # G 1-D
        (np.array([[1.0, np.nan], [np.nan, 1.0]]), Z2, SIMPLEX_G, SIMPLEX_H, 1e-9),
        (I2, np.array([np.inf, 0.0]), SIMPLEX_G, SIMPLEX_H, 1e-9),
        (I2, Z2, SIMPLEX_G, np.array([0.0, 0.0, np.nan]), 1e-9),
        (np.array([[1.0, 1.0], [0.0, 1.0]]), Z2, SIMPLEX_G, SIMPLEX_H, 1e-9),  # asymmetric
        (np.diag([1.0, -1.0]), Z2, SIMPLEX_G, SIMPLEX_H, 1e-9),  # indefinite
        (I2, Z2, SIMPLEX_G, SIMPLEX_H, -1.0),  # negative tol
        (I2, Z2, SIMPLEX_G, SIMPLEX_H, np.nan),  # non-finite tol
    ],
)
def test_bad_input_raises(H, f, G, h, tol):
    with pytest.raises(ValueError):
        solve_qp_exact(H, f, G, h, tol=tol)
