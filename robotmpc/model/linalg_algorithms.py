"""The algorithms of the controllers' per-cycle linear algebra, as CasADi expressions.

Algorithms (fixed iteration counts, so the C has no branches):

* DARE ``X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q`` by the structure-preserving
  doubling algorithm (SDA; Chu, Fan, Lin and Wang 2004):
  ``A+ = A W^-1 A``, ``G+ = G + A W^-1 G A'``, ``H+ = H + A' H W^-1 A`` with
  ``W = I + G H``, from ``A0 = A``, ``G0 = B R^-1 B'``, ``H0 = Q``; H -> X
  quadratically (error ~ rho(A - BK)^(2^(k+1))); then one Newton (Hewer)
  refinement step, which restores the digits SDA loses on ill-conditioned
  (cheap-control) problems.
* Stein ``X = F1' X F2 + C`` by doubling: ``X+ = X + M1' X M2``,
  ``M1+ = M1^2``, ``M2+ = M2^2``; after k steps X sums 2^k terms of the series.

Both report a relative residual and a convergence indicator (the norm of
the last doubled matrix, which vanishes like rho^(2^k)) so the caller can
refuse an unconverged or inaccurate answer rather than use it.

The per-library sets of generated functions that use them (and the sizes,
SX or MX) are `robotmpc.model.linalg_symbolic`.
"""

from __future__ import annotations

import casadi as ca

# Doubling steps, at most: 2^20 series terms, converged to machine precision
# for closed-loop spectral radii up to ~0.99997 (time constants up to ~6 min
# at T = 10 ms). The mean-level gain at the largest allowed ml_factor (1e6)
# has radii up to 0.99983 on the paper runs and needs 18 steps (the C cycle
# stops each doubling once converged, so ordinary cycles take 10-14). Slower
# modes leave the convergence indicator large: the controllers then stop with
# an error (no solver outside the bound runs in a cycle).
DOUBLING_STEPS = 20


def _sym(M):
    return 0.5 * (M + M.T)


def _solve(A, b):
    """``A^-1 b``: symbolic for SX, CasADi's QR (code-generated as loops) for MX."""
    return ca.solve(A, b) if isinstance(A, ca.SX) else ca.solve(A, b, "qr")


def sda_start(B, R):
    """G_0 = B R^-1 B' of the doubling algorithm (A_0 = A, H_0 = Q)."""
    return _sym(ca.mtimes([B, _solve(R, B.T)]))


def sda_step(Ak, Gk, Hk):
    """One SDA doubling step: (A, G, H) -> (A W^-1 A, G + A W^-1 G A', H + A' H W^-1 A)."""
    eye = ca.SX.eye if isinstance(Gk, ca.SX) else ca.MX.eye
    W = eye(Gk.shape[0]) + ca.mtimes(Gk, Hk)
    WiA = _solve(W, Ak)
    WiG = _solve(W, Gk)
    return ca.mtimes(Ak, WiA), _sym(Gk + ca.mtimes([Ak, WiG, Ak.T])), _sym(Hk + ca.mtimes([Ak.T, Hk, WiA]))


def gain(A, B, R, X):
    """K = (R + B'XB)^-1 B'XA."""
    BtX = ca.mtimes(B.T, X)
    return _solve(R + ca.mtimes(BtX, B), ca.mtimes(BtX, A))


def newton_start(A, B, Q, R, X):
    """The Newton (Hewer) step's Stein equation X = F' X F + C for the gain of X."""
    K0 = gain(A, B, R, X)
    F = A - ca.mtimes(B, K0)
    return F, Q + ca.mtimes([K0.T, R, K0])


def riccati_finish(A, B, Q, R, X):
    """The symmetrised solution, its gain and its relative DARE residual."""
    X = _sym(X)
    K = gain(A, B, R, X)
    Ac = A - ca.mtimes(B, K)
    residual_m = ca.mtimes([Ac.T, X, Ac]) + Q + ca.mtimes([K.T, R, K]) - X
    return X, K, ca.norm_fro(residual_m) / (ca.norm_fro(X) + 1e-300)


def dare_sda(A, B, Q, R, steps: int = DOUBLING_STEPS):
    """Stabilising DARE solution X and gain K = (R + B'XB)^-1 B'XA."""
    Ak, Gk, Hk = A, sda_start(B, R), Q
    for _ in range(steps):
        Ak, Gk, Hk = sda_step(Ak, Gk, Hk)
    # One Newton (Hewer) step: the cost of the SDA gain by a Stein solve on
    # its (stable) closed loop, then the improved gain. SDA loses digits when
    # I + G H is ill-conditioned (cheap control: large B or small R); the
    # Newton step squares the error back to roundoff level.
    F, C = newton_start(A, B, Q, R, Hk)
    X, _ = stein_doubling(F, F, C, steps)
    X, K, residual = riccati_finish(A, B, Q, R, X)
    # ||A_k|| -> 0 (like rho^(2^k)) is the convergence indicator: a slow mode
    # leaves it large even when roundoff keeps the residual small.
    return X, K, ca.vertcat(residual, ca.norm_fro(Ak))


def stein_step(X, M1, M2):
    """One Stein doubling step: (X, M1, M2) -> (X + M1' X M2, M1^2, M2^2)."""
    return X + ca.mtimes([M1.T, X, M2]), ca.mtimes(M1, M1), ca.mtimes(M2, M2)


