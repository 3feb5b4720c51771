"""The controllers' per-cycle linear algebra (generated C) against independent oracles.

Oracles are written here from first principles: scipy's DARE solver for the
gains, Kronecker-product Stein solves and long explicit simulations for the
cost matrix, explicit matrix powers for the prediction. The library's own
scipy fallbacks (``riccati_scipy``, ``cost_matrix_scipy``) are deliberately
not used as references.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import random_arm_point
from oracles.lq import dare_gain, stein_kron

from robotmpc.control import ControllerConfig, CycleLinearAlgebra

CFG = ControllerConfig()
Q = np.array(CFG.Q)
R = np.array(CFG.R)
ML = CFG.ml_factor


# ----------------------------------------------------------------- oracles
def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


def spectral_radius(M):
    return float(np.max(np.abs(np.linalg.eigvals(M))))


# ------------------------------------------------------------------ inputs
def arm_models(arm, seed, n):
    rng = np.random.default_rng(seed)
    return [arm.linearize(*random_arm_point(rng)) for _ in range(n)]


def random_systems(seed, n):
    """Random 4x4 A scaled to spectral radius in [0.5, 1.2], random B (2 inputs);
    kept only if stabilisable (PBH test on the unstable eigenvalues)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        A = rng.normal(size=(4, 4))
        A *= rng.uniform(0.5, 1.2) / spectral_radius(A)
        B = rng.normal(size=(4, 2))
        ok = all(
            np.linalg.matrix_rank(np.hstack([A - lam * np.eye(4), B]), tol=1e-6) == 4
            for lam in np.linalg.eigvals(A)
            if abs(lam) >= 1.0
        )
        if ok:
            out.append((A, B))
    return out


# ----------------------------------------------------------------- riccati
def _check_riccati(la, models, R_used):
    before = la.fallbacks
    bad = []
    for k, (A, B) in enumerate(models):
        K, P = la.riccati(A, B, Q, R_used)
        K_ref, P_ref = dare_gain(A, B, Q, R_used)
        assert K.shape == (2, 4) and P.shape == (4, 4)
        eK, eP = rel(K, K_ref), rel(P, P_ref)
        if not (eK <= 1e-8 and eP <= 1e-8):
            bad.append((k, eK, eP))
        # The gain really stabilises.
        assert spectral_radius(A - B @ K) < 1.0
    fell_back = la.fallbacks - before
    assert not bad and fell_back == 0, (
        f"{len(bad)} of {len(models)} gains/P differ from scipy's DARE by more than 1e-8 relative "
        f"(index, rel K, rel P): {bad}; {fell_back} of {len(models)} solves fell back to scipy "
        "(the generated doubling missed its residual tolerance)"
    )


@pytest.mark.parametrize("factor", [1.0, ML], ids=["R", "R_ml"])
def test_riccati_matches_scipy_on_arm_linearisations(la, arm, factor):
    _check_riccati(la, arm_models(arm, 11, 40), R * factor)


@pytest.mark.parametrize("factor", [1.0, ML], ids=["R", "R_ml"])
def test_riccati_matches_scipy_on_random_stabilisable_systems(la, factor):
    _check_riccati(la, random_systems(12, 100), R * factor)


def test_riccati_fallback_is_counted_and_correct(arm):
    """With an impossible residual tolerance every solve falls back, is counted,
    and still returns the DARE solution."""
    strict = CycleLinearAlgebra(tol=1e-300)
    ((A, B),) = arm_models(arm, 13, 1)
    K, P = strict.riccati(A, B, Q, R)
    assert strict.fallbacks == 1
    K_ref, P_ref = dare_gain(A, B, Q, R)
    assert rel(K, K_ref) < 1e-10 and rel(P, P_ref) < 1e-10
    K2, _ = dare_gain(A, B, Q, R * ML)
    Pc = strict.cost_matrix(A, B, K, K2, P, Q, R)
    assert strict.fallbacks == 2
    assert Pc.shape == (8, 8)


# ------------------------------------------------------------- cost matrix
def summed_cost(A, B, K1, K2, W0, Z0, rho):
    """sum_i x_i'Q x_i + du_i'R du_i of the two-mode prediction, by explicit
    simulation (columns of W0, Z0 are independent initial splits), long
    enough that the neglected tail is below 1e-16 relative."""
    steps = max(5000, math.ceil(math.log(1e-17) / math.log(rho)) + 1)
    F1, F2 = A - B @ K1, A - B @ K2
    W, Z = W0.copy(), Z0.copy()
    J = np.zeros(W0.shape[1])
    for _ in range(steps):
        X = W + Z
        U = -K1 @ W - K2 @ Z
        J += np.einsum("ik,ij,jk->k", X, Q, X) + np.einsum("ik,ij,jk->k", U, R, U)
        W = F1 @ W
        Z = F2 @ Z
    return J


