/* kernels.c -- the gains' linear algebra in fixed-size loops (robotmpc).
 *
 * For arms larger than the paper's, CasADi's MX code for these pieces runs
 * generic dense products and a QR through index arrays. These are the same
 * expressions as robotmpc/model/linalg_algorithms.py, written once for the
 * sizes NX and NU the including file defines, so the compiler sees constant
 * trip counts. robotmpc.native.kernels prepends the sizes and the entry
 * points' names (KFN_gain, ...) and compiles this file into the linear
 * algebra library and the cycle library of that size, in place of CasADi's
 * flat entry points of the same names: the Python pipeline and the C cycle
 * run the same code. The paper arm's size keeps CasADi's SX code.
 *
 * Every entry point has the flat API's contract (model_codegen._flat_wrapper_c):
 * C-order (row-major) buffers; 1 if an input is not finite, 2 if an output is
 * not, else 0. Linear solves are Gaussian elimination with partial pivoting
 * (CasADi's are QR): the answers agree with CasADi's to roundoff
 * (tests/test_kernels.py).
 */
#include <math.h>
#include <string.h>

#define NN (NX * NX)

static int all_finite(const double* v, int n) {
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* C = A B, A (n x m), B (m x p). */
static void mul(const double* A, const double* B, int n, int m, int p, double* C) {
    for (int i = 0; i < n; ++i) {
        double* c = C + i * p;
        for (int j = 0; j < p; ++j) c[j] = 0.0;
        for (int k = 0; k < m; ++k) {
            const double a = A[i * m + k];
            const double* b = B + k * p;
            for (int j = 0; j < p; ++j) c[j] += a * b[j];
        }
    }
}

/* C = A' B, A (m x n), B (m x p). */
static void mul_tn(const double* A, const double* B, int m, int n, int p, double* C) {
    for (int i = 0; i < n * p; ++i) C[i] = 0.0;
    for (int k = 0; k < m; ++k) {
        const double* b = B + k * p;
        for (int i = 0; i < n; ++i) {
            const double a = A[k * n + i];
            double* c = C + i * p;
            for (int j = 0; j < p; ++j) c[j] += a * b[j];
        }
    }
}

/* S = 0.5 (S + S') in place (n x n). */
static void symmetrise(double* S, int n) {
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < i; ++j) {
            const double v = 0.5 * (S[i * n + j] + S[j * n + i]);
            S[i * n + j] = v;
            S[j * n + i] = v;
        }
}

static double fro2(const double* M, int n) {
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += M[i] * M[i];
    return s;
}

/* Solve S Y = Y0 in place for Y (n x p), S (n x n) overwritten: Gaussian
   elimination with partial pivoting. A zero pivot leaves inf or NaN in Y,
   which the caller's output check refuses. */
static void solve(double* S, double* Y, int n, int p) {
    for (int k = 0; k < n; ++k) {
        int piv = k;
        for (int i = k + 1; i < n; ++i)
            if (fabs(S[i * n + k]) > fabs(S[piv * n + k])) piv = i;
        if (piv != k) {
            for (int j = 0; j < n; ++j) {
                const double t = S[k * n + j];
                S[k * n + j] = S[piv * n + j];
                S[piv * n + j] = t;
            }
            for (int j = 0; j < p; ++j) {
                const double t = Y[k * p + j];
                Y[k * p + j] = Y[piv * p + j];
                Y[piv * p + j] = t;
            }
        }
        const double d = S[k * n + k];
        for (int i = k + 1; i < n; ++i) {
            const double l = S[i * n + k] / d;
            if (l == 0.0) continue;
            for (int j = k + 1; j < n; ++j) S[i * n + j] -= l * S[k * n + j];
            for (int j = 0; j < p; ++j) Y[i * p + j] -= l * Y[k * p + j];
        }
    }
    for (int k = n - 1; k >= 0; --k) {
        const double d = S[k * n + k];
        for (int j = 0; j < p; ++j) {
            double s = Y[k * p + j];
            for (int i = k + 1; i < n; ++i) s -= S[k * n + i] * Y[i * p + j];
            Y[k * p + j] = s / d;
        }
    }
}

