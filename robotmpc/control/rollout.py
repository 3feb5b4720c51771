"""The rollout policy's ranking: what a clipped plan would do, on the cycle's linear model.

When no point of the simplex meets every horizon row, the saturate policy
applies the pure candidate that asks least beyond the limits, whatever the
clipped command then does. The rollout policy (`InfeasibilityPolicy.ROLLOUT`)
ranks candidates by that instead: each candidate's predicted input plan
``du_0 .. du_{N-1}`` is clipped to the limits, ``clip(U_N,i + du_i, -u_max,
u_max) - U_N,i``, and rolled out open loop on the linear model from ``dx``,

    x_{i+1} = A x_i + B du_i,   J = sum_i (x_i' Q x_i + du_i' R du_i) + x_N' P x_N,

with P the LQ cost-to-go. The candidates are the simplex's vertices and a
regular grid on it (`simplex_grid`), in a fixed order; the least cost wins,
ties within `robotmpc.problem.layout.TIE_REL` to the first.

Plain functions on arrays: shapes below, radians and newton-metres.
"""

from __future__ import annotations

import numpy as np

from ..problem.layout import TIE_REL

GRID_STEP = 0.1  # the grid's spacing along each interpolation weight


def simplex_grid(n: int, step: float = GRID_STEP) -> np.ndarray:
    """The candidates: the vertices first (0, then each unit vector), then every
    point of the ``step`` grid on ``{theta >= 0, sum(theta) <= 1}``.

    Parameters
    ----------
    n : int
        Interpolation weights: 1 (LM) or 2 (LMT).
    step : float
        Grid spacing; 1 / step must be an integer.

    Returns
    -------
    ndarray, shape (C, n)
        C = n + 1 + the grid's other points (LM: 11 in all; LMT: 66).
    """
    m = int(round(1.0 / step))
    if n not in (1, 2) or m < 1 or abs(m * step - 1.0) > 1e-12:
        raise ValueError(f"a grid of step 1/k on the 1- or 2-simplex, got n={n}, step={step}")
    vertices = np.vstack([np.zeros(n), np.eye(n)])
    if n == 1:
        grid = [(i / m,) for i in range(m + 1)]
    else:
        grid = [(i / m, j / m) for i in range(m + 1) for j in range(m + 1 - i)]
    rest = [g for g in grid if not any(np.allclose(g, v) for v in vertices)]
    return np.vstack([vertices, np.array(rest, dtype=float).reshape(-1, n)])


def rollout_costs(A, B, Q, R, P, dx, plans, lo, hi) -> np.ndarray:
    """The clipped open-loop rollout cost of each candidate's input plan.

    Parameters
    ----------
    A, B : ndarray (nx, nx), (nx, nu)
        The cycle's discrete model.
    Q, R : ndarray (nx, nx), (nu, nu)
        Stage weights.
    P : ndarray (nx, nx)
        Terminal weight (the LQ cost-to-go P_LQ).
    dx : ndarray (nx,)
        The state deviation the rollouts start from.
    plans : ndarray (C, N, nu)
        Each candidate's predicted input deviations du_0 .. du_{N-1} [N m].
    lo, hi : ndarray (N, nu)
        The deviations the limits allow, ``-u_max - U_N,i`` and ``u_max - U_N,i``.

    Returns
    -------
    ndarray (C,)
        J of each candidate.
    """
    du = np.minimum(np.maximum(plans, lo), hi)
    x = np.tile(dx, (du.shape[0], 1))
    J = np.zeros(du.shape[0])
    for i in range(du.shape[1]):
        u = du[:, i, :]
        J += np.einsum("ci,ij,cj->c", x, Q, x) + np.einsum("ci,ij,cj->c", u, R, u)
        x = x @ A.T + u @ B.T
    return J + np.einsum("ci,ij,cj->c", x, P, x)


def rank(costs) -> int:
    """The first candidate whose cost is within `TIE_REL` of the least; -1 if
    no cost is finite."""
    J = np.asarray(costs, dtype=float)
    J = np.where(np.isfinite(J), J, np.inf)
    if not np.isfinite(J).any():
        return -1
    bar = float(J.min())
    bar += TIE_REL * abs(bar)
    return int(np.flatnonzero(J <= bar)[0])
