"""Symbolic per-cycle linear algebra of the interpolation controllers.

The controllers need, every cycle and for a freshly relinearised (A, B):
two discrete Riccati solutions (LQ and ML), the cost matrix of the two-mode
prediction (Stein equations) and the predicted inputs over the horizon.
scipy does each Riccati solve in ~0.5 ms; written here as fixed-length
doubling iterations in CasADi SX and emitted as straight-line C, the whole set
runs in microseconds. scipy stays the test oracle.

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

Sizes: the paper arm's (4 states, 2 inputs) is written as SX, straight-line
C with every product unrolled (microseconds). Any other arm's is the same
algorithm as MX, whose C keeps the matrix products and the linear solves
(CasADi's QR) as loops: unrolled, a 14-state doubling would be hundreds of
thousands of lines of C.
"""

from __future__ import annotations

import casadi as ca

NX = 4  # the paper arm's sizes (SX); other sizes are MX (module docstring)
NU = 2
# Doubling steps, at most: 2^20 series terms, converged to machine precision
# for closed-loop spectral radii up to ~0.99997 (time constants up to ~6 min
# at T = 10 ms). The mean-level gain at the largest allowed ml_factor (1e6)
# has radii up to 0.99983 on the paper runs and needs 18 steps (the C cycle
# stops each doubling once converged, so ordinary cycles take 10-14). Slower
# modes leave the convergence indicator large: the controllers then stop with
# an error (no solver outside the bound runs in a cycle).
DOUBLING_STEPS = 20
# The horizon prediction is generated in blocks of this many steps and
# chained by the caller, so any horizon runs. The default horizon (50) is one
# block, hence one foreign call per prediction; with state bounds the states
# x_1..x_N need N + 1 steps, i.e. two blocks (and shorter horizons still pay
# for a whole block: ~2 us).
PREDICTION_BLOCK = 50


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


STEIN_STEP_SIGNATURE = ("stein_step", ["X", "M"])
STEIN_STEP_OUTPUTS = ["X_next", "M_next", "indicator"]


def symbol_type(nx: int, nu: int):
    """``casadi.SX`` for the paper arm's sizes, ``casadi.MX`` otherwise (module docstring)."""
    return ca.SX if (nx, nu) == (NX, NU) else ca.MX


def _c_order_functions(sym, prefix: str):
    """``(c_order, fn, syms)`` for one set of generated functions.

    Matrix inputs arrive as C-order numpy buffers, which CasADi reads
    column-major, i.e. transposed: ``c_order(name, rows, cols)`` declares the
    transpose as the symbol (kept in ``syms`` by name) and returns the matrix;
    ``fn(name, names_in, outs, names_out)`` makes ``<prefix>_<name>`` of the
    named symbols, its outputs dense.
    """
    syms: dict = {}

    def c_order(name, rows, cols):
        s = sym.sym(name, cols, rows)
        syms[name] = s
        return s.T

    def fn(name, names_in, outs, names_out):
        ins = [syms[n] for n in names_in]
        return ca.Function(f"{prefix}_{name}", ins, [ca.densify(o) for o in outs], names_in, names_out)

    return c_order, fn, syms


