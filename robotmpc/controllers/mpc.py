"""Full constrained linear MPC: the optimality reference for LMT.

Same relinearised model, horizon and input limits as LM/LMT, solved by OSQP
in the sparse (non-condensed) form, set up once and updated each cycle:

    min  sum_{i<N} dx_i' Q dx_i + du_i' R du_i  +  dx_N' P_LQ dx_N
    s.t. dx_0 = dx,  dx_{i+1} = A dx_i + B du_i,
         -u_max - U_N,k+i <= du_i <= u_max - U_N,k+i     (i < N)

The terminal weight P_LQ (the LQ Riccati solution of the same model) makes
the finite-horizon cost the infinite-horizon one whenever the LQ law meets
the limits beyond N, so its closed-loop J is directly comparable with LMT's.
"""

from __future__ import annotations

import time

import numpy as np
import osqp
import scipy.sparse as sp

from .config import ControllerConfig
from .base import NX, NU, Controller, _vector
from .qp import RHO0, Status
from .result import ControlResult, ControlStatus, PhaseTimes

_clock = time.perf_counter_ns


class MPC(Controller):
    """Sparse-form constrained linear MPC by OSQP (see module docstring).

    State bounds, if configured, are not imposed (the paper's results use
    input limits only); a ValueError says so rather than ignore them.
    """

    name = "mpc"
    n_params = 0

    def __init__(self, config: ControllerConfig | None = None, arm=None, linalg=None, directory=None):
        super().__init__(config, arm, linalg, directory)  # the Python backend: the peer has no C cycle
        c = self.config
        if c.has_state_bounds:
            raise ValueError("MPC peer: state bounds are not supported (input limits only)")
        N = c.horizon
        self._N = N
        nxv = NX * (N + 1)
        nv = nxv + NU * N
        self._nxv = nxv
        # Objective: block-diagonal P = 2 diag(Q, ..., Q, P_N, R, ..., R), upper triangle.
        blocks = [c.Q] * N + [np.ones((NX, NX))] + [c.R] * N
        P = sp.triu(sp.block_diag([2.0 * b for b in blocks], format="csc"), format="csc")
        # Fix the pattern of the terminal block to its full upper triangle.
        self._P = P
        self._terminal_ij = [(i, j) for j in range(NX) for i in range(j + 1)]
        self._P_terminal = self._locate(P, [(nxv - NX + i, nxv - NX + j) for i, j in self._terminal_ij])
        ti = np.array(self._terminal_ij)
        self._terminal_rows, self._terminal_cols = ti[:, 0], ti[:, 1]
        # Constraints: x0 = dx; x_{i+1} - A x_i - B u_i = 0; box on u.
        rows, cols, tags = [], [], []
        for i in range(NX):                      # x0 = dx
            rows.append(i), cols.append(i), tags.append(("I", 0, 0))
        for k in range(N):
            r0 = NX * (k + 1)
            for i in range(NX):
                rows.append(r0 + i), cols.append(NX * (k + 1) + i), tags.append(("I", 0, 0))
                for j in range(NX):
                    rows.append(r0 + i), cols.append(NX * k + j), tags.append(("A", i, j))
                for j in range(NU):
                    rows.append(r0 + i), cols.append(nxv + NU * k + j), tags.append(("B", i, j))
        n_eq = NX * (N + 1)
        for k in range(N):
            for j in range(NU):
                rows.append(n_eq + NU * k + j), cols.append(nxv + NU * k + j), tags.append(("I", 0, 0))
        m = n_eq + NU * N
        self._nv, self._m = nv, m
        order = np.arange(len(rows))
        A = sp.csc_matrix((order + 1.0, (rows, cols)), shape=(m, nv))
        perm = (A.data - 1).astype(int)          # CSC position -> tag index
        self._A_tags = [tags[i] for i in perm]
        self._Ax = np.array([1.0 if t[0] == "I" else 0.0 for t in self._A_tags])
        self._A_idx = {"A": [], "B": []}
        for pos, (kind, i, j) in enumerate(self._A_tags):
            if kind in ("A", "B"):
                self._A_idx[kind].append((pos, i, j))
        self._A_pos = {k: np.array([p for p, _, _ in v]) for k, v in self._A_idx.items()}
        self._A_ij = {k: (np.array([i for _, i, _ in v]), np.array([j for _, _, j in v])) for k, v in self._A_idx.items()}
        A.data[:] = 1.0
        self._l = np.zeros(m)
        self._u = np.zeros(m)
        self._n_eq = n_eq
        self._solver = osqp.OSQP()
        s = c.osqp
        self._solver.setup(P, np.zeros(nv), A, self._l, self._u, verbose=False, eps_abs=1e-6, eps_rel=1e-6,
                           max_iter=s.max_iter, polishing=False, warm_starting=True, rho=RHO0)

    def reset(self) -> None:
        """Forget OSQP's warm start before a new run."""
        super().reset()
        solver = getattr(self, "_solver", None)
        if solver is not None:
            solver.warm_start(x=np.zeros(self._nv), y=np.zeros(self._m))
            solver.update_settings(rho=RHO0)

    @staticmethod
    def _locate(P: sp.csc_matrix, entries):
        pos = []
        for i, j in entries:
            start, end = P.indptr[j], P.indptr[j + 1]
            hit = np.nonzero(P.indices[start:end] == i)[0]
            if hit.size != 1:
                raise RuntimeError("terminal block not in the pattern")
            pos.append(start + hit[0])
        return np.array(pos)

    def _finish(self, dx, A, B, K_lq, P_lq, u_nominal, x_nominal, ts):
        t0, t1, t2 = ts
        c, N = self.config, self._N
        Px = self._P.data.copy()
        Px[self._P_terminal] = 2.0 * P_lq[self._terminal_rows, self._terminal_cols]
        Ax = self._Ax
        Ax[self._A_pos["A"]] = -A[self._A_ij["A"]]
        Ax[self._A_pos["B"]] = -B[self._A_ij["B"]]
        t3 = _clock()
        U = _vector("u_nominal", u_nominal, (N, NU))
        l, u = self._l, self._u
        l[:NX] = dx
        u[:NX] = dx
        l[self._n_eq:] = (-c.u_max - U).ravel()
        u[self._n_eq:] = (c.u_max - U).ravel()
        t4 = _clock()
        self._solver.update(Px=Px, Ax=Ax, l=l, u=u)
        res = self._solver.solve(raise_error=False)
        status = Status(res.info.status_val)
        z = res.x
        t5 = _clock()
        ok = status is Status.OSQP_SOLVED and z is not None and np.all(np.isfinite(z))
        if ok:
            du = np.clip(z[self._nxv:self._nxv + NU], l[self._n_eq:self._n_eq + NU], u[self._n_eq:self._n_eq + NU])
            cstatus = ControlStatus.OPTIMAL_CONSTRAINED
            cost = float(res.info.obj_val)
        else:
            # Recovery: the LQ command clipped to the limits (always finite).
            du = np.clip(-K_lq @ dx, l[self._n_eq:self._n_eq + NU], u[self._n_eq:self._n_eq + NU])
            cstatus = ControlStatus.SOLVER_FAILED_RECOVERED
            cost = float("nan")
        return ControlResult(np.array(du), 0.0, 0.0, cstatus, cost, 0.0, status.name, int(res.info.iter),
                             PhaseTimes(t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4))
