/* tangent.c -- a robot's linearisation in fixed-size loops (robotmpc).
 *
 * (A, B) of the controller's model x_next = RK4(x, u) by forward
 * sensitivities through its stages: the expressions of
 * robotmpc/model/integrators.py (rk4_tangent) in the same order, around the
 * generated stage function FJ (the state derivative and its Jacobians,
 * CasADi's C) instead of CasADi's generic products of the sensitivities.
 * A stage's derivative is J_x S + J_u [0 I]; the velocity rows of J_x are
 * unit rows (the state is interleaved, q_i' = dq_i) and those of J_u empty,
 * so those rows of the product are copies: the same numbers, a third of the
 * work. robotmpc.native.kernels prepends the sizes, the substeps, the period
 * and the names (TFN_linearize, FJ, FJ_SZ_*), and checks the rows' structure
 * on the description before it does.
 *
 * The flat API's contract (model_codegen._flat_wrapper_c): C-order A (NX x NX)
 * and B (NX x NU); 1 if an input is not finite, 2 if an output is not, 3 if the
 * stage function fails, else 0.
 */
#include <math.h>
#include <string.h>

#define NS (NX + NU) /* sensitivity columns: d/dx, then d/du */

static int all_finite_t(const double* v, int n) {
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* k = f(xs, u) and d = J_x Ss + J_u [0 I] (row-major NX x NS); J from FJ is column-major. */
static int stage(const double* xs, const double* u, const double* Ss, double* k, double* d) {
    const casadi_real* arg[FJ_SZ_ARG];
    casadi_real* res[FJ_SZ_RES];
    casadi_int iw[FJ_SZ_IW + 1];
    casadi_real w[FJ_SZ_W + 1];
    double jx[NX * NX], ju[NX * NU];
    arg[0] = xs;
    arg[1] = u;
    res[0] = k;
    res[1] = jx;
    res[2] = ju;
    if (FJ(arg, res, iw, w, 0)) return 3;
    for (int i = 0; i < NX; i += 2) memcpy(d + i * NS, Ss + (i + 1) * NS, sizeof(double) * NS);
    for (int i = 1; i < NX; i += 2) {
        double* row = d + i * NS;
        for (int j = 0; j < NS; ++j) row[j] = 0.0;
        for (int c = 0; c < NX; ++c) {
            const double a = jx[i + c * NX];
            const double* s = Ss + c * NS;
            for (int j = 0; j < NS; ++j) row[j] += a * s[j];
        }
        for (int j = 0; j < NU; ++j) row[NX + j] += ju[i + j * NX];
    }
    return 0;
}

int TFN_linearize(const double* x, const double* u, double* A, double* B) {
    if (!all_finite_t(x, NX) || !all_finite_t(u, NU)) return 1;
    const double h = TANGENT_DT / TANGENT_SUBSTEPS, half = 0.5 * h, sixth = h / 6.0;
    double xk[NX], xs[NX], k1[NX], k2[NX], k3[NX], k4[NX];
    double S[NX * NS], Ss[NX * NS], d1[NX * NS], d2[NX * NS], d3[NX * NS], d4[NX * NS];
    memcpy(xk, x, sizeof xk);
    memset(S, 0, sizeof S);
    for (int i = 0; i < NX; ++i) S[i * NS + i] = 1.0;
    for (int step = 0; step < TANGENT_SUBSTEPS; ++step) {
        if (stage(xk, u, S, k1, d1)) return 3;
        for (int i = 0; i < NX; ++i) xs[i] = xk[i] + half * k1[i];
        for (int i = 0; i < NX * NS; ++i) Ss[i] = S[i] + half * d1[i];
        if (stage(xs, u, Ss, k2, d2)) return 3;
        for (int i = 0; i < NX; ++i) xs[i] = xk[i] + half * k2[i];
        for (int i = 0; i < NX * NS; ++i) Ss[i] = S[i] + half * d2[i];
        if (stage(xs, u, Ss, k3, d3)) return 3;
        for (int i = 0; i < NX; ++i) xs[i] = xk[i] + h * k3[i];
        for (int i = 0; i < NX * NS; ++i) Ss[i] = S[i] + h * d3[i];
        if (stage(xs, u, Ss, k4, d4)) return 3;
        for (int i = 0; i < NX; ++i) xk[i] = xk[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        for (int i = 0; i < NX * NS; ++i) S[i] = S[i] + sixth * (d1[i] + 2.0 * d2[i] + 2.0 * d3[i] + d4[i]);
    }
    for (int i = 0; i < NX; ++i) {
        memcpy(A + i * NX, S + i * NS, sizeof(double) * NX);
        memcpy(B + i * NU, S + i * NS + NX, sizeof(double) * NU);
    }
    return all_finite_t(A, NX * NX) && all_finite_t(B, NX * NU) ? 0 : 2;
}