def build_riccati_steps(prefix: str, nx: int = NX, nu: int = NU) -> dict[str, ca.Function]:
    """The DARE solver of `dare_sda` in its pieces, for a caller that loops
    and stops once converged (the C cycle, robotmpc/native/csrc/cycle.c): the same
    expressions step for step, so the same numbers up to the steps it skips
    (each skipped step would add terms below roundoff). C-order buffers:

    * ``sda_start(B, R) -> G``;
    * ``sda_step(A, G, H) -> (A, G, H, indicator = ||A_next||_F)``;
    * ``newton_start(A, B, Q, R, X) -> (F, C)``;
    * ``stein_step(X, M) -> (X, M, indicator = ||M_next||_F^2)``;
    * ``riccati_finish(A, B, Q, R, X) -> (K, P, residual)``.
    """
    sym = symbol_type(nx, nu)
    c_order, fn, syms = _c_order_functions(sym, prefix)

    A, B, Q, R = c_order("A", nx, nx), c_order("B", nx, nu), c_order("Q", nx, nx), c_order("R", nu, nu)
    G, H, X, M = c_order("G", nx, nx), c_order("H", nx, nx), c_order("X", nx, nx), c_order("M", nx, nx)

    A1, G1, H1 = sda_step(A, G, H)
    F, C = newton_start(A, B, Q, R, X)
    X1, M1, _ = stein_step(X, M, M)
    P, K, residual = riccati_finish(A, B, Q, R, X)
    return {
        **{k: f for k, f in warm_functions(prefix, nx, nu).items() if k != "stein_step"},
        "sda_start": fn("sda_start", ["B", "R"], [sda_start(B, R).T], ["G"]),
        "sda_step": fn(
            "sda_step",
            ["A", "G", "H"],
            [A1.T, G1.T, H1.T, ca.norm_fro(A1)],
            ["A_next", "G_next", "H_next", "indicator"],
        ),
        "newton_start": fn("newton_start", ["A", "B", "Q", "R", "X"], [F.T, C.T], ["F", "C"]),
        "stein_step": fn(*STEIN_STEP_SIGNATURE, [X1.T, M1.T, ca.norm_fro(M1) ** 2], STEIN_STEP_OUTPUTS),
        "riccati_finish": fn("riccati_finish", ["A", "B", "Q", "R", "X"], [K.T, P.T, residual], ["K", "P", "residual"]),
    }


def direct_stein(nx: int) -> bool:
    """Whether the warm gains solve their Stein equations directly (else by doubling)."""
    return nx <= DIRECT_STEIN_MAX_NX


def warm_functions(prefix: str, nx: int = NX, nu: int = NU) -> dict[str, ca.Function]:
    """The warm gains' pieces (C-order buffers), for the loop the C cycle and
    the Python pipeline both run (see NEWTON_STEPS):

    * ``closed_loop(A, B, Q, R, K) -> (F, C)``: the Stein equation of K;
    * ``gain(A, B, R, X) -> K``: ``(R + B'XB)^-1 B'XA``;
    * ``certificate(A, B, K, X) -> pivots`` (2,): `certificate`;
    * with `direct_stein`: ``stein_direct(F, C) -> X``; otherwise
      ``stein_step(X, M) -> (X, M, indicator)`` as in `build_riccati_steps`.
    """
    sym = symbol_type(nx, nu)
    c_order, fn, syms = _c_order_functions(sym, prefix)

    A, B, Q, R = c_order("A", nx, nx), c_order("B", nx, nu), c_order("Q", nx, nx), c_order("R", nu, nu)
    K, X, F, C, M = (c_order(n, r, nx) for n, r in (("K", nu), ("X", nx), ("F", nx), ("C", nx), ("M", nx)))

    F1, C1 = closed_loop(A, B, Q, R, K)
    out = {
        "closed_loop": fn("closed_loop", ["A", "B", "Q", "R", "K"], [F1.T, C1.T], ["F", "C"]),
        "gain": fn("gain", ["A", "B", "R", "X"], [gain(A, B, R, X).T], ["K"]),
        "certificate": fn("certificate", ["A", "B", "K", "X"], [certificate(A, B, K, X)], ["pivots"]),
    }
    if direct_stein(nx):
        if sym is not ca.SX:
            raise ValueError(f"the direct Stein solve is symbolic (SX): {nx} states, {nu} inputs")
        out["stein_direct"] = fn("stein_direct", ["F", "C"], [stein_direct(F, C).T], ["X"])
    else:
        X1, M1, _ = stein_step(X, M, M)
        out["stein_step"] = fn(*STEIN_STEP_SIGNATURE, [X1.T, M1.T, ca.norm_fro(M1) ** 2], STEIN_STEP_OUTPUTS)
    return out


