"""The rollout policy's ranking: what a clipped command would do, on the cycle's linear model.

When no point of the simplex meets every horizon row, the saturate policy
applies the pure candidate that asks least beyond the limits, whatever the
clipped command then does. The rollout policy (`InfeasibilityPolicy.ROLLOUT`)
ranks candidates by that instead. A candidate theta splits the deviation
``dx = w_0 + z_0`` (LM: ``z_0 = alpha dx``; LMT: ``z_0 = dx - w_0`` with
``w_0 = (1 - alpha - beta) dx + alpha t``); its mean-level part follows its
own plan, ``z_{i+1} = (A - B K_ML) z_i``, the LQ gain acts on the rest of the
state, and the command is clipped to the limits every step:

    du_i = clip(U_N,i - K_LQ (x_i - z_i) - K_ML z_i, -u_max, u_max) - U_N,i,
    x_{i+1} = A x_i + B du_i,   x_0 = dx,
    J = sum_{i<N} (x_i' Q x_i + du_i' R du_i) + x_N' P_LQ x_N.

Without clipping this is the candidate's own plan and J its interpolation
cost. With clipping, the LQ gain answers what the clipped steps left
undone, as the next cycles' LQ part would: the pure LQ candidate (theta = 0)
is then LQ under saturation, so the ranking never predicts worse than what
plain LQ would do on the model. (Rolling the clipped plan out open loop
instead was measured and rejected: docs, "The rollout policy".)

The candidates are the simplex's vertices and a regular grid on it
(`robotmpc.problem.layout.rollout_grid`), in a fixed order; the least cost
wins, ties within `robotmpc.problem.layout.TIE_REL` to the first. The
deadline pays for whole candidates (`robotmpc.problem.layout.rollout_candidate_ns`): a
cycle short of budget ranks the first ones of the list, the vertices first.

Plain functions on arrays: shapes below, radians and newton-metres.
"""

from __future__ import annotations

import numpy as np

from ..problem.layout import TIE_REL


def rollout_costs(A, B, Q, R, P, K_lq, K_ml, dx, z0, lo, hi) -> np.ndarray:
    """The clipped closed-loop rollout cost of each candidate (the module's definition).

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
    z0 : ndarray (C, nx)
        Each candidate's mean-level part of ``dx``.
    lo, hi : ndarray (N, nu)
        The deviations the limits allow, ``-u_max - U_N,i`` and ``u_max - U_N,i`` [N m].

    Returns
    -------
    ndarray (C,)
        J of each candidate.
    """
    F_ml = (A - B @ K_ml).T
    x = np.tile(dx, (z0.shape[0], 1))
    z = np.array(z0, dtype=float)
    J = np.zeros(z.shape[0])
    for i in range(lo.shape[0]):
        u = np.minimum(np.maximum(-((x - z) @ K_lq.T) - z @ K_ml.T, lo[i]), hi[i])
        J += np.einsum("ci,ij,cj->c", x, Q, x) + np.einsum("ci,ij,cj->c", u, R, u)
        x = x @ A.T + u @ B.T
        z = z @ F_ml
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
