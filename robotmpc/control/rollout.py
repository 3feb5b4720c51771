"""The rollout policy's ranking: what holding a candidate would do, clipped, on the cycle's linear model.

When no point of the simplex meets every horizon row, the saturate policy
applies the pure candidate that asks least beyond the limits, whatever the
clipped command then does. The rollout policy (`InfeasibilityPolicy.ROLLOUT`)
ranks candidates by that instead: each candidate theta is held for the
horizon, as the controller's own feedback re-applied every step, and the
command is clipped to the limits every step. LM's split of the state is
``w = (1 - alpha) x``; LMT's is ``w = (1 - alpha - beta) x + alpha t`` with
its tail ``t`` carried along (``t_0``: this cycle's tail, ``dx`` without
one); ``z = x - w`` either way:

    du_i = clip(U_N,i - K_LQ w_i - K_ML z_i, -u_max, u_max) - U_N,i,
    x_{i+1} = A x_i + B du_i,   t_{i+1} = (A - B K_LQ) w_i,   x_0 = dx,
    J = sum_{i<N} (x_i' Q x_i + du_i' R du_i) + x_N' P_LQ x_N.

The pure LQ candidate (theta = 0) is LQ under saturation; the mean-level
one keeps its low gain. Two other rollouts were measured on the margin map
and rejected (docs, "The rollout policy"): the candidate's clipped plan open
loop (it underrates LQ under torque pushes), and its mean-level part on its
plan with LQ on the rest of the state (it overrates high gain under state
kicks).

The candidates are the simplex's vertices and a regular grid on it
(`robotmpc.problem.layout.rollout_grid`), in a fixed order; the least cost
wins, ties within `robotmpc.problem.layout.TIE_REL` to the first. The
deadline pays for whole candidates (`robotmpc.problem.layout.rollout_candidate_ns`):
a cycle short of budget ranks the first ones of the list, the vertices first.

Plain functions on arrays: shapes below, radians and newton-metres.
"""

from __future__ import annotations

import numpy as np

from ..problem.layout import TIE_REL


def rollout_costs(A, B, Q, R, P, K_lq, K_ml, dx, tail, thetas, lo, hi) -> np.ndarray:
    """The cost of holding each candidate, clipped, over the horizon (the module's definition).

    Parameters
    ----------
    A, B : ndarray (nx, nx), (nx, nu)
        The cycle's discrete model.
    Q, R : ndarray (nx, nx), (nu, nu)
        Stage weights.
    P : ndarray (nx, nx)
        Terminal weight (the LQ cost-to-go P_LQ).
    K_lq, K_ml : ndarray (nu, nx)
        The LQ and mean-level gains.
    dx : ndarray (nx,)
        The state deviation the rollouts start from.
    tail : ndarray (nx,)
        LMT's tail ``t_0`` (``dx`` without one; unused by LM).
    thetas : ndarray (C, n)
        The candidates: (alpha,) for LM, (alpha, beta) for LMT.
    lo, hi : ndarray (N, nu)
        The deviations the limits allow, ``-u_max - U_N,i`` and ``u_max - U_N,i`` [N m].

    Returns
    -------
    ndarray (C,)
        J of each candidate.
    """
    C, n = thetas.shape
    keep = 1.0 - thetas.sum(axis=1, keepdims=True)  # LM: 1 - alpha; LMT: 1 - alpha - beta
    to_tail = thetas[:, :1] if n == 2 else np.zeros((C, 1))
    F_lq = (A - B @ K_lq).T
    x = np.tile(dx, (C, 1))
    t = np.tile(tail, (C, 1))
    J = np.zeros(C)
    for i in range(lo.shape[0]):
        w = keep * x + to_tail * t
        u = np.minimum(np.maximum(-(w @ K_lq.T) - (x - w) @ K_ml.T, lo[i]), hi[i])
        J += np.einsum("ci,ij,cj->c", x, Q, x) + np.einsum("ci,ij,cj->c", u, R, u)
        x = x @ A.T + u @ B.T
        t = w @ F_lq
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