def cost_steps(prefix: str, nx: int = NX, nu: int = NU) -> dict[str, ca.Function]:
    """The cost matrix of `build_functions` in its pieces, for the C cycle,
    which stops each Stein doubling once converged (as its Riccati solves):

    * ``cost_start(A, B, K_LQ, K_ML, Q, R) -> (F1, F2, C12, C22)``: the two
      modes' closed loops and the Stein equations' constant terms;
    * ``stein_step2(X, M1, M2) -> (X, M1, M2, indicator = ||M1_next|| ||M2_next||)``,
      the two-sided step of `stein_step` (P12; P22 takes the symmetric
      ``stein_step`` of `build_riccati_steps`);
    * ``cost_finish(F1, F2, C12, C22, X12, X22, P_LQ) -> (P, residual (2,))``:
      the matrix assembled as `build_functions` does and each solve's
      relative residual.
    """
    sym = symbol_type(nx, nu)
    c_order, fn, syms = _c_order_functions(sym, prefix)

    A, B, Q, R = c_order("A", nx, nx), c_order("B", nx, nu), c_order("Q", nx, nx), c_order("R", nu, nu)
    K_lq, K_ml = c_order("K_LQ", nu, nx), c_order("K_ML", nu, nx)
    names = ("F1", "F2", "C12", "C22", "X", "M1", "M2", "X12", "X22", "P_LQ")
    F1, F2, C12, C22, X, M1, M2, X12, X22, P_lq = (c_order(n, nx, nx) for n in names)

    X1, M1n, M2n = stein_step(X, M1, M2)

    def residual(Fa, Fb, Cc, Xc):
        return ca.norm_fro(ca.mtimes([Fa.T, Xc, Fb]) + Cc - Xc) / (ca.norm_fro(Xc) + 1e-300)

    P = ca.vertcat(ca.horzcat(P_lq, X12), ca.horzcat(X12.T, _sym(X22)))
    return {
        "cost_start": fn(
            "cost_start",
            ["A", "B", "K_LQ", "K_ML", "Q", "R"],
            [o.T for o in _cost_terms(A, B, K_lq, K_ml, Q, R)],
            ["F1", "F2", "C12", "C22"],
        ),
        "stein_step2": fn(
            "stein_step2",
            ["X", "M1", "M2"],
            [X1.T, M1n.T, M2n.T, ca.norm_fro(M1n) * ca.norm_fro(M2n)],
            ["X_next", "M1_next", "M2_next", "indicator"],
        ),
        "cost_finish": fn(
            "cost_finish",
            ["F1", "F2", "C12", "C22", "X12", "X22", "P_LQ"],
            [P.T, ca.vertcat(residual(F1, F2, C12, X12), residual(F2, F2, C22, X22))],
            ["P", "residual"],
        ),
    }


def _cost_terms(A, B, K_lq, K_ml, Q, R):
    """The two modes' closed loops and the cost matrix's Stein constant terms."""
    Phi_lq = A - ca.mtimes(B, K_lq)
    Phi_ml = A - ca.mtimes(B, K_ml)
    return Phi_lq, Phi_ml, Q + ca.mtimes([K_lq.T, R, K_ml]), Q + ca.mtimes([K_ml.T, R, K_ml])


