/* rollout.c -- the rollout policy's ranking (robotmpc).
 *
 * Python: control/rollout.py (rollout_costs, rank) and control/interpolation.py
 * _Interpolating._rollout. Each candidate of the grid (the layout's
 * rmpc_grid_lm / rmpc_grid_lmt, in robotmpc.problem.layout.rollout_grid's
 * order) has the input plan du_i = DU_i0 + DU_i,1: th of the horizon rows; it
 * is clipped to the limits [lo_raw, hi_raw] (the deviations u_max allows from
 * U_N), rolled out open loop on the cycle's (A, B) from dx, and costed as
 *     J = sum_i x_i' Q x_i + du_i' R du_i  +  x_N' P_LQ x_N.
 * The deadline pays RMPC_ROLLOUT_NS per candidate from the cycle's budget,
 * the vertices first; the first candidate within RMPC_TIE_REL of the least
 * finite cost wins. How it is built into each cycle library: cycle_internal.h.
 */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <string.h>

#include "RMPC_INTERNAL_H"

/* J of candidate th: its plan clipped and rolled out (see the file's comment). */
static double candidate_cost(const RMPC_CONTEXT* c, const double* th) {
    const int n = c->n;
    const double *A = c->A, *B = c->B;
    double x[NX], x_next[NX], u[NU], J = 0.0;
    for (int k = 0; k < NX; ++k) x[k] = c->V[k * 3]; /* dx: the split's first column */
    for (int i = 0; i < N; ++i) {
        for (int j = 0; j < NU; ++j) {
            const int row = i * NU + j;
            double v = c->DU[row * 3];
            for (int l = 0; l < n; ++l) v += c->DU[row * 3 + 1 + l] * th[l];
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
        const int64_t can = c->budget_ns > 0 ? c->budget_ns / RMPC_ROLLOUT_NS : 0;
        paid = can < total ? (int)can : total;
    }
    if (paid < total) c->deadline_hit = 1;
    c->budget_ns -= (int64_t)paid * RMPC_ROLLOUT_NS;
    r->rollout_ranked = paid;
    double least = INFINITY;
    for (int k = 0; k < paid; ++k) {
        const double J = candidate_cost(c, grid + k * n);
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
