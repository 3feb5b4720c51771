/* gains.c -- the gains of a control cycle in C (robotmpc): the LQ gain warm
 * from the last cycle's P or cold, the mean-level gain, and the two-mode cost
 * matrix, on the generated steps of robotmpc/model/linalg_symbolic.py
 * (warm_functions, build_riccati_steps, cost_steps), each solve bounded in
 * steps and stopped once converged.
 *
 * The readable reference is the Python pipeline's
 * robotmpc.control.linalg.CycleLinearAlgebra (riccati, riccati_warm,
 * cost_matrix); cycle.c calls these once its inputs are checked.
 */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <string.h>

#include "RMPC_INTERNAL_H"
/* X = F'XF + C by doubling from X = C, M = F (the caller's buffers, both
   overwritten): steps of the generated stein_step until ||M||^2 <= RMPC_STEIN_EXIT
   or RMPC_DOUBLING_STEPS are spent. *indicator is the last ||M||^2 (INFINITY if
   no step ran). Nonzero if a generated step overflowed. */
static int stein_doubling(double* X, double* M, double* indicator) {
    double next[2][NX * NX];
    *indicator = INFINITY;
    for (int k = 0; k < RMPC_DOUBLING_STEPS && !(*indicator <= RMPC_STEIN_EXIT); ++k) {
        if (rmpc_stein_step(X, M, next[0], next[1], indicator)) return 1;
        memcpy(X, next[0], sizeof next[0]);
        memcpy(M, next[1], sizeof next[1]);
    }
    return 0;
}

/* The stabilising DARE solution P and gain K of (A, B, Q, R): the generated
   doubling algorithm of robotmpc/model/linalg_symbolic.py (dare_sda) step by step,
   stopping once converged instead of always running RMPC_DOUBLING_STEPS
   (the skipped steps would add terms below roundoff), then the Newton step.
   res = [relative residual, ||A_k|| at the stop]: as dare_sda's. Returns
   nonzero if a generated step overflowed. */
int RMPC_FN(riccati)(const double* A, const double* B, const double* Q, const double* R, double* K, double* P,
                     double* res) {
    double Ak[NX * NX], G[NX * NX], H[NX * NX], M[NX * NX], X[NX * NX], next[3][NX * NX], indicator = INFINITY;
    if (rmpc_sda_start(B, R, G)) return 1;
    memcpy(Ak, A, sizeof Ak);
    memcpy(H, Q, sizeof H);
    for (int k = 0; k < RMPC_DOUBLING_STEPS && !(indicator <= RMPC_CONVERGED); ++k) {
        if (rmpc_sda_step(Ak, G, H, next[0], next[1], next[2], &indicator)) return 1;
        memcpy(Ak, next[0], sizeof Ak);
        memcpy(G, next[1], sizeof G);
        memcpy(H, next[2], sizeof H);
    }
    double stein;
    if (rmpc_newton_start(A, B, Q, R, H, M, X) || stein_doubling(X, M, &stein)) return 1;
    if (rmpc_riccati_finish(A, B, Q, R, X, K, P, res)) return 1;
    res[1] = indicator;
    return 0;
}

/* X = F'XF + C for the gain whose closed loop is F; 0 if it cannot be had.
   Direct (small NX): one linear solve (linalg_symbolic.stein_direct).
   Doubling (larger NX): as the cold solve's Newton step, which converges
   only when F is Schur stable (the doubled matrix must vanish within
   RMPC_DOUBLING_STEPS). */
static int stein(const double* F, const double* C, double* X) {
#if RMPC_DIRECT_STEIN
    return !rmpc_stein_direct(F, C, X);
#else
    double M[NX * NX], indicator;
    memcpy(X, C, sizeof M);
    memcpy(M, F, sizeof M);
    return !stein_doubling(X, M, &indicator) && indicator <= RMPC_STEIN_EXIT;
#endif
}