def stein_doubling(F1, F2, C, steps: int = DOUBLING_STEPS):
    """X = sum_k F1'^k C F2^k, the solution of X = F1' X F2 + C."""
    X, M1, M2 = C, F1, F2
    for _ in range(steps):
        X, M1, M2 = stein_step(X, M1, M2)
    residual = ca.norm_fro(ca.mtimes([F1.T, X, F2]) + C - X) / (ca.norm_fro(X) + 1e-300)
    return X, ca.vertcat(residual, ca.norm_fro(M1) * ca.norm_fro(M2))


# Warm-started LQ gains (the C cycle's riccati_warm, csrc/cycle.c, and
# CycleLinearAlgebra.riccati_warm run the same loop on these pieces): Newton
# (Hewer/Kleinman) steps from the previous cycle's P, at most NEWTON_STEPS,
# stopped once the next gain moves less than GAIN_TOL relative (max-abs
# norms). Newton converges quadratically, so the gain handed back (the step
# after the stop) is within about GAIN_TOL^2 of the DARE's: on the six paper
# runs at most 1.7e-10 relative, in 1 or 2 steps on 88% of the cycles
# (tests/test_warm_gains.py checks it against scipy). The gain handed back is
# certified to stabilise the model by Lyapunov's inequality (`certificate`);
# the cold solve takes over when it is not, or the steps run out.
NEWTON_STEPS = 8
GAIN_TOL = 1e-5
# A Stein solve by the direct (Kronecker) method up to this many states, by
# doubling above: the direct solve has n(n+1)/2 unknowns, its cost grows as n^6.
DIRECT_STEIN_MAX_NX = 4
# The certificate's LDL' pivots, relative to X's largest diagonal entry, must
# exceed this: X > 0 and X - F'XF > 0 by more than roundoff.
LYAPUNOV_MARGIN = 1e-12
# A Stein doubling stops once ||M||_F^2 is below this: a further step would
# add terms ~1e-20 relative, far below roundoff (the cold solve's Newton step
# in the C cycle, and every doubling of the warm gains).
STEIN_EXIT = 1e-20


def closed_loop(A, B, Q, R, K):
    """The Stein equation ``X = F'XF + C`` of the gain K: ``F = A - BK``, ``C = Q + K'RK``."""
    return A - ca.mtimes(B, K), Q + ca.mtimes([K.T, R, K])


def _sym_pairs(n: int) -> list[tuple[int, int]]:
    return [(a, b) for a in range(n) for b in range(a, n)]


def stein_direct(F, C):
    """``X = F'XF + C`` by one linear solve in the n(n+1)/2 entries of the
    symmetric X (SX only: symbolic; the paper arm's size, 10 unknowns)."""
    n = F.shape[0]
    index = {p: k for k, p in enumerate(_sym_pairs(n))}
    M = ca.SX.zeros(len(index), len(index))
    for (i, j), row in index.items():
        M[row, row] += 1.0
        for a in range(n):
            for b in range(n):
                # (F'XF)_ij = sum_ab F_ai X_ab F_bj, X_ab = X_ba stored once
                M[row, index[(min(a, b), max(a, b))]] -= F[a, i] * F[b, j]
    sol = ca.solve(M, ca.vertcat(*[C[i, j] for i, j in index]))
    X = ca.SX.zeros(n, n)
    for (i, j), k in index.items():
        X[i, j] = sol[k]
        X[j, i] = sol[k]
    return X


def _min_pivot(W):
    """The smallest of all n LDL' pivots of the symmetric (n, n) W (symmetric
    elimination, no square roots; written out for the size). W is positive
    definite exactly when every pivot is positive, so each one counts: the
    elimination runs until the trailing block is 1 x 1."""
    pivots = [W[0, 0]]
    while W.shape[0] > 1:
        col = W[1:, 0]
        W = W[1:, 1:] - ca.mtimes(col, col.T) / W[0, 0]
        pivots.append(W[0, 0])
    return ca.mmin(ca.vertcat(*pivots))


def certificate(A, B, K, X):
    """Lyapunov's certificate that K stabilises (A, B): the smallest LDL'
    pivots of X and of ``X - F'XF`` (``F = A - BK``), relative to X's largest
    diagonal entry. Both positive means F is Schur stable (X > 0 with
    F'XF < X). For a Newton step's next gain and the cost X of the gain before
    it, ``X - F'XF = Q + K'RK + dK'(R + B'XB) dK``, positive definite when
    ``Q + K'RK`` is (a singular Q may leave the warm start refused: the cold
    solve then runs)."""
    F = A - ca.mtimes(B, K)
    scale = ca.mmax(ca.diag(X))
    return ca.vertcat(_min_pivot(X), _min_pivot(_sym(X - ca.mtimes([F.T, X, F])))) / scale


def _cost_terms(A, B, K_lq, K_ml, Q, R):
    """The two modes' closed loops and the cost matrix's Stein constant terms."""
    Phi_lq = A - ca.mtimes(B, K_lq)
    Phi_ml = A - ca.mtimes(B, K_ml)
    return Phi_lq, Phi_ml, Q + ca.mtimes([K_lq.T, R, K_ml]), Q + ca.mtimes([K_ml.T, R, K_ml])


def direct_stein(nx: int) -> bool:
    """Whether the warm gains solve their Stein equations directly (else by doubling)."""
    return nx <= DIRECT_STEIN_MAX_NX
