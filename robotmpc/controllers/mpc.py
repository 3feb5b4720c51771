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
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from ..contract import TORQUE_BOUND
from .base import NU, NX, Controller, _vector
from .config import ControllerConfig
from .qp import RHO0, Status
from .result import ControlResult, ControlStatus, PhaseTimes

_clock = time.perf_counter_ns


@dataclass(frozen=True)
class SparseMPC:
    """The fixed structure of the sparse MPC QP for a horizon N (variables
    ``[x_0 .. x_N, u_0 .. u_N-1]``, constraints ``x_0 = dx``, the dynamics,
    the input boxes), shared by the Python peer and its generated C.

    ``P_tags`` / ``A_tags`` name, per stored entry of P (upper triangle) and
    A (CSC order), what fills it: ``("Q", i, j)``, ``("R", i, j)`` or the
    terminal ``("T", i, j)`` (times 2: OSQP's objective is 0.5 z'Pz);
    ``("I", 0, 0)`` (1), ``("A", i, j)`` or ``("B", i, j)`` (negated).
    """

    horizon: int
    nxv: int
    nv: int
    m: int
    n_eq: int
    P: sp.csc_matrix
    P_tags: tuple
    A: sp.csc_matrix
    A_tags: tuple

    def positions(self, tags, kind: str):
        """(positions, i, j) of the entries of ``kind``."""
        hits = [(k, i, j) for k, (t, i, j) in enumerate(tags) if t == kind]
        return tuple(np.array([h[c] for h in hits], dtype=int) for c in range(3))

    def P_data(self, Q, R, P_terminal) -> np.ndarray:
        src = {"Q": Q, "R": R, "T": P_terminal}
        return np.array([2.0 * src[t][i, j] for t, i, j in self.P_tags])

    def A_template(self) -> np.ndarray:
        """A's stored values with the identity entries set, A and B zero."""
        return np.array([1.0 if t == "I" else 0.0 for t, _, _ in self.A_tags])


def _csc(rows, cols, tags, shape):
    """A CSC matrix of the given entries (ones) and the tag of each stored entry."""
    order = np.arange(len(rows))
    M = sp.csc_matrix((order + 1.0, (rows, cols)), shape=shape)
    perm = (M.data - 1).astype(int)  # CSC position -> entry
    M.data[:] = 1.0
    return M, tuple(tags[i] for i in perm)


def sparse_mpc(N: int) -> SparseMPC:
    """The structure of the horizon-N sparse MPC QP. Every block of P is a
    full upper triangle (structural zeros kept), so any Q, R fit it."""
    nxv = NX * (N + 1)
    nv = nxv + NU * N
    rows, cols, tags = [], [], []
    for k in range(N + 1):  # Q blocks, the terminal block last
        kind = "T" if k == N else "Q"
        for j in range(NX):
            for i in range(j + 1):
                rows.append(NX * k + i), cols.append(NX * k + j), tags.append((kind, i, j))
    for k in range(N):  # R blocks
        for j in range(NU):
            for i in range(j + 1):
                rows.append(nxv + NU * k + i), cols.append(nxv + NU * k + j), tags.append(("R", i, j))
    P, P_tags = _csc(rows, cols, tags, (nv, nv))
    rows, cols, tags = [], [], []
    for i in range(NX):  # x0 = dx
        rows.append(i), cols.append(i), tags.append(("I", 0, 0))
    for k in range(N):  # x_{k+1} - A x_k - B u_k = 0
        r0 = NX * (k + 1)
        for i in range(NX):
            rows.append(r0 + i), cols.append(NX * (k + 1) + i), tags.append(("I", 0, 0))
            for j in range(NX):
                rows.append(r0 + i), cols.append(NX * k + j), tags.append(("A", i, j))
            for j in range(NU):
                rows.append(r0 + i), cols.append(nxv + NU * k + j), tags.append(("B", i, j))
    n_eq = NX * (N + 1)
    for k in range(N):  # input boxes
        for j in range(NU):
            rows.append(n_eq + NU * k + j), cols.append(nxv + NU * k + j), tags.append(("I", 0, 0))
    m = n_eq + NU * N
    A, A_tags = _csc(rows, cols, tags, (m, nv))
    return SparseMPC(N, nxv, nv, m, n_eq, P, P_tags, A, A_tags)