/* The LQ gain warm: Newton (Hewer) steps from the previous cycle's P, as
   robotmpc.control.linalg.CycleLinearAlgebra.riccati_warm. From K =
   gain(P_prev), each step solves K's Stein equation for its cost X and takes
   the next gain gain(X); once that moves less than RMPC_GAIN_TOL (relative,
   max-abs) it is handed back with X, after Lyapunov's inequality with X
   certifies that it stabilises (A, B). Returns the steps taken, or 0 (K, P
   untouched) when the cold solve must take over: the certificate fails, a
   value is not finite, or RMPC_NEWTON_STEPS run out. */
int RMPC_FN(riccati_warm)(const double* A, const double* B, const double* Q, const double* R, const double* P_prev,
                          double* K_out, double* P_out) {
    double K[NU * NX], Kn[NU * NX], F[NX * NX], C[NX * NX], X[NX * NX], pivots[2];
    if (rmpc_gain(A, B, R, P_prev, K)) return 0;
    for (int step = 1; step <= RMPC_NEWTON_STEPS; ++step) {
        if (rmpc_closed_loop(A, B, Q, R, K, F, C) || !stein(F, C, X) || rmpc_gain(A, B, R, X, Kn)) return 0;
        double change = 0.0, size = 0.0;
        for (int i = 0; i < NU * NX; ++i) {
            const double d = fabs(Kn[i] - K[i]), m = fabs(Kn[i]);
            if (d > change) change = d;
            if (m > size) size = m;
        }
        if (change <= RMPC_GAIN_TOL * size) {
            if (rmpc_certificate(A, B, Kn, X, pivots) || !(pivots[0] > RMPC_LYAPUNOV_MARGIN)
                || !(pivots[1] > RMPC_LYAPUNOV_MARGIN))
                return 0;
            memcpy(K_out, Kn, sizeof Kn);
            memcpy(P_out, X, sizeof X);
            return step;
        }
        memcpy(K, Kn, sizeof K);
    }
    return 0;
}

/* The two-mode cost matrix P (2 NX x 2 NX) into c->Pc and its checks into
   c->res_c: the generated cost_matrix of robotmpc/model/linalg_symbolic.py
   (the Python pipeline's) step by step, each Stein doubling stopped once
   converged instead of always running RMPC_DOUBLING_STEPS (the skipped steps
   would add terms below roundoff). res_c = [residual, indicator] of P12 and
   of P22, as the generated function's. Nonzero if a generated step overflowed. */
int RMPC_FN(cost_matrix)(RMPC_CONTEXT* c) {
    double F1[NX * NX], F2[NX * NX], C12[NX * NX], C22[NX * NX], X12[NX * NX], X22[NX * NX];
    double M1[NX * NX], M2[NX * NX], next[3][NX * NX], ind12 = INFINITY, ind22, res[2];
    if (rmpc_cost_start(c->A, c->B, c->K, c->K_ml, c->s.Q, c->s.R, F1, F2, C12, C22)) return 1;
    memcpy(X12, C12, sizeof X12);
    memcpy(M1, F1, sizeof M1);
    memcpy(M2, F2, sizeof M2);
    for (int k = 0; k < RMPC_DOUBLING_STEPS && !(ind12 <= RMPC_STEIN_EXIT); ++k) {
        if (rmpc_stein_step2(X12, M1, M2, next[0], next[1], next[2], &ind12)) return 1;
        memcpy(X12, next[0], sizeof X12);
        memcpy(M1, next[1], sizeof M1);
        memcpy(M2, next[2], sizeof M2);
    }
    memcpy(X22, C22, sizeof X22);
    memcpy(M2, F2, sizeof M2);
    if (stein_doubling(X22, M2, &ind22)) return 1;
    if (rmpc_cost_finish(F1, F2, C12, C22, X12, X22, c->P, c->Pc, res)) return 1;
    c->res_c[0] = res[0];
    c->res_c[1] = ind12;
    c->res_c[2] = res[1];
    c->res_c[3] = ind22;
    return 0;
}
