"""Exact reference solver for tiny convex QPs (test oracle).

Solves ``min 0.5 x'Hx + f'x  s.t.  G x <= h`` for ``n = 1`` or ``n = 2``
variables by enumerating every candidate active set (interior stationary
point, per-constraint-line minimisers, pairwise vertices) and keeping the best
feasible candidate.  It is written from first principles and is independent
of OSQP and of ``scipy.optimize``, so it can be used to check them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ExactQPResult", "solve_qp_exact"]


@dataclass(frozen=True)
class ExactQPResult:
    """Result of :func:`solve_qp_exact`.

    Attributes
    ----------
    x : numpy.ndarray or None
        Optimal point, shape ``(n,)``; ``None`` if the problem is infeasible.
    objective : float
        ``0.5 x'Hx + f'x`` at ``x``; ``nan`` if the problem is infeasible.
    feasible : bool
        Whether a feasible point was found.
    """

    x: np.ndarray | None
    objective: float
    feasible: bool


def _validate(H, f, G, h, tol):
    H = np.asarray(H, dtype=float)
    f = np.asarray(f, dtype=float)
    G = np.asarray(G, dtype=float)
    h = np.asarray(h, dtype=float)
    if H.ndim != 2 or H.shape[0] != H.shape[1] or H.shape[0] not in (1, 2):
        raise ValueError(f"H must have shape (n, n) with n in (1, 2), got {H.shape}")
    n = H.shape[0]
    if f.shape != (n,):
        raise ValueError(f"f must have shape ({n},), got {f.shape}")
    if G.ndim != 2 or G.shape[1] != n or G.shape[0] < 1:
        raise ValueError(f"G must have shape (m, {n}) with m >= 1, got {G.shape}")
    if h.shape != (G.shape[0],):
        raise ValueError(f"h must have shape ({G.shape[0]},), got {h.shape}")
    for name, arr in (("H", H), ("f", f), ("G", G), ("h", h)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains non-finite values")
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be finite and >= 0, got {tol}")
    scale = max(1.0, float(np.abs(H).max()))
    if not np.allclose(H, H.T, rtol=0.0, atol=1e-10 * scale):
        raise ValueError("H must be symmetric")
    H = 0.5 * (H + H.T)
    if np.linalg.eigvalsh(H).min() < -1e-10 * scale:
        raise ValueError("H must be positive semi-definite")
    return H, f, G, h


def _candidates_1d(H, f, G, h):
    g = G[:, 0]
    nz = g != 0.0
    cands = [h[nz] / g[nz]]
    if H[0, 0] > 0.0:
        cands.append(np.array([-f[0] / H[0, 0]]))
    return np.concatenate(cands)[:, None]


def _candidates_2d(H, f, G, h):
    cands = []
    # 1. Stationary point(s): exact solve if H is nonsingular, otherwise the
    #    minimum-norm least-squares point (harmless extra candidate; a line of
    #    minimisers is otherwise picked up by the line candidates below).
    if abs(np.linalg.det(H)) > 0.0:
        cands.append(np.linalg.solve(H, -f)[None, :])
    cands.append((np.linalg.pinv(H) @ -f)[None, :])

    norm2 = np.einsum("ij,ij->i", G, G)
    nz = norm2 > 0.0
    Gn, hn, nn = G[nz], h[nz], norm2[nz]
    # 2. Minimiser on each constraint line x = x0 + t d (strictly convex case).
    x0 = Gn * (hn / nn)[:, None]
    d = np.column_stack([-Gn[:, 1], Gn[:, 0]])
    a = np.einsum("ki,ij,kj->k", d, H, d)
    b = np.einsum("ki,ki->k", d, x0 @ H + f)
    pos = a > 0.0
    cands.append(x0[pos] - (b[pos] / a[pos])[:, None] * d[pos])
    # 3. Vertices: intersections of every non-parallel pair of lines.
    i, j = np.triu_indices(Gn.shape[0], k=1)
    gi, gj = Gn[i], Gn[j]
    det = gi[:, 0] * gj[:, 1] - gi[:, 1] * gj[:, 0]
    ok = np.abs(det) > 1e-14 * np.sqrt(nn[i] * nn[j])
    gi, gj, hi, hj, det = gi[ok], gj[ok], hn[i][ok], hn[j][ok], det[ok]
    cands.append(np.column_stack([(hi * gj[:, 1] - hj * gi[:, 1]) / det, (gi[:, 0] * hj - gj[:, 0] * hi) / det]))
    return np.concatenate(cands, axis=0)


def solve_qp_exact(H, f, G, h, tol=1e-9) -> ExactQPResult:
    """Solve a 1- or 2-variable convex QP exactly by active-set enumeration.

    Minimise ``0.5 x' H x + f' x`` subject to ``G x <= h``.

    Parameters
    ----------
    H : array_like, shape (n, n)
        Symmetric positive semi-definite Hessian, ``n`` in ``{1, 2}``.  May be
        singular (rank 1 or zero).
    f : array_like, shape (n,)
        Linear cost.
    G : array_like, shape (m, n)
        Constraint matrix, ``m >= 1``.  All-zero rows are allowed (they only
        test ``0 <= h_i``).
    h : array_like, shape (m,)
        Constraint right-hand side.
    tol : float, optional
        A candidate is feasible if ``G x <= h + tol * (1 + |h|)``.

    Returns
    -------
    ExactQPResult
        Best feasible candidate, or ``feasible=False`` (``x=None``,
        ``objective=nan``) if no candidate is feasible.

    Raises
    ------
    ValueError
        On bad shapes, non-finite input, non-symmetric or indefinite ``H``,
        or a negative / non-finite ``tol``.

    Notes
    -----
    The feasible set is **assumed bounded** (in the intended use it contains
    the simplex constraints ``x >= 0, sum(x) <= 1``).  Then a minimiser
    exists and lies at one of the candidates: the unconstrained stationary
    point, the minimiser of the objective along a constraint line, or a
    vertex (intersection of two non-parallel constraint lines); for ``n = 1``
    the stationary point ``-f/H`` (if ``H > 0``) or a bound ``h_i / g_i``.
    For an unbounded feasible set the result is not meaningful (an unbounded
    problem may be reported infeasible or as a finite point).
    """
    H, f, G, h = _validate(H, f, G, h, tol)
    gen = _candidates_1d if H.shape[0] == 1 else _candidates_2d
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        X = gen(H, f, G, h)
        X = X[np.all(np.isfinite(X), axis=1)]
        feas = np.all(G @ X.T <= (h + tol * (1.0 + np.abs(h)))[:, None], axis=0)
    X = X[feas]
    if X.shape[0] == 0:
        return ExactQPResult(x=None, objective=float("nan"), feasible=False)
    obj = 0.5 * np.einsum("ki,ij,kj->k", X, H, X) + X @ f
    k = int(np.argmin(obj))
    return ExactQPResult(x=X[k].copy(), objective=float(obj[k]), feasible=True)
