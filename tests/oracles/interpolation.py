"""The (alpha, beta) interpolation QP of LM and LMT, rebuilt independently.

From scipy's DARE gains (`oracles.lq`), Kronecker Stein solves of the cost
matrix and explicit predictions; solved by the exact active-set enumerator of
`oracles.qp_exact`; feasibility margins from an LP (scipy's HiGHS). None of
it uses robotmpc's own pipeline (tests/test_controllers_qp.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog

from robotmpc.control import ControllerConfig

from .lq import dare_gain, stein_kron
from .qp_exact import solve_qp_exact


@dataclass
class Model:
    """Oracle quantities of one (A, B) under one config."""

    A: np.ndarray
    B: np.ndarray
    cfg: ControllerConfig
    K1: np.ndarray = field(init=False)
    K2: np.ndarray = field(init=False)
    Phi1: np.ndarray = field(init=False)
    Phi2: np.ndarray = field(init=False)
    P: np.ndarray = field(init=False)

    def __post_init__(self):
        Q, R = np.array(self.cfg.Q), np.array(self.cfg.R)
        self.K1, P1 = dare_gain(self.A, self.B, Q, R)
        self.K2, _ = dare_gain(self.A, self.B, Q, R * self.cfg.ml_factor)
        self.Phi1 = F1 = self.A - self.B @ self.K1
        self.Phi2 = F2 = self.A - self.B @ self.K2
        P12 = stein_kron(F1, F2, Q + self.K1.T @ R @ self.K2)
        P22 = stein_kron(F2, F2, Q + self.K2.T @ R @ self.K2)
        P = np.block([[P1, P12], [P12.T, P22]])
        self.P = 0.5 * (P + P.T)

    def predict(self, v, n):
        """du_i (n, 2[, m]) and x_i (n, 4[, m]) of the split(s) v = [w; z] (8,) or (8, m)."""
        w, z = v[:4].copy(), v[4:].copy()
        du, x = np.empty((n, 2) + v.shape[1:]), np.empty((n, 4) + v.shape[1:])
        for i in range(n):
            du[i] = -self.K1 @ w - self.K2 @ z
            x[i] = w + z
            w = self.Phi1 @ w
            z = self.Phi2 @ z
        return du, x


@dataclass
class OracleQP:
    s0: np.ndarray  # [w; z] = s0 + S theta
    S: np.ndarray
    H: np.ndarray  # J(theta) = J0 + f'theta + 0.5 theta'H theta
    f: np.ndarray
    J0: float
    rows: np.ndarray  # horizon rows: lo <= off + rows theta <= hi
    off: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    P: np.ndarray

    @property
    def n(self):
        return self.S.shape[1]

    def inequalities(self):
        """G theta <= h: finite horizon rows (both sides) and the simplex."""
        fu, fl = np.isfinite(self.hi), np.isfinite(self.lo)
        n = self.n
        G = np.vstack([self.rows[fu], -self.rows[fl], -np.eye(n), np.ones((1, n))])
        h = np.r_[self.hi[fu] - self.off[fu], self.off[fl] - self.lo[fl], np.zeros(n), 1.0]
        return G, h

    def solve(self):
        G, h = self.inequalities()
        return solve_qp_exact(self.H, self.f, G, h)

    def cost(self, theta):
        v = self.s0 + self.S @ theta
        return float(v @ self.P @ v)

    def violation(self, theta):
        g = self.off + self.rows @ theta
        return float(max(0.0, np.max(self.lo - g), np.max(g - self.hi)))

    def min_violation(self):
        """Smallest achievable worst violation over the simplex (an LP); < 0
        means strictly feasible with that margin."""
        fu, fl = np.isfinite(self.hi), np.isfinite(self.lo)
        n = self.n
        A_ub = np.vstack(
            [
                np.c_[self.rows[fu], -np.ones(fu.sum())],
                np.c_[-self.rows[fl], -np.ones(fl.sum())],
                np.c_[np.ones((1, n)), 0.0],
            ]
        )
        b_ub = np.r_[self.hi[fu] - self.off[fu], self.off[fl] - self.lo[fl], 1.0]
        res = linprog(
            np.r_[np.zeros(n), 1.0], A_ub=A_ub, b_ub=b_ub, bounds=[(0, None)] * n + [(None, None)], method="highs"
        )
        assert res.status == 0
        return float(res.fun)

    def vertices(self):
        return [np.zeros(self.n)] + [np.eye(self.n)[i] for i in range(self.n)]


def build_qp(model: Model, kind, dx, U, tail=None, X_nom=None) -> OracleQP:
    cfg = model.cfg
    n_h = cfg.horizon
    s0 = np.r_[dx, np.zeros(4)]
    if kind == "lm":
        S = np.r_[-dx, dx][:, None]
    else:
        t = dx if tail is None else tail
        S = np.column_stack([np.r_[t - dx, dx - t], np.r_[-dx, dx]])
    # Inputs du_0..du_{N-1}; states x_1..x_N (x_0 = dx cannot be changed by theta).
    du, xs = model.predict(np.column_stack([s0, S]), n_h + 1)  # (n_h+1, 2, 1+n), (n_h+1, 4, 1+n)
    du = du[:n_h].reshape(2 * n_h, -1)
    xs = xs[1:].reshape(4 * n_h, -1)
    off = [du[:, 0]]
    rows = [du[:, 1:]]
    lo = [(-cfg.u_max - U).ravel()]
    hi = [(cfg.u_max - U).ravel()]
    if cfg.has_state_bounds:
        off.append(xs[:, 0])
        rows.append(xs[:, 1:])
        lo.append((cfg.x_min - X_nom).ravel())
        hi.append((cfg.x_max - X_nom).ravel())
    P = model.P
    return OracleQP(
        s0,
        S,
        2 * S.T @ P @ S,
        2 * S.T @ P @ s0,
        float(s0 @ P @ s0),
        np.vstack(rows),
        np.concatenate(off),
        np.concatenate(lo),
        np.concatenate(hi),
        P,
    )


def theta_of(kind, r):
    return np.array([r.alpha]) if kind == "lm" else np.array([r.alpha, r.beta])


def next_tail(model: Model, kind, q: OracleQP, r):
    """The oracle's tail for the next cycle: Phi_LQ (this model) times the chosen w."""
    if kind != "lmt":
        return None
    w = (q.s0 + q.S @ theta_of(kind, r))[:4]
    return model.Phi1 @ w