def build_functions(
    prefix: str = "linalg", block: int = PREDICTION_BLOCK, nx: int = NX, nu: int = NU
) -> dict[str, ca.Function]:
    """The controller pipeline's generated functions, named ``<prefix>_<name>``.

    * ``riccati(A, B, Q, R) -> (K, P, res)``: the stabilising DARE solution P,
      its gain K and ``res = [relative residual, convergence indicator]``
      (called twice per cycle: LQ, and ML
      with R times the ML factor; separate calls keep the C small enough to
      compile in parallel).
    * ``cost_matrix(A, B, K_LQ, K_ML, P_LQ, Q, R) -> (P, res)``: the 8x8 cost
      matrix of the two-mode prediction, ``J = [w; z]' P [w; z]``, with
      ``P11 = P_LQ`` and the Stein solutions for the other blocks; ``res``
      (2, 2) as numpy sees it: one row per Stein solve (P12, P22), columns
      residual and convergence indicator.
    * ``prediction(A, B, K_LQ, K_ML, V) -> (DU, DX, V_next)``: for the three
      8-vectors in the columns of V (``[w; z]`` splits), the predicted inputs
      ``du_i = -K_LQ Phi_LQ^i w - K_ML Phi_ML^i z`` (2 rows per step) and
      states ``x_i = Phi_LQ^i w + Phi_ML^i z`` (4 rows per step),
      ``i = 0..block-1``, and the splits after the block (to chain blocks).
    * ``lq_prediction(A, B, K_LQ, w) -> (DU, DX, w_next)``: the same for the
      LQ plan alone (``z = 0``), one column: all a cycle needs when that plan
      turns out feasible.

    Matrix inputs and outputs are all C-order buffers: the CasADi functions
    take and return transposes (see `robotmpc.model.symbolic`).
    """
    sym = symbol_type(nx, nu)
    c_order, fn, syms = _c_order_functions(sym, prefix)

    A = c_order("A", nx, nx)
    B = c_order("B", nx, nu)
    Q = c_order("Q", nx, nx)
    R = c_order("R", nu, nu)
    K_lq = c_order("K_LQ", nu, nx)
    K_ml = c_order("K_ML", nu, nx)
    P_lq = c_order("P_LQ", nx, nx)
    V = c_order("V", 2 * nx, 3)

    X1, K1, r1 = dare_sda(A, B, Q, R)

    Phi_lq, Phi_ml, C12, C22 = _cost_terms(A, B, K_lq, K_ml, Q, R)
    P12, s12 = stein_doubling(Phi_lq, Phi_ml, C12)
    P22, s22 = stein_doubling(Phi_ml, Phi_ml, C22)
    P22 = _sym(P22)
    P = ca.vertcat(ca.horzcat(P_lq, P12), ca.horzcat(P12.T, P22))

    W = V[:nx, :]
    Z = V[nx:, :]
    du_rows, dx_rows = [], []
    for _ in range(block):
        du_rows.append(-ca.mtimes(K_lq, W) - ca.mtimes(K_ml, Z))
        dx_rows.append(W + Z)
        W = ca.mtimes(Phi_lq, W)
        Z = ca.mtimes(Phi_ml, Z)
    DU = ca.vertcat(*du_rows)
    DX = ca.vertcat(*dx_rows)
    V_next = ca.vertcat(W, Z)

    w_in = sym.sym("w", nx)
    syms["w"] = w_in
    w = w_in
    lq_du, lq_dx = [], []
    for _ in range(block):
        lq_du.append(-ca.mtimes(K_lq, w))
        lq_dx.append(w)
        w = ca.mtimes(Phi_lq, w)

    return {
        **warm_functions(prefix, nx, nu),
        "riccati": fn("riccati", ["A", "B", "Q", "R"], [K1.T, X1.T, r1], ["K", "P", "residual"]),
        "cost_matrix": fn(
            "cost_matrix", ["A", "B", "K_LQ", "K_ML", "P_LQ", "Q", "R"], [P.T, ca.horzcat(s12, s22)], ["P", "residual"]
        ),
        "prediction": fn("prediction", ["A", "B", "K_LQ", "K_ML", "V"], [DU.T, DX.T, V_next.T], ["DU", "DX", "V_next"]),
        "lq_prediction": fn(
            "lq_prediction",
            ["A", "B", "K_LQ", "w"],
            [ca.vertcat(*lq_du), ca.vertcat(*lq_dx), w],
            ["DU", "DX", "w_next"],
        ),
    }