/* K = (R + B'XB)^-1 B'XA (linalg_algorithms.gain). */
static void gain(const double* A, const double* B, const double* R, const double* X, double* K) {
    double BtX[NU * NX], S[NU * NU];
    mul_tn(B, X, NX, NU, NX, BtX);
    mul(BtX, B, NU, NX, NU, S);
    for (int i = 0; i < NU * NU; ++i) S[i] += R[i];
    mul(BtX, A, NU, NX, NX, K);
    solve(S, K, NU, NX);
}

/* F = A - BK, C = Q + K'RK (linalg_algorithms.closed_loop). */
static void closed_loop(const double* A, const double* B, const double* Q, const double* R, const double* K,
                        double* F, double* C) {
    double RK[NU * NX];
    mul(B, K, NX, NU, NX, F);
    for (int i = 0; i < NN; ++i) F[i] = A[i] - F[i];
    mul(R, K, NU, NU, NX, RK);
    mul_tn(K, RK, NU, NX, NX, C);
    for (int i = 0; i < NN; ++i) C[i] += Q[i];
}

/* The relative residual ||Fa' X Fb + C - X||_F / (||X||_F + 1e-300). */
static double stein_residual(const double* Fa, const double* Fb, const double* C, const double* X) {
    double T[NN], U[NN];
    mul(X, Fb, NX, NX, NX, T);
    mul_tn(Fa, T, NX, NX, NX, U);
    double r = 0.0;
    for (int i = 0; i < NN; ++i) {
        const double e = U[i] + C[i] - X[i];
        r += e * e;
    }
    return sqrt(r) / (sqrt(fro2(X, NN)) + 1e-300);
}

/* The smallest LDL' pivot of the symmetric W (its lower triangle, overwritten):
   every one of the n pivots counts, and the elimination runs to the last
   whatever their signs, as linalg_algorithms._min_pivot (which eliminates
   with the column below each pivot: the lower triangle) and its fmin, which
   passes over a NaN. */
static double min_pivot(double* W) {
    double m = W[0];
    for (int k = 0; k < NX; ++k) {
        const double p = W[k * NX + k];
        m = fmin(m, p);
        for (int i = k + 1; i < NX; ++i) {
            const double l = W[i * NX + k] / p;
            for (int j = k + 1; j <= i; ++j) W[i * NX + j] -= l * W[j * NX + k];
        }
    }
    return m;
}

int KFN_gain(const double* A, const double* B, const double* R, const double* X, double* K) {
    if (!all_finite(A, NN) || !all_finite(B, NX * NU) || !all_finite(R, NU * NU) || !all_finite(X, NN)) return 1;
    gain(A, B, R, X, K);
    return all_finite(K, NU * NX) ? 0 : 2;
}

int KFN_closed_loop(const double* A, const double* B, const double* Q, const double* R, const double* K, double* F,
                    double* C) {
    if (!all_finite(A, NN) || !all_finite(B, NX * NU) || !all_finite(Q, NN) || !all_finite(R, NU * NU)
        || !all_finite(K, NU * NX))
        return 1;
    closed_loop(A, B, Q, R, K, F, C);
    return all_finite(F, NN) && all_finite(C, NN) ? 0 : 2;
}

/* (X + M'XM, MM, ||MM||_F^2) (linalg_symbolic: stein_step(X, M, M)). */
int KFN_stein_step(const double* X, const double* M, double* X_next, double* M_next, double* indicator) {
    if (!all_finite(X, NN) || !all_finite(M, NN)) return 1;
    double T[NN];
    mul(X, M, NX, NX, NX, T);
    mul_tn(M, T, NX, NX, NX, X_next);
    for (int i = 0; i < NN; ++i) X_next[i] += X[i];
    mul(M, M, NX, NX, NX, M_next);
    *indicator = fro2(M_next, NN);
    return all_finite(X_next, NN) && all_finite(M_next, NN) && isfinite(*indicator) ? 0 : 2;
}

