"""Independent LQ oracles for the tests: scipy's DARE and a Kronecker Stein solve."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla


def dare_gain(A, B, Q, R):
    """Stabilising DARE solution by scipy and its gain (u = -K x).

    Returns
    -------
    K : ndarray (m, n)
    P : ndarray (n, n)
    """
    P = sla.solve_discrete_are(A, B, Q, R)
    P = 0.5 * (P + P.T)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A), P


def stein_kron(F1, F2, C):
    """X = F1' X F2 + C by one Kronecker linear solve (column-major vec)."""
    n = F1.shape[0]
    M = np.eye(n * n) - np.kron(F2.T, F1.T)
    return np.linalg.solve(M, C.reshape(-1, order="F")).reshape(n, n, order="F")