def setup_solver(qp: SparseMPC, config: ControllerConfig) -> osqp.OSQP:
    """OSQP set up for ``qp`` as the peer uses it (not polished, warm-started)."""
    P = qp.P.copy()
    P.data[:] = qp.P_data(config.Q, config.R, np.ones((NX, NX)))
    A = qp.A.copy()
    A.data[:] = 1.0
    solver = osqp.OSQP()
    solver.setup(
        P,
        np.zeros(qp.nv),
        A,
        np.zeros(qp.m),
        np.zeros(qp.m),
        verbose=False,
        eps_abs=1e-6,
        eps_rel=1e-6,
        max_iter=config.osqp.max_iter,
        polishing=False,
        warm_starting=True,
        rho=RHO0,
    )
    return solver


class MPC(Controller):
    """Sparse-form constrained linear MPC by OSQP (see module docstring).

    State bounds, if configured, are not imposed (the paper's results use
    input limits only); a ValueError says so rather than ignore them.
    ``backend="c"`` (the default, as for `Controller`) runs the whole cycle in the generated C
    (the same QP on OSQP's embedded C, `robotmpc.cycle_codegen`; see
    `Controller` for what happens without a build); ``"python"`` on OSQP's
    Python interface.
    """

    name = "mpc"
    n_params = 0

    def __init__(
        self, config: ControllerConfig | None = None, arm=None, linalg=None, directory=None, backend: str | None = None
    ):
        if config is not None and config.has_state_bounds:
            raise ValueError("MPC peer: state bounds are not supported (input limits only)")
        super().__init__(config, arm, linalg, directory, backend=backend)
        c = self.config
        N = c.horizon
        self._N = N
        qp = self._qp_structure = sparse_mpc(N)
        self._nxv, self._nv, self._m, self._n_eq = qp.nxv, qp.nv, qp.m, qp.n_eq
        self._P = qp.P.copy()
        self._P.data[:] = qp.P_data(c.Q, c.R, np.zeros((NX, NX)))
        self._P_terminal, self._terminal_rows, self._terminal_cols = qp.positions(qp.P_tags, "T")
        self._Ax = qp.A_template()
        self._A_pos, self._A_ij = {}, {}
        for kind in ("A", "B"):
            pos, i, j = qp.positions(qp.A_tags, kind)
            self._A_pos[kind], self._A_ij[kind] = pos, (i, j)
        self._l = np.zeros(qp.m)
        self._u = np.zeros(qp.m)
        self._sparse = qp
        self._solver = setup_solver(qp, c)

    def reset(self) -> None:
        """Before a new run: OSQP set up anew, as a fresh controller has it."""
        super().reset()
        if getattr(self, "_solver", None) is not None:
            self._solver = setup_solver(self._sparse, self.config)

    def _finish(self, dx, A, B, K_lq, P_lq, u_nominal, x_nominal, ts):
        t0, t1, t2 = ts
        c, N = self.config, self._N
        Px = self._P.data.copy()
        Px[self._P_terminal] = 2.0 * P_lq[self._terminal_rows, self._terminal_cols]
        Ax = self._Ax
        Ax[self._A_pos["A"]] = -A[self._A_ij["A"]]
        Ax[self._A_pos["B"]] = -B[self._A_ij["B"]]
        t3 = _clock()
        U = _vector("u_nominal", u_nominal, (N, NU), TORQUE_BOUND)
        l, u = self._l, self._u
        l[:NX] = dx
        u[:NX] = dx
        l[self._n_eq :] = (-c.u_max - U).ravel()
        u[self._n_eq :] = (c.u_max - U).ravel()
        t4 = _clock()
        self._solver.update(Px=Px, Ax=Ax, l=l, u=u)
        res = self._solver.solve(raise_error=False)
        status = Status(res.info.status_val)
        z = res.x
        if status in (Status.OSQP_NON_CVX, Status.OSQP_UNSOLVED):
            self._solver = setup_solver(self._sparse, c)  # no later cycle inherits a broken instance
        t5 = _clock()
        ok = status is Status.OSQP_SOLVED and z is not None and np.all(np.isfinite(z))
        if ok:
            du = np.clip(
                z[self._nxv : self._nxv + NU], l[self._n_eq : self._n_eq + NU], u[self._n_eq : self._n_eq + NU]
            )
            cstatus = ControlStatus.OPTIMAL_CONSTRAINED
            cost = float(res.info.obj_val)
        else:
            # Recovery: the LQ command clipped to the limits (always finite).
            du = np.clip(-K_lq @ dx, l[self._n_eq : self._n_eq + NU], u[self._n_eq : self._n_eq + NU])
            cstatus = ControlStatus.SOLVER_FAILED_RECOVERED
            cost = float("nan")
        return ControlResult(
            np.array(du),
            0.0,
            0.0,
            cstatus,
            cost,
            0.0,
            status.name,
            int(res.info.iter),
            PhaseTimes(t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4),
        )
