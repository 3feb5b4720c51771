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
# Doubling steps: 2^16 series terms, converged to machine precision for
# closed-loop spectral radii up to ~0.9995 (time constants up to ~20 s at
# T = 10 ms). On 50 random arm linearisations over the working range the
# convergence indicator fell below 1e-12 after at most 10 steps for LQ and 14
# for ML (R x 1000). Slower modes leave the indicator large and the caller
# falls back to scipy (counted).
DOUBLING_STEPS = 16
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


def symbol_type(nx: int, nu: int):
    """``casadi.SX`` for the paper arm's sizes, ``casadi.MX`` otherwise (module docstring)."""
    return ca.SX if (nx, nu) == (NX, NU) else ca.MX


def build_riccati_steps(prefix: str, nx: int = NX, nu: int = NU) -> dict[str, ca.Function]:
    """The DARE solver of `dare_sda` in its pieces, for a caller that loops
    and stops once converged (the C cycle, robotmpc/build/csrc/cycle.c): the same
    expressions step for step, so the same numbers up to the steps it skips
    (each skipped step would add terms below roundoff). C-order buffers:

    * ``sda_start(B, R) -> G``;
    * ``sda_step(A, G, H) -> (A, G, H, indicator = ||A_next||_F)``;
    * ``newton_start(A, B, Q, R, X) -> (F, C)``;
    * ``stein_step(X, M) -> (X, M, indicator = ||M_next||_F^2)``;
    * ``riccati_finish(A, B, Q, R, X) -> (K, P, residual)``.
    """
    syms = {}
    sym = symbol_type(nx, nu)

    def c_order(name, rows, cols):
        s = sym.sym(name, cols, rows)
        syms[name] = s
        return s.T

    A, B, Q, R = c_order("A", nx, nx), c_order("B", nx, nu), c_order("Q", nx, nx), c_order("R", nu, nu)
    G, H, X, M = c_order("G", nx, nx), c_order("H", nx, nx), c_order("X", nx, nx), c_order("M", nx, nx)

    def fn(name, names_in, outs, names_out):
        ins = [syms[n] for n in names_in]
        return ca.Function(f"{prefix}_{name}", ins, [ca.densify(o) for o in outs], names_in, names_out)

    A1, G1, H1 = sda_step(A, G, H)
    F, C = newton_start(A, B, Q, R, X)
    X1, M1, _ = stein_step(X, M, M)
    P, K, residual = riccati_finish(A, B, Q, R, X)
    return {
        "sda_start": fn("sda_start", ["B", "R"], [sda_start(B, R).T], ["G"]),
        "sda_step": fn(
            "sda_step",
            ["A", "G", "H"],
            [A1.T, G1.T, H1.T, ca.norm_fro(A1)],
            ["A_next", "G_next", "H_next", "indicator"],
        ),
        "newton_start": fn("newton_start", ["A", "B", "Q", "R", "X"], [F.T, C.T], ["F", "C"]),
        "stein_step": fn(
            "stein_step", ["X", "M"], [X1.T, M1.T, ca.norm_fro(M1) ** 2], ["X_next", "M_next", "indicator"]
        ),
        "riccati_finish": fn("riccati_finish", ["A", "B", "Q", "R", "X"], [K.T, P.T, residual], ["K", "P", "residual"]),
    }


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
    # Matrix inputs arrive as C-order numpy buffers, which CasADi reads
    # column-major, i.e. transposed: declare the transposes as the symbols.
    syms = {}
    sym = symbol_type(nx, nu)

    def c_order(name, rows, cols):
        s = sym.sym(name, cols, rows)
        syms[name] = s
        return s.T

    A = c_order("A", nx, nx)
    B = c_order("B", nx, nu)
    Q = c_order("Q", nx, nx)
    R = c_order("R", nu, nu)
    K_lq = c_order("K_LQ", nu, nx)
    K_ml = c_order("K_ML", nu, nx)
    P_lq = c_order("P_LQ", nx, nx)
    V = c_order("V", 2 * nx, 3)

    X1, K1, r1 = dare_sda(A, B, Q, R)

    Phi_lq = A - ca.mtimes(B, K_lq)
    Phi_ml = A - ca.mtimes(B, K_ml)
    C12 = Q + ca.mtimes([K_lq.T, R, K_ml])
    C22 = Q + ca.mtimes([K_ml.T, R, K_ml])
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

    def fn(name, names_in, outs, names_out):
        ins = [syms[n] for n in names_in]
        return ca.Function(f"{prefix}_{name}", ins, [ca.densify(o) for o in outs], names_in, names_out)

    return {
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
