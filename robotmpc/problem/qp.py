"""The interpolation QP in (alpha, beta), solved by OSQP.

    minimise    0.5 th' H th + f' th
    subject to  lo <= G th <= hi          (horizon constraint rows)
                th in the simplex         (th >= 0, sum(th) <= 1)

with ``th = alpha`` (LM, one variable) or ``th = (alpha, beta)`` (LMT). The
solver is set up once with a fixed, dense sparsity pattern; each cycle
`solve` updates the data in place and OSQP warm-starts from the previous
solution. The soft variant adds one slack ``s >= 0`` shared by every row,
``lo - s <= G th <= hi + s``, with cost ``penalty * s``.

Solver health: OSQP never sees data it would refuse (non-finite values,
``lo > hi``, an objective that is not convex to roundoff): such data are
answered with `DATA_REJECTED` without calling it, so it has nothing to print
and no state to spoil. An instance whose solve reports a broken problem
(non-convex, unsolved) is rebuilt from scratch before the next cycle, and
`SimplexQP.rebuild` (used by the controllers' ``reset``) makes it exactly
the instance a fresh controller has.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from .settings import OSQPSettings

Status = osqp.SolverStatus
_INF = np.inf
RHO0 = 0.1  # OSQP's initial ADMM step size (its default), set explicitly at setup
# Not sent to OSQP: the data failed the checks (QPSolution.status; OSQP's own UNSOLVED value).
DATA_REJECTED = Status.OSQP_UNSOLVED
# Statuses after which an instance is rebuilt: its factorisation or iterates cannot be trusted.
_BROKEN = (Status.OSQP_NON_CVX, Status.OSQP_UNSOLVED)

# The deadline's cost model (ControllerConfig.deadline_us): the time of one
# ADMM iteration of an instance with m constraint rows, as budgeted; set
# above what this machine measures (benchmarks/stress.py prints both), so a
# budget in iterations is a budget in time. The same numbers drive the C
# cycle, so both backends cut a solve at the same iteration.
ITER_NS_BASE = 100
ITER_NS_PER_ROW = 20
MIN_ITER = 25  # OSQP checks termination every 25 iterations: a smaller cap cannot finish


def iteration_ns(m: int) -> int:
    """Budgeted nanoseconds per ADMM iteration of an m-row instance (an
    integer, so the budget's arithmetic is exact and the same in C)."""
    return ITER_NS_BASE + ITER_NS_PER_ROW * m


@dataclass(frozen=True)
class QPSolution:
    """Raw OSQP answer: the point (None if unusable), OSQP's status and
    iteration count."""

    theta: np.ndarray | None
    slack: float
    status: Status
    iterations: int


def _csc_dense(rows: int, cols: int) -> sp.csc_matrix:
    """A rows x cols CSC matrix whose every entry is structurally present
    (ones for now), so any later values can be written through ``Ax``."""
    indptr = np.arange(0, rows * cols + 1, rows)
    indices = np.tile(np.arange(rows), cols)
    return sp.csc_matrix((np.ones(rows * cols), indices, indptr), shape=(rows, cols))


class SimplexQP:
    """OSQP instance for one controller's (alpha, beta) problem.

    Parameters
    ----------
    n : int
        1 (LM) or 2 (LMT) interpolation parameters.
    rows : int
        Number of horizon constraint rows (fixed for the controller's life).
    settings : OSQPSettings
    soft_penalty : float or None
        If given, build the soft (slack) variant: cost ``soft_penalty * s +
        soft_quadratic * s^2``.
    soft_quadratic : float
        The small quadratic term on the slack. The linear term alone makes
        the penalty exact (s = 0 whenever the hard problem is feasible and
        the penalty exceeds its multipliers) but leaves an LP-like problem on
        which ADMM crawls; the quadratic term, 1% of the linear one per N m,
        keeps that exactness (its slope at s = 0 is zero) and the problem
        strongly convex in s.
    """

    def __init__(
        self,
        n: int,
        rows: int,
        settings: OSQPSettings,
        soft_penalty: float | None = None,
        soft_quadratic: float | None = None,
    ):
        if n not in (1, 2):
            raise ValueError("n must be 1 or 2")
        self.n = n
        self.rows = rows
        self.soft = soft_penalty is not None
        nv = n + (1 if self.soft else 0)
        self.nv = nv
        # Upper triangle of P, column by column: the th-block, then (soft)
        # the slack's diagonal entry.
        tri = [(i, j) for j in range(n) for i in range(j + 1)]
        entries = tri + ([(n, n)] if self.soft else [])
        indptr = np.searchsorted([j for _, j in entries], np.arange(nv + 1), side="left")
        P = sp.csc_matrix((np.ones(len(entries)), [i for i, _ in entries], indptr), shape=(nv, nv))
        self._tri = tri
        # Constraint rows: horizon rows (twice with a slack: one per side),
        # then the simplex rows, then s >= 0.
        n_hor = 2 * rows if self.soft else rows
        simplex = np.eye(n) if n == 1 else np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
        self.m = n_hor + simplex.shape[0] + (1 if self.soft else 0)
        A = _csc_dense(self.m, nv)
        self._A_data = A.data.reshape(nv, self.m)  # column-major view: [col, row]
        self._A_data[:n, n_hor : n_hor + simplex.shape[0]] = simplex.T
        if self.soft:
            self._A_data[:n, -1] = 0.0
            self._A_data[n, :rows] = -1.0  # G th - s <= hi
            self._A_data[n, rows:n_hor] = 1.0  # G th + s >= lo
            self._A_data[n, n_hor:-1] = 0.0
            self._A_data[n, -1] = 1.0  # s >= 0
        self._l = np.full(self.m, -_INF)
        self._u = np.full(self.m, _INF)
        if n == 1:
            self._l[n_hor], self._u[n_hor] = 0.0, 1.0
        else:
            self._l[n_hor : n_hor + 3] = [0.0, 0.0, -_INF]
            self._u[n_hor : n_hor + 3] = [_INF, _INF, 1.0]
        if self.soft:
            self._l[-1] = 0.0
        self._q = np.zeros(nv)
        if self.soft:
            self._q[n] = soft_penalty
        self._Px = np.zeros(len(entries))
        if self.soft:
            mu = 0.01 * soft_penalty if soft_quadratic is None else soft_quadratic
            self._Px[-1] = 2.0 * mu  # OSQP's objective is 0.5 z'Pz
        self._eps = (settings.eps_abs, settings.eps_rel)
        self.max_iter = settings.max_iter
        self.iter_ns = iteration_ns(self.m)
        self._settings = settings
        self._zero_x = np.zeros(nv)
        self._zero_y = np.zeros(self.m)
        self._P, self._A = P, A
        # What setup sees, kept to rebuild the instance exactly.
        self._initial = (self._Px.copy(), self._q.copy(), self._A_data.copy(), self._l.copy(), self._u.copy())
        self.rebuilds = 0  # after a broken solve (not counting reset)
        self.rejected = 0  # data answered with DATA_REJECTED
        self.rebuild()

    def rebuild(self) -> None:
        """Set OSQP up anew on the initial data: the instance a fresh
        controller has, bit for bit (no warm start, no adapted step size, no
        factorisation carried over)."""
        Px, q, A_data, lo, hi = self._initial
        self._Px[...], self._q[...], self._A_data[...], self._l[...], self._u[...] = Px, q, A_data, lo, hi
        settings = self._settings
        self._cap = settings.max_iter
        self.solver = osqp.OSQP()
        self.solver.setup(
            self._P,
            self._q,
            self._A,
            self._l,
            self._u,
            verbose=False,
            eps_abs=settings.eps_abs,
            eps_rel=settings.eps_rel,
            max_iter=settings.max_iter,
            polishing=settings.polish,
            warm_starting=True,
            rho=RHO0,
        )

    def _acceptable(self, H, f, G, lo, hi) -> bool:
        """The checks OSQP would make on the data (and the one it would print about)."""
        if not (np.isfinite(H).all() and np.isfinite(f).all() and np.isfinite(G).all()):
            return False
        if np.isnan(lo).any() or np.isnan(hi).any() or (lo > hi).any():
            return False
        # Convex to roundoff: OSQP's KKT matrix is quasidefinite only then.
        if self.n == 1:
            return H[0, 0] >= -1e-12 * max(1.0, abs(H[0, 0]))
        a, b, d = H[0, 0], 0.5 * (H[0, 1] + H[1, 0]), H[1, 1]
        scale = max(1.0, abs(a), abs(d))
        return a + d >= -1e-12 * scale and a * d - b * b >= -1e-12 * scale * scale

    def _limit(self, max_iter: int | None) -> None:
        cap = self.max_iter if max_iter is None else min(int(max_iter), self.max_iter)
        if cap != self._cap:
            self.solver.update_settings(max_iter=cap)
            self._cap = cap

    def solve(
        self, H: np.ndarray, f: np.ndarray, G: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_iter: int | None = None
    ) -> QPSolution:
        """Update the data and solve (warm-started).

        Parameters
        ----------
        H : (n, n), f : (n,)
            Objective ``0.5 th' H th + f' th``.
        G : (rows, n), lo, hi : (rows,)
            Horizon rows ``lo <= G th <= hi``.
        max_iter : int, optional
            An iteration cap below the settings' (the deadline's budget).
        """
        n, r = self.n, self.rows
        if not self._acceptable(H, f, G, lo, hi):
            self.rejected += 1
            return QPSolution(None, 0.0, DATA_REJECTED, 0)
        self._limit(max_iter)
        for k, (i, j) in enumerate(self._tri):
            self._Px[k] = H[i, j]
        self._q[:n] = f
        data = self._A_data
        if self.soft:
            data[:n, :r] = G.T
            data[:n, r : 2 * r] = G.T
            self._u[:r] = hi
            self._l[r : 2 * r] = lo
        else:
            data[:n, :r] = G.T
            self._l[:r] = lo
            self._u[:r] = hi
        self.solver.update(q=self._q, l=self._l, u=self._u, Px=self._Px, Ax=data.ravel())
        return self._run()

    def cold_start(self) -> None:
        """Forget the last solution and the adapted step size: the next solve
        starts as the first one after setup did (the factorisation of the
        last data is kept: `rebuild` for an instance exactly as new)."""
        self.solver.warm_start(x=self._zero_x, y=self._zero_y)
        self.solver.update_settings(rho=RHO0)

    def refine(self, eps: float = 1e-10, max_iter: int | None = None) -> QPSolution:
        """Solve the current data again to ``eps``, warm-started from the last
        iterate (for the rare answer whose polish failed and which misses the
        checks at the normal tolerance); ``max_iter`` as in `solve`."""
        self._limit(max_iter)
        self.solver.update_settings(eps_abs=eps, eps_rel=eps)
        try:
            return self._run()
        finally:
            self.solver.update_settings(eps_abs=self._eps[0], eps_rel=self._eps[1])

    def _run(self) -> QPSolution:
        n = self.n
        res = self.solver.solve(raise_error=False)
        status = Status(res.info.status_val)
        if status in _BROKEN:
            self.rebuilds += 1
            self.rebuild()  # the next cycle starts from a sound instance; this one's answer is unusable
            return QPSolution(None, 0.0, status, int(res.info.iter))
        x = res.x
        theta = None
        slack = 0.0
        values = None if x is None else x[: self.nv].tolist()
        if values is not None and all(math.isfinite(v) for v in values):
            theta = np.array(values[:n])
            if self.soft:
                slack = values[n]
        return QPSolution(theta, slack, status, int(res.info.iter))