def _cost_cases(arm):
    cases = [("arm", A, B) for A, B in arm_models(arm, 21, 8)]
    n_rand = 0
    for A, B in random_systems(22, 40):
        K1, _ = dare_gain(A, B, Q, R)
        K2, _ = dare_gain(A, B, Q, R * ML)
        # Keep the explicit sums affordable: slow modes need very long sums.
        if max(spectral_radius(A - B @ K1), spectral_radius(A - B @ K2)) < 0.995:
            cases.append(("random", A, B))
            n_rand += 1
        if n_rand == 8:
            break
    assert n_rand == 8
    return cases


def test_cost_matrix_equals_summed_two_mode_cost(la, arm):
    rng = np.random.default_rng(23)
    before = la.fallbacks
    for kind, A, B in _cost_cases(arm):
        K1, P1 = dare_gain(A, B, Q, R)
        K2, _ = dare_gain(A, B, Q, R * ML)
        P = la.cost_matrix(A, B, K1, K2, P1, Q, R)
        assert P.shape == (8, 8)
        scale = np.abs(P).max()
        assert np.abs(P - P.T).max() <= 1e-12 * scale, "P not symmetric"
        assert np.linalg.eigvalsh(P).min() >= -1e-9 * scale, "P not PSD"
        # P11 is the LQ Riccati solution.
        assert rel(P[:4, :4], P1) < 1e-12
        # Against the long explicit sum, from random splits.
        W0 = rng.normal(size=(4, 6))
        Z0 = rng.normal(size=(4, 6))
        rho = max(spectral_radius(A - B @ K1), spectral_radius(A - B @ K2))
        J = summed_cost(A, B, K1, K2, W0, Z0, rho)
        V = np.vstack([W0, Z0])
        J_P = np.einsum("ik,ij,jk->k", V, P, V)
        np.testing.assert_allclose(J_P, J, rtol=1e-8, err_msg=f"{kind} system")
        # Blocks against an independent Kronecker Stein solve.
        F1, F2 = A - B @ K1, A - B @ K2
        P12 = stein_kron(F1, F2, Q + K1.T @ R @ K2)
        P22 = stein_kron(F2, F2, Q + K2.T @ R @ K2)
        assert rel(P[:4, 4:], P12) < 1e-8
        assert rel(P[4:, :4], P12.T) < 1e-8
        assert rel(P[4:, 4:], P22) < 1e-8
    assert la.fallbacks == before, "cost_matrix fell back to scipy"


def test_cost_matrix_end_to_end_from_generated_gains(la, arm):
    """The pipeline's own chain: generated gains -> generated P, against the sum."""
    rng = np.random.default_rng(24)
    before = la.fallbacks
    for A, B in arm_models(arm, 25, 4):
        K1, P1 = la.riccati(A, B, Q, R)
        K2, _ = la.riccati(A, B, Q, R * ML)
        P = la.cost_matrix(A, B, K1, K2, P1, Q, R)
        W0, Z0 = rng.normal(size=(4, 4)), rng.normal(size=(4, 4))
        rho = max(spectral_radius(A - B @ K1), spectral_radius(A - B @ K2))
        J = summed_cost(A, B, K1, K2, W0, Z0, rho)
        V = np.vstack([W0, Z0])
        np.testing.assert_allclose(np.einsum("ik,ij,jk->k", V, P, V), J, rtol=1e-8)
        # And the cost of the pure LQ split is x'P_LQ x with scipy's P.
        _, P_ref = dare_gain(A, B, Q, R)
        x = rng.normal(size=4)
        v = np.r_[x, np.zeros(4)]
        assert abs(v @ P @ v - x @ P_ref @ x) <= 1e-8 * (x @ P_ref @ x)
    assert la.fallbacks == before


# -------------------------------------------------------------- prediction
@pytest.mark.parametrize("horizon", [1, 37, 100, 163])
def test_prediction_equals_matrix_power_formulas(la, arm, horizon):
    rng = np.random.default_rng(31 + horizon)
    models = arm_models(arm, 32, 3) + random_systems(33, 3)
    for A, B in models:
        K1, _ = dare_gain(A, B, Q, R)
        K2, _ = dare_gain(A, B, Q, R * ML)
        V = rng.normal(size=(8, 3))
        DU, DX = la.prediction(A, B, K1, K2, V, horizon)
        assert DU.shape == (2 * horizon, 3) and DX.shape == (4 * horizon, 3)
        DU, DX = np.array(DU), np.array(DX)
        F1, F2 = A - B @ K1, A - B @ K2
        W, Z = V[:4], V[4:]
        for i in range(horizon):
            M1 = np.linalg.matrix_power(F1, i)
            M2 = np.linalg.matrix_power(F2, i)
            du = -K1 @ M1 @ W - K2 @ M2 @ Z
            x = M1 @ W + M2 @ Z
            tol_u = 1e-10 * (np.abs(K1).max() + np.abs(K2).max()) * np.abs(V).max()
            tol_x = 1e-10 * np.abs(V).max()
            np.testing.assert_allclose(DU[2 * i : 2 * i + 2], du, rtol=0, atol=tol_u, err_msg=f"du row {i}")
            np.testing.assert_allclose(DX[4 * i : 4 * i + 4], x, rtol=0, atol=tol_x, err_msg=f"x row {i}")