/* (X + M1'XM2, M1 M1, M2 M2, ||M1 M1||_F ||M2 M2||_F) (cost_steps: stein_step2). */
int KFN_stein_step2(const double* X, const double* M1, const double* M2, double* X_next, double* M1_next,
                    double* M2_next, double* indicator) {
    if (!all_finite(X, NN) || !all_finite(M1, NN) || !all_finite(M2, NN)) return 1;
    double T[NN];
    mul(X, M2, NX, NX, NX, T);
    mul_tn(M1, T, NX, NX, NX, X_next);
    for (int i = 0; i < NN; ++i) X_next[i] += X[i];
    mul(M1, M1, NX, NX, NX, M1_next);
    mul(M2, M2, NX, NX, NX, M2_next);
    *indicator = sqrt(fro2(M1_next, NN)) * sqrt(fro2(M2_next, NN));
    return all_finite(X_next, NN) && all_finite(M1_next, NN) && all_finite(M2_next, NN) && isfinite(*indicator) ? 0
                                                                                                            : 2;
}

/* [min pivot of X, min pivot of sym(X - F'XF)] / max diag X, F = A - BK
   (linalg_algorithms.certificate). */
int KFN_certificate(const double* A, const double* B, const double* K, const double* X, double* pivots) {
    if (!all_finite(A, NN) || !all_finite(B, NX * NU) || !all_finite(K, NU * NX) || !all_finite(X, NN)) return 1;
    double F[NN], T[NN], W[NN], V[NN];
    mul(B, K, NX, NU, NX, F);
    for (int i = 0; i < NN; ++i) F[i] = A[i] - F[i];
    mul(X, F, NX, NX, NX, T);
    mul_tn(F, T, NX, NX, NX, W);
    double scale = X[0];
    for (int i = 1; i < NX; ++i)
        if (X[i * NX + i] > scale) scale = X[i * NX + i];
    for (int i = 0; i < NN; ++i) W[i] = X[i] - W[i];
    symmetrise(W, NX);
    memcpy(V, X, sizeof V);
    pivots[0] = min_pivot(V) / scale;
    pivots[1] = min_pivot(W) / scale;
    return isfinite(pivots[0]) && isfinite(pivots[1]) ? 0 : 2;
}

/* G = sym(B R^-1 B') (linalg_algorithms.sda_start). */
int KFN_sda_start(const double* B, const double* R, double* G) {
    if (!all_finite(B, NX * NU) || !all_finite(R, NU * NU)) return 1;
    double S[NU * NU], RiBt[NU * NX];
    memcpy(S, R, sizeof S);
    for (int i = 0; i < NU; ++i)
        for (int j = 0; j < NX; ++j) RiBt[i * NX + j] = B[j * NU + i];
    solve(S, RiBt, NU, NX);
    mul(B, RiBt, NX, NU, NX, G);
    symmetrise(G, NX);
    return all_finite(G, NN) ? 0 : 2;
}

/* One SDA step (linalg_algorithms.sda_step): W = I + GH,
   (A W^-1 A, sym(G + A W^-1 G A'), sym(H + A' H W^-1 A), ||A W^-1 A||_F). */
int KFN_sda_step(const double* A, const double* G, const double* H, double* A_next, double* G_next, double* H_next,
                 double* indicator) {
    if (!all_finite(A, NN) || !all_finite(G, NN) || !all_finite(H, NN)) return 1;
    double W[NN], Y[NX * 2 * NX], WiA[NN], WiG[NN], T[NN];
    mul(G, H, NX, NX, NX, W);
    for (int i = 0; i < NX; ++i) W[i * NX + i] += 1.0;
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NX; ++j) {
            Y[i * 2 * NX + j] = A[i * NX + j];
            Y[i * 2 * NX + NX + j] = G[i * NX + j];
        }
    solve(W, Y, NX, 2 * NX);
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NX; ++j) {
            WiA[i * NX + j] = Y[i * 2 * NX + j];
            WiG[i * NX + j] = Y[i * 2 * NX + NX + j];
        }
    mul(A, WiA, NX, NX, NX, A_next);
    mul(A, WiG, NX, NX, NX, T); /* A W^-1 G, then times A' */
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NX; ++j) {
            double s = 0.0;
            for (int k = 0; k < NX; ++k) s += T[i * NX + k] * A[j * NX + k];
            G_next[i * NX + j] = G[i * NX + j] + s;
        }
    symmetrise(G_next, NX);
    mul(H, WiA, NX, NX, NX, T); /* H W^-1 A, then A' times it */
    mul_tn(A, T, NX, NX, NX, H_next);
    for (int i = 0; i < NN; ++i) H_next[i] += H[i];
    symmetrise(H_next, NX);
    *indicator = sqrt(fro2(A_next, NN));
    return all_finite(A_next, NN) && all_finite(G_next, NN) && all_finite(H_next, NN) && isfinite(*indicator) ? 0
                                                                                                            : 2;
}

