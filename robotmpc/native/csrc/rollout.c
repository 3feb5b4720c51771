/* rollout.c -- the rollout policy's ranking (robotmpc).
 *
 * Python: control/rollout.py (rollout_costs, rank) and control/interpolation.py
 * _Interpolating._rollout. Candidate th (the layout's rmpc_grid_lm /
 * rmpc_grid_lmt, in robotmpc.problem.layout.rollout_grid's order) is held for
 * the horizon, its split re-applied every step and the command clipped:
 *     LM:  w_i = (1 - alpha) x_i;   LMT: w_i = (1 - alpha - beta) x_i + alpha t_i,
 *     du_i = clip(-K_LQ w_i - K_ML (x_i - w_i), lo_raw_i, hi_raw_i),
 *     x_{i+1} = A x_i + B du_i,  t_{i+1} = (A - B K_LQ) w_i,  x_0 = dx,
 *     t_0 = this cycle's tail (dx without one),
 *     J = sum_i x_i' Q x_i + du_i' R du_i  +  x_N' P_LQ x_N.
 * The deadline pays RMPC_ROLLOUT_NS per candidate from the cycle's budget,
 * and RMPC_ROLLOUT_SETUP candidates more for A - B K_LQ, the vertices first;
 * the first candidate within RMPC_TIE_REL of the least finite cost wins. How
 * it is built into each cycle library: cycle_internal.h.
 */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <string.h>

#include "RMPC_INTERNAL_H"

/* J of candidate th (see the file's comment); F = A - B K_LQ. */
static double candidate_cost(const RMPC_CONTEXT* c, const double* th, const double* F) {
    const int n = c->n;
    const double *A = c->A, *B = c->B, *K = c->K, *K_ml = c->K_ml;
    const double keep = 1.0 - (th[0] + (n == 2 ? th[1] : 0.0)), to_tail = n == 2 ? th[0] : 0.0;
    double x[NX], x_next[NX], t[NX], w[NX], u[NU], J = 0.0;
    for (int k = 0; k < NX; ++k) {
        x[k] = c->V[k * 3]; /* dx: the split's first column */
        t[k] = n == 2 && c->has_tail ? c->tail[k] : x[k];
    }
    for (int i = 0; i < N; ++i) {
        for (int k = 0; k < NX; ++k) w[k] = keep * x[k] + to_tail * t[k];
        for (int j = 0; j < NU; ++j) {
            const int row = i * NU + j;
            double v = 0.0;
            for (int l = 0; l < NX; ++l) v -= K[j * NX + l] * w[l] + K_ml[j * NX + l] * (x[l] - w[l]);
            if (v < c->lo_raw[row]) v = c->lo_raw[row];
            if (v > c->hi_raw[row]) v = c->hi_raw[row];
            u[j] = v;
        }
        J += rmpc_quad(c->s.Q, x, NX) + rmpc_quad(c->s.R, u, NU);
        for (int k = 0; k < NX; ++k) {
            double s = 0.0;
            for (int l = 0; l < NX; ++l) s += A[k * NX + l] * x[l];
            for (int l = 0; l < NU; ++l) s += B[k * NU + l] * u[l];
            x_next[k] = s;
        }
        memcpy(x, x_next, sizeof x);
        if (n == 2) rmpc_matvec(F, w, NX, NX, t);
    }
    return J + rmpc_quad(c->P, x, NX);
}

int RMPC_FN(rollout)(RMPC_CONTEXT* c, double* th, rmpc_result* r) {
    const int n = c->n;
    const int total = n == 1 ? RMPC_GRID_LM : RMPC_GRID_LMT;
    const double* grid = n == 1 ? rmpc_grid_lm : rmpc_grid_lmt;
    /* the candidates the budget pays for (none past the clock, with deadline_clock) */
    int paid = 0;
    if (!(c->s.deadline_clock && (double)(rmpc_now_ns() - c->t_cycle) > c->s.deadline_us * 1e3)) {
        const int64_t can = (c->budget_ns > 0 ? c->budget_ns / RMPC_ROLLOUT_NS : 0) - RMPC_ROLLOUT_SETUP;
        paid = can < 1 ? 0 : can < total ? (int)can : total;
    }
    if (paid < total) c->deadline_hit = 1;
    if (paid) c->budget_ns -= (int64_t)(paid + RMPC_ROLLOUT_SETUP) * RMPC_ROLLOUT_NS;
    r->rollout_ranked = paid;
    double F[NX * NX];
    for (int k = 0; k < NX; ++k)
        for (int l = 0; l < NX; ++l) {
            double s = c->A[k * NX + l];
            for (int m = 0; m < NU; ++m) s -= c->B[k * NU + m] * c->K[m * NX + l];
            F[k * NX + l] = s;
        }
    double least = INFINITY;
    for (int k = 0; k < paid; ++k) {
        const double J = candidate_cost(c, grid + k * n, F);
        c->rollout_J[k] = isfinite(J) ? J : INFINITY;
        if (c->rollout_J[k] < least) least = c->rollout_J[k];
    }
    if (!isfinite(least)) {
        r->rollout_kept_candidate = 1;
        return 0;
    }
    const double bar = least + RMPC_TIE_REL * fabs(least);
    int k = 0;
    while (c->rollout_J[k] > bar) ++k;
    for (int i = 0; i < n; ++i) th[i] = grid[k * n + i];
    return 1;
}
