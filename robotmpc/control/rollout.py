"""The rollout policy's ranking: what a clipped plan would do, on the cycle's linear model.

When no point of the simplex meets every horizon row, the saturate policy
applies the pure candidate that asks least beyond the limits, whatever the
clipped command then does. The rollout policy (`InfeasibilityPolicy.ROLLOUT`)
ranks candidates by that instead: each candidate's predicted input plan
``du_0 .. du_{N-1}`` is clipped to the limits, ``clip(U_N,i + du_i, -u_max,
u_max) - U_N,i``, and rolled out open loop on the linear model from ``dx``,

    x_{i+1} = A x_i + B du_i,   J = sum_i (x_i' Q x_i + du_i' R du_i) + x_N' P x_N,

with P the LQ cost-to-go. The candidates are the simplex's vertices and a
regular grid on it (`robotmpc.problem.layout.rollout_grid`), in a fixed
order; the least cost wins, ties within `robotmpc.problem.layout.TIE_REL` to
the first. The deadline pays for whole candidates
(`robotmpc.problem.layout.rollout_candidate_ns`): a cycle short of budget
ranks the first ones of the list, the vertices first.

Plain functions on arrays: shapes below, radians and newton-metres.
"""

from __future__ import annotations

import numpy as np

from ..problem.layout import TIE_REL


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
