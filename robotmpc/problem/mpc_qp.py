"""The full-MPC peer's sparse QP: its fixed structure and OSQP's setup.

Shared by the Python peer (`robotmpc.control.mpc.MPC`) and its generated C
(`robotmpc.native.qp_codegen`); a description of the generated code (in the
cycle library's description hash).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from .config import ControllerConfig
from .layout import NU, NX
from .qp import RHO0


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
    nx: int
    nu: int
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


def sparse_mpc(N: int, nx: int = NX, nu: int = NU) -> SparseMPC:
    """The structure of the horizon-N sparse MPC QP for ``nx`` states and
    ``nu`` inputs (the paper arm's by default). Every block of P is a full
    upper triangle (structural zeros kept), so any Q, R fit it."""
    NX, NU = nx, nu  # noqa: N806 (the block sizes, as in the formulas)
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
    return SparseMPC(N, nx, nu, nxv, nv, m, n_eq, P, P_tags, A, A_tags)


def setup_solver(qp: SparseMPC, config: ControllerConfig) -> osqp.OSQP:
    """OSQP set up for ``qp`` as the peer uses it (not polished, warm-started)."""
    P = qp.P.copy()
    P.data[:] = qp.P_data(config.Q, config.R, np.ones((qp.nx, qp.nx)))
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