/* The Newton step's Stein equation for the gain of X (linalg_algorithms.newton_start). */
int KFN_newton_start(const double* A, const double* B, const double* Q, const double* R, const double* X, double* F,
                     double* C) {
    if (!all_finite(A, NN) || !all_finite(B, NX * NU) || !all_finite(Q, NN) || !all_finite(R, NU * NU)
        || !all_finite(X, NN))
        return 1;
    double K[NU * NX];
    gain(A, B, R, X, K);
    closed_loop(A, B, Q, R, K, F, C);
    return all_finite(F, NN) && all_finite(C, NN) ? 0 : 2;
}

/* The symmetrised X, its gain and its relative DARE residual (linalg_algorithms.riccati_finish). */
int KFN_riccati_finish(const double* A, const double* B, const double* Q, const double* R, const double* X, double* K,
                       double* P, double* residual) {
    if (!all_finite(A, NN) || !all_finite(B, NX * NU) || !all_finite(Q, NN) || !all_finite(R, NU * NU)
        || !all_finite(X, NN))
        return 1;
    double F[NN], C[NN];
    memcpy(P, X, sizeof F);
    symmetrise(P, NX);
    gain(A, B, R, P, K);
    closed_loop(A, B, Q, R, K, F, C);
    *residual = stein_residual(F, F, C, P);
    return all_finite(K, NU * NX) && all_finite(P, NN) && isfinite(*residual) ? 0 : 2;
}

/* The two modes' closed loops and the cost matrix's Stein constants (linalg_algorithms._cost_terms). */
int KFN_cost_start(const double* A, const double* B, const double* K_LQ, const double* K_ML, const double* Q,
                   const double* R, double* F1, double* F2, double* C12, double* C22) {
    if (!all_finite(A, NN) || !all_finite(B, NX * NU) || !all_finite(K_LQ, NU * NX) || !all_finite(K_ML, NU * NX)
        || !all_finite(Q, NN) || !all_finite(R, NU * NU))
        return 1;
    double RK[NU * NX];
    mul(B, K_LQ, NX, NU, NX, F1);
    mul(B, K_ML, NX, NU, NX, F2);
    for (int i = 0; i < NN; ++i) {
        F1[i] = A[i] - F1[i];
        F2[i] = A[i] - F2[i];
    }
    mul(R, K_ML, NU, NU, NX, RK);
    mul_tn(K_LQ, RK, NU, NX, NX, C12);
    mul_tn(K_ML, RK, NU, NX, NX, C22);
    for (int i = 0; i < NN; ++i) {
        C12[i] += Q[i];
        C22[i] += Q[i];
    }
    return all_finite(F1, NN) && all_finite(F2, NN) && all_finite(C12, NN) && all_finite(C22, NN) ? 0 : 2;
}

/* P = [[P_LQ, X12], [X12', sym(X22)]] and the two Stein solves' relative
   residuals (linalg_symbolic.cost_steps: cost_finish). */
int KFN_cost_finish(const double* F1, const double* F2, const double* C12, const double* C22, const double* X12,
                    const double* X22, const double* P_LQ, double* P, double* residual) {
    if (!all_finite(F1, NN) || !all_finite(F2, NN) || !all_finite(C12, NN) || !all_finite(C22, NN)
        || !all_finite(X12, NN) || !all_finite(X22, NN) || !all_finite(P_LQ, NN))
        return 1;
    const int n2 = 2 * NX;
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NX; ++j) {
            P[i * n2 + j] = P_LQ[i * NX + j];
            P[i * n2 + NX + j] = X12[i * NX + j];
            P[(NX + j) * n2 + i] = X12[i * NX + j];
            P[(NX + i) * n2 + NX + j] = 0.5 * (X22[i * NX + j] + X22[j * NX + i]);
        }
    residual[0] = stein_residual(F1, F2, C12, X12);
    residual[1] = stein_residual(F2, F2, C22, X22);
    return all_finite(P, n2 * n2) && isfinite(residual[0]) && isfinite(residual[1]) ? 0 : 2;
}
