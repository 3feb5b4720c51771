"""Symbolic per-cycle linear algebra of the interpolation controllers.

The controllers need, every cycle and for a freshly relinearised (A, B):
two discrete Riccati solutions (LQ and ML), the cost matrix of the two-mode
prediction (Stein equations) and the predicted inputs over the horizon.
scipy does each Riccati solve in ~0.5 ms; written here as fixed-length
doubling iterations in CasADi SX and emitted as straight-line C, the whole set
runs in microseconds. scipy stays the test oracle.

The algorithms (SDA, Stein doubling, the Newton steps, the certificate) and
their constants are `robotmpc.model.linalg_algorithms`; this module makes
the sets of CasADi functions each library is generated from.

Sizes: the paper arm's (4 states, 2 inputs) is written as SX, straight-line
C with every product unrolled (microseconds). Any other arm's is the same
algorithm as MX, whose C keeps the matrix products and the linear solves
(CasADi's QR) as loops: unrolled, a 14-state doubling would be hundreds of
thousands of lines of C.
"""

from __future__ import annotations

import casadi as ca

from .linalg_algorithms import (
    _cost_terms,
    _sym,
    certificate,
    closed_loop,
    dare_sda,
    direct_stein,
    gain,
    newton_start,
    riccati_finish,
    sda_start,
    sda_step,
    stein_direct,
    stein_doubling,
    stein_step,
)

NX = 4  # the paper arm's sizes (SX); other sizes are MX (module docstring)
NU = 2
# The horizon prediction is generated in blocks of this many steps and
# chained by the caller, so any horizon runs. The default horizon (50) is one
# block, hence one foreign call per prediction; with state bounds the states
# x_1..x_N need N + 1 steps, i.e. two blocks (and shorter horizons still pay
# for a whole block: ~2 us).
PREDICTION_BLOCK = 50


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
