"""The same LMT computed the plain way, to show what the generated pipeline buys.

`NaiveLinearAlgebra` has `CycleLinearAlgebra`'s interface but does each
cycle with scipy (solve_discrete_are twice, solve_discrete_lyapunov on the
8-state block system) and a numpy loop for the horizon; `CasadiModel`
linearises with CasADi's own Function call instead of the compiled C. The
algorithm is unchanged, so the results agree with the fast path to solver
precision; only the time differs.
"""

from __future__ import annotations

import numpy as np

from ..model.symbolic import build_functions
from ..native.arm import Arm
from .linalg import cost_matrix_scipy, riccati_scipy


class NaiveLinearAlgebra:
    """scipy/numpy per-cycle linear algebra (the benchmark's `naive` peer)."""

    fallbacks = 0

    def riccati(self, A, B, Q, R):
        return riccati_scipy(A, B, Q, R)

    def cost_matrix(self, A, B, K_lq, K_ml, P_lq, Q, R):
        return cost_matrix_scipy(A, B, K_lq, K_ml, Q, R)

    def prediction(self, A, B, K_lq, K_ml, V, horizon):
        nx, nu = B.shape
        Phi_lq = A - B @ K_lq
        Phi_ml = A - B @ K_ml
        W, Z = V[:nx].copy(), V[nx:].copy()
        DU = np.empty((nu * horizon, 3))
        DX = np.empty((nx * horizon, 3))
        for i in range(horizon):
            DU[nu * i : nu * (i + 1)] = -K_lq @ W - K_ml @ Z
            DX[nx * i : nx * (i + 1)] = W + Z
            W = Phi_lq @ W
            Z = Phi_ml @ Z
        return DU, DX

    def lq_prediction(self, A, B, K_lq, w, horizon):
        nx = A.shape[0]
        z = np.zeros((2 * nx, 3))
        z[:nx, 0] = w
        DU, DX = self.prediction(A, B, K_lq, np.zeros_like(K_lq), z, horizon)
        return DU[:, 0], DX[:, 0]


class CasadiModel:
    """An arm whose `linearize` is CasADi's own in-process Function call."""

    def __init__(self, arm: Arm):
        self.params = arm.params
        if arm.robot is not None:
            from ..model.robot_functions import build_functions as robot_functions

            self._f = robot_functions(arm.robot, prefix="naive")["linearize"]
        else:
            self._f = build_functions(arm.params, prefix="naive")["linearize"]

    @property
    def dt(self) -> float:
        return self.params.dt

    def linearize(self, x, u):
        A_t, B_t = self._f(x, u)
        return np.array(A_t).T, np.array(B_t).T
