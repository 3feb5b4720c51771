/* rollout.c -- the rollout policy's ranking (robotmpc).
 *
 * Python: control/rollout.py (rollout_costs, rank) and control/interpolation.py
 * _Interpolating._rollout. Candidate th (the layout's rmpc_grid_lm /
 * rmpc_grid_lmt, in robotmpc.problem.layout.rollout_grid's order) splits dx
 * into w_0 + z_0, z_0 = V_z (1, th) (the split's z rows); the mean-level part
 * follows z_{i+1} = F_ML z_i, F_ML = A - B K_ML, the LQ gain acts on the rest,
 * and the command is clipped every step:
 *     du_i = clip(-K_LQ x_i + (K_LQ - K_ML) z_i, lo_raw_i, hi_raw_i),
 *     x_{i+1} = A x_i + B du_i, x_0 = dx,
 *     J = sum_i x_i' Q x_i + du_i' R du_i  +  x_N' P_LQ x_N.
 * (K_LQ - K_ML) z_i is linear in th: setup() computes it once per column,
 * g_i,j = (K_LQ - K_ML) F_ML^i V_z,j, so a candidate costs what its rollout
 * does. The deadline pays RMPC_ROLLOUT_NS per candidate from the cycle's
 * budget, and RMPC_ROLLOUT_SETUP candidates more for the setup, the vertices
 * first; the first candidate within RMPC_TIE_REL of the least finite cost
 * wins. How it is built into each cycle library: cycle_internal.h.
 */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <string.h>

#include "RMPC_INTERNAL_H"

/* c->rollout_g[(i * 3 + j) * NU ..]: g_i,j for the split's columns j = 0 .. n. */
static void setup(RMPC_CONTEXT* c) {
    const int n = c->n;
    double F[NX * NX], D[NU * NX], z[NX], z_next[NX];
    for (int k = 0; k < NX; ++k)
        for (int l = 0; l < NX; ++l) {
            double s = c->A[k * NX + l];
            for (int m = 0; m < NU; ++m) s -= c->B[k * NU + m] * c->K_ml[m * NX + l];
            F[k * NX + l] = s;
        }
    for (int k = 0; k < NU * NX; ++k) D[k] = c->K[k] - c->K_ml[k];
    for (int j = 0; j <= n; ++j) {
        for (int k = 0; k < NX; ++k) z[k] = c->V[(NX + k) * 3 + j];
        for (int i = 0; i < N; ++i) {
            rmpc_matvec(D, z, NU, NX, c->rollout_g + (i * 3 + j) * NU);
            rmpc_matvec(F, z, NX, NX, z_next);
            memcpy(z, z_next, sizeof z);
        }
    }
}

/* J of candidate th (see the file's comment). */
static double candidate_cost(const RMPC_CONTEXT* c, const double* th) {
    const int n = c->n;
    const double *A = c->A, *B = c->B, *K = c->K;
    double x[NX], x_next[NX], u[NU], J = 0.0;
    for (int k = 0; k < NX; ++k) x[k] = c->V[k * 3]; /* dx: the split's first column */
    for (int i = 0; i < N; ++i) {
        const double* g = c->rollout_g + i * 3 * NU;
        for (int j = 0; j < NU; ++j) {
            const int row = i * NU + j;
            double v = g[j];
            for (int l = 0; l < n; ++l) v += g[(1 + l) * NU + j] * th[l];
            for (int l = 0; l < NX; ++l) v -= K[j * NX + l] * x[l];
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
        const int64_t can = (c->budget_ns > 0 ? c->budget_ns / RMPC_ROLLOUT_NS : 0) - RMPC_ROLLOUT_SETUP;
        paid = can < 1 ? 0 : can < total ? (int)can : total;
    }
    if (paid < total) c->deadline_hit = 1;
    if (paid) c->budget_ns -= (int64_t)(paid + RMPC_ROLLOUT_SETUP) * RMPC_ROLLOUT_NS;
    r->rollout_ranked = paid;
    if (paid) setup(c);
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
