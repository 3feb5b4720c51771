/* cycle.c -- one control cycle of LQ, LM or LMT in C (robotmpc), once its
 * inputs are checked (entry.c: the public entry points).
 *
 * How it is built into each cycle library: cycle_internal.h. The gains
 * (K_LQ warm or cold, K_ML, the cost matrix): gains.c. The contexts'
 * life and the solver state they share: context.c. The public API is
 * <prefix>_cycle.h.
 *
 * The readable reference is the Python pipeline, step for step:
 * robotmpc/control/base.py (Controller.compute) and
 * robotmpc/control/interpolation.py (_Interpolating._finish, _accept,
 * _infeasible, LM and LMT). The two are tested to agree
 * (tests/test_cycle_c_equivalence.py).
 */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <string.h>
#include <time.h>

#include "RMPC_INTERNAL_H"

#define all_finite rmpc_all_finite

/* ------------------------------------------------------------ the cycle */
#define quad rmpc_quad

/* tail = (A - B K) w */
static void continue_plan(RMPC_CONTEXT* c, const double* w) {
    double Phi[NX * NX];
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NX; ++j) {
            double s = 0.0;
            for (int k = 0; k < NU; ++k) s += c->B[i * NU + k] * c->K[k * NX + j];
            Phi[i * NX + j] = c->A[i * NX + j] - s;
        }
    rmpc_matvec(Phi, w, NX, NX, c->tail);
    c->has_tail = 1;
}

/* One mode's plan from v over the prediction: du_i = -K Phi^i v and
   x_i = Phi^i v (Phi = A - B K), i = 0..PRED-1, by the generated
   lq_prediction block by block. Nonzero if a value is not finite. */
static int mode_plan(const RMPC_CONTEXT* c, const double* K, const double* v, double* du, double* x) {
    double w[NX], wn[NX];
    memcpy(w, v, sizeof w);
    for (int b = 0; b < NBLOCKS; ++b) {
        if (rmpc_lq_prediction(c->A, c->B, K, w, du + b * NU * RMPC_BLOCK, x + b * NX * RMPC_BLOCK, wn)) return 1;
        memcpy(w, wn, sizeof w);
    }
    return 0;
}

/* The predicted inputs and states of the three columns of V = [s0, S]
   (DU, DX: row k, column j at [k * 3 + j]), from the plans of the distinct
   mode vectors only, since the two-mode prediction is linear and
   block-diagonal ([w; z] -> Phi_LQ^i w, Phi_ML^i z): s0 = [dx; 0] is the LQ
   plan the check already made; LM's alpha column [-dx; dx] and LMT's beta
   column are minus it plus the ML plan of dx; LMT's alpha column
   [t - dx; dx - t] is the LQ plan of t - dx plus the ML plan of dx - t (zero
   without a tail, t = dx). Three single plans (LM: one) where the three
   columns in both modes would be six; the same sums, term by term, as the
   Python pipeline's generated `prediction` of V (LM reads columns 0 and 1
   only). Nonzero if not finite. */
static int column_plans(RMPC_CONTEXT* c, const double* dx) {
    if (mode_plan(c, c->K_ml, dx, c->du_m, c->dx_m)) return 1;
    const int alpha_void = c->n == 2 && !c->has_tail;
    if (c->n == 2 && !alpha_void) {
        double d[NX], e[NX];
        for (int k = 0; k < NX; ++k) {
            d[k] = c->tail[k] - dx[k];
            e[k] = dx[k] - c->tail[k];
        }
        if (mode_plan(c, c->K, d, c->du_a, c->dx_a) || mode_plan(c, c->K_ml, e, c->du_b, c->dx_b)) return 1;
    }
    const int last = c->n; /* the column of -LQ(dx) + ML(dx): LM's alpha, LMT's beta */
    for (int k = 0; k < NU * PRED; ++k) {
        double* row = c->DU + k * 3;
        row[0] = c->du_lq[k];
        row[last] = -c->du_lq[k] + c->du_m[k];
        if (c->n == 2) row[1] = alpha_void ? 0.0 : c->du_a[k] + c->du_b[k];
    }
    for (int k = 0; k < NX * PRED; ++k) {
        double* row = c->DX + k * 3;
        row[0] = c->dx_lq[k];
        row[last] = -c->dx_lq[k] + c->dx_m[k];
        if (c->n == 2) row[1] = alpha_void ? 0.0 : c->dx_a[k] + c->dx_b[k];
    }
    return 0;
}

/* The interpolation columns V = [s0, S]: [w; z] = s0 + S theta. */
static void columns(RMPC_CONTEXT* c, const double* dx) {
    double* V = c->V;
    const double* t = (c->n == 2 && c->has_tail) ? c->tail : dx;
    for (int k = 0; k < NX; ++k) {
        V[k * 3 + 0] = dx[k];
        V[(NX + k) * 3 + 0] = 0.0;
        if (c->n == 1) {
            V[k * 3 + 1] = -dx[k];
            V[(NX + k) * 3 + 1] = dx[k];
            V[k * 3 + 2] = 0.0;
            V[(NX + k) * 3 + 2] = 0.0;
        } else {
            V[k * 3 + 1] = t[k] - dx[k]; /* alpha: towards the tail */
            V[(NX + k) * 3 + 1] = dx[k] - t[k];
            V[k * 3 + 2] = -dx[k]; /* beta: towards mean level */
            V[(NX + k) * 3 + 2] = dx[k];
        }
    }
}

/* The LQ command du = -K_LQ dx and its cost dx' P_LQ dx into r; nonzero (and
   r->error set, du zeroed) if either is not finite. */
static int lq_command(const RMPC_CONTEXT* c, const double* dx, rmpc_result* r) {
    rmpc_matvec(c->K, dx, NU, NX, r->du);
    for (int i = 0; i < NU; ++i) r->du[i] = -r->du[i];
    r->cost = quad(c->P, dx, NX);
    if (!all_finite(r->du, NU) || !isfinite(r->cost)) {
        memset(r->du, 0, sizeof r->du);
        r->error = RMPC_ERR_COMMAND_NOT_FINITE;
        return 1;
    }
    return 0;
}

static int cycle_body(RMPC_CONTEXT* c, const double* dx, const double* U, const double* X, rmpc_result* r, int64_t t0,
                      int64_t t1);

/* -------------------------------------- the deadline's clock (deadline_clock)
   Python: robotmpc.control.deadline.late. Each phase is paid from the deadline before it
   starts: with deadline_clock, a phase that would end past deadline_us at the
   cost it took when it last ran (est_ns) is not started, and the cycle hands
   back the fallback for where it stands, with the phase named. A phase not
   started has its cost halved, so that it is tried again within a few cycles
   and measured anew: one slow cycle does not lock a phase out. */
static int late(RMPC_CONTEXT* c, int64_t now, int est) {
    if (!(c->s.deadline_clock && (double)(now - c->t_cycle + c->est_ns[est]) > c->s.deadline_us * 1e3)) return 0;
    c->est_ns[est] /= 2;
    return 1;
}

/* The split of a plan that needs no ML gain: w = dx, z = 0. */
static void lq_split(RMPC_CONTEXT* c, const double* dx) {
    memcpy(c->w0, dx, sizeof c->w0);
    memset(c->z0, 0, sizeof c->z0);
    c->used_ml = 0;
}

/* No time for this cycle's gain (deadline_clock): the last good cycle's K_LQ
   on this dx, its plan (and LMT's tail) continued on this cycle's model; before
   any good cycle, du = 0 (the nominal torque). No cost: the gain's P is not
   this model's. The warm start stays (finish). */
static int kept_gain(RMPC_CONTEXT* c, const double* dx, rmpc_result* r, int64_t t0, int64_t t1) {
    r->status = RMPC_STATUS_DEADLINE_FALLBACK;
    r->deadline_phase = RMPC_PHASE_GAINS;
    r->cost = NAN;
    r->ns[RMPC_PHASE_MODEL] = t1 - t0;
    if (!c->has_plan) return RMPC_RECOVERED; /* du zeroed at the start (entry.c: begin) */
    memcpy(c->K, c->plan_K, sizeof c->K);
    rmpc_matvec(c->K, dx, NU, NX, r->du);
    for (int i = 0; i < NU; ++i) r->du[i] = -r->du[i];
    if (!all_finite(r->du, NU)) {
        memset(r->du, 0, sizeof r->du);
        r->error = RMPC_ERR_COMMAND_NOT_FINITE;
        return RMPC_INTERNAL_ERROR;
    }
    r->gains_path = RMPC_GAINS_KEPT;
    lq_split(c, dx);
    if (c->n == 2) continue_plan(c, dx);
    return RMPC_RECOVERED;
}

/* The LQ plan's largest violation of the horizon rows (its check found one). */
static double lq_violation(const RMPC_CONTEXT* c) {
    double v = 0.0;
    for (int k = 0; k < NU * N; ++k) {
        const double below = c->lo_raw[k] - c->du_lq[k], above = c->du_lq[k] - c->hi_raw[k];
        if (below > v) v = below;
        if (above > v) v = above;
    }
#if RMPC_SB
    for (int k = 0; k < NX * N; ++k) {
        const double below = c->lo_raw[NU * N + k] - c->dx_lq[NX + k], above = c->dx_lq[NX + k] - c->hi_raw[NU * N + k];
        if (below > v) v = below;
        if (above > v) v = above;
    }
#endif
    return v;
}

/* No time for the next phase once K_LQ is this cycle's (deadline_clock): the
   LQ command, as the actuator clips it, with the LQ plan's violation (NaN
   before its check), LMT's tail continued as for a feasible LQ plan; the
   phases' times so far (model, gains, cost matrix, constraints). */
static int lq_fallback(RMPC_CONTEXT* c, const double* dx, rmpc_result* r, int phase, double violation,
                       const int64_t* ns) {
    if (lq_command(c, dx, r)) return RMPC_INTERNAL_ERROR;
    if (c->n == 2) continue_plan(c, dx);
    r->status = RMPC_STATUS_DEADLINE_FALLBACK;
    r->deadline_phase = phase;
    r->max_violation = violation;
    for (int i = 0; i < RMPC_PHASE_QP; ++i) r->ns[i] = ns[i];
    return RMPC_RECOVERED;
}

/* The cycle, and on success its P_LQ kept as the next gain's warm start: a
   cycle that fails, or had no time for its own gain, leaves the warm start as
   it was (as the Python pipeline). */
int RMPC_FN(finish)(RMPC_CONTEXT* c, const double* dx, const double* U, const double* X, rmpc_result* r, int64_t t0,
                    int64_t t1) {
    const int code = cycle_body(c, dx, U, X, r, t0, t1);
    if (code != RMPC_OK && code != RMPC_RECOVERED) return code;
    if (r->gains_path == RMPC_GAINS_KEPT) RMPC_FN(keep_plan)(c, r); /* the last good gain, on this model */
    if (r->gains_path == RMPC_GAINS_KEPT || r->gains_path == RMPC_GAINS_NONE) return code; /* no gain of its own */
    memcpy(c->P_warm, c->P, sizeof c->P_warm);
    c->has_warm = 1;
    RMPC_FN(keep_plan)(c, r);
    return code;
}

static int cycle_body(RMPC_CONTEXT* c, const double* dx, const double* U, const double* X, rmpc_result* r, int64_t t0,
                      int64_t t1) {
    const int n = c->n;
    c->t_cycle = t0;
    c->budget_ns = (int64_t)(c->s.deadline_us * 1e3) - RMPC_DEADLINE_RESERVE_NS;
    c->deadline_hit = 0;
    if (c->s.controller != RMPC_MPC && late(c, t1, RMPC_EST_GAIN)) return kept_gain(c, dx, r, t0, t1);
    /* gains: K_LQ, P_LQ, warm from the last cycle's P when that gives a
       certified gain, else cold */
    const int steps = c->has_warm ? RMPC_FN(riccati_warm)(c->A, c->B, c->s.Q, c->s.R, c->P_warm, c->K, c->P) : 0;
    if (steps) {
        r->gains_path = RMPC_GAINS_WARM;
        r->newton_steps = steps;
    } else {
        if (RMPC_FN(riccati)(c->A, c->B, c->s.Q, c->s.R, c->K, c->P, c->res) || !(c->res[0] <= c->s.riccati_tol)
            || !(c->res[1] <= RMPC_CONVERGED)) {
            r->error = RMPC_ERR_RICCATI_NOT_CONVERGED;
            r->ns[RMPC_PHASE_MODEL] = t1 - t0;
            return RMPC_INTERNAL_ERROR;
        }
        r->gains_path = RMPC_GAINS_COLD;
    }
    int64_t t2 = rmpc_now_ns();
    c->est_ns[RMPC_EST_GAIN] = t2 - t1;
    lq_split(c, dx); /* LQ, the MPC peer and a feasible LQ plan; the QP's split replaces it below */
    if (c->s.controller == RMPC_MPC) return RMPC_FN(finish_mpc)(c, dx, U, r, t0, t1, t2);
    if (c->s.controller == RMPC_LQ) {
        if (lq_command(c, dx, r)) return RMPC_INTERNAL_ERROR;
        r->status = RMPC_STATUS_OPTIMAL_UNCONSTRAINED;
        r->ns[RMPC_PHASE_MODEL] = t1 - t0;
        r->ns[RMPC_PHASE_GAINS] = rmpc_now_ns() - t1;
        return RMPC_OK;
    }
    /* constraints: the rows' bounds before the offset */
    for (int i = 0; i < N; ++i)
        for (int j = 0; j < NU; ++j) {
            c->lo_raw[i * NU + j] = -c->s.u_max[j] - U[i * NU + j];
            c->hi_raw[i * NU + j] = c->s.u_max[j] - U[i * NU + j];
        }
#if RMPC_SB
    for (int i = 0; i < N; ++i)
        for (int j = 0; j < NX; ++j) {
            c->lo_raw[NU * N + i * NX + j] = c->s.x_min[j] - X[i * NX + j];
            c->hi_raw[NU * N + i * NX + j] = c->s.x_max[j] - X[i * NX + j];
        }
#else
    (void)X;
#endif
    if (late(c, t2, RMPC_EST_CHECK)) {
        const int64_t ns[4] = {t1 - t0, t2 - t1, 0, 0};
        return lq_fallback(c, dx, r, RMPC_PHASE_CONSTRAINTS, NAN, ns);
    }
    /* The LQ plan first: the unconstrained optimum, the answer when it meets every row. */
    if (mode_plan(c, c->K, dx, c->du_lq, c->dx_lq)) {
        r->error = RMPC_ERR_PREDICTION_NOT_FINITE;
        return RMPC_INTERNAL_ERROR;
    }
    int feasible = 1;
    for (int k = 0; k < NU * N && feasible; ++k)
        if (!(c->du_lq[k] >= c->lo_raw[k] && c->du_lq[k] <= c->hi_raw[k])) feasible = 0;
#if RMPC_SB
    for (int k = 0; k < NX * N && feasible; ++k)
        if (!(c->dx_lq[NX + k] >= c->lo_raw[NU * N + k] && c->dx_lq[NX + k] <= c->hi_raw[NU * N + k])) feasible = 0;
#endif
    if (feasible) {
        int64_t t3 = rmpc_now_ns();
        c->est_ns[RMPC_EST_CHECK] = t3 - t2;
        if (lq_command(c, dx, r)) return RMPC_INTERNAL_ERROR;
        if (n == 2) continue_plan(c, dx);
        r->status = RMPC_STATUS_OPTIMAL_UNCONSTRAINED;
        r->max_violation = 0.0;
        r->ns[RMPC_PHASE_MODEL] = t1 - t0;
        r->ns[RMPC_PHASE_GAINS] = t2 - t1;
        r->ns[RMPC_PHASE_CONSTRAINTS] = t3 - t2;
        return RMPC_OK;
    }
    int64_t t_check = rmpc_now_ns();
    c->est_ns[RMPC_EST_CHECK] = t_check - t2;
    if (late(c, t_check, RMPC_EST_ML)) {
        const int64_t ns[4] = {t1 - t0, t2 - t1, 0, t_check - t2};
        return lq_fallback(c, dx, r, RMPC_PHASE_GAINS, lq_violation(c), ns);
    }
    /* gains: K_ML */
    if (RMPC_FN(riccati)(c->A, c->B, c->s.Q, c->R_ml, c->K_ml, c->P_ml, c->res_ml) || !(c->res_ml[0] <= c->s.riccati_tol)
        || !(c->res_ml[1] <= RMPC_CONVERGED)) {
        r->error = RMPC_ERR_RICCATI_NOT_CONVERGED;
        return RMPC_INTERNAL_ERROR;
    }
    int64_t t_ml = rmpc_now_ns();
    c->est_ns[RMPC_EST_ML] = t_ml - t_check;
    if (late(c, t_ml, RMPC_EST_COST)) {
        const int64_t ns[4] = {t1 - t0, (t2 - t1) + (t_ml - t_check), 0, t_check - t2};
        return lq_fallback(c, dx, r, RMPC_PHASE_COST_MATRIX, lq_violation(c), ns);
    }
    /* cost_matrix: P (2 NX x 2 NX) */
    if (RMPC_FN(cost_matrix)(c) || !(c->res_c[0] <= c->s.riccati_tol && c->res_c[2] <= c->s.riccati_tol)
        || !(c->res_c[1] <= RMPC_CONVERGED && c->res_c[3] <= RMPC_CONVERGED)) {
        r->error = RMPC_ERR_STEIN_NOT_CONVERGED;
        return RMPC_INTERNAL_ERROR;
    }
    int64_t t3 = rmpc_now_ns();
    c->est_ns[RMPC_EST_COST] = t3 - t_ml;
    if (late(c, t3, RMPC_EST_ROWS)) {
        const int64_t ns[4] = {t1 - t0, (t2 - t1) + (t_ml - t_check), t3 - t_ml, t_check - t2};
        return lq_fallback(c, dx, r, RMPC_PHASE_CONSTRAINTS, lq_violation(c), ns);
    }
    /* constraints: the rows, linear in theta */
    columns(c, dx);
    if (column_plans(c, dx)) {
        r->error = RMPC_ERR_PREDICTION_NOT_FINITE;
        return RMPC_INTERNAL_ERROR;
    }
    for (int k = 0; k < NU * N; ++k) {
        const double off = c->DU[k * 3];
        for (int i = 0; i < n; ++i) c->G[k * n + i] = c->DU[k * 3 + 1 + i];
        c->lo[k] = c->lo_raw[k] - off;
        c->hi[k] = c->hi_raw[k] - off;
    }
#if RMPC_SB
    for (int k = 0; k < NX * N; ++k) {
        const int row = NU * N + k;
        const double off = c->DX[(NX + k) * 3];
        for (int i = 0; i < n; ++i) c->G[row * n + i] = c->DX[(NX + k) * 3 + 1 + i];
        c->lo[row] = c->lo_raw[row] - off;
        c->hi[row] = c->hi_raw[row] - off;
    }
#endif
    int64_t t4 = rmpc_now_ns();
    c->est_ns[RMPC_EST_ROWS] = t4 - t3;
    /* With the clock, the QP's budget is at most what the deadline leaves of it now. */
    if (c->s.deadline_clock) {
        const int64_t left = (int64_t)(c->s.deadline_us * 1e3) - (t4 - t0);
        if (left < c->budget_ns) c->budget_ns = left;
    }
    /* qp: J(theta) = J0 + f' theta + 0.5 theta' H theta */
    {
        double PS[NV2 * 2], trace = 0.0;
        const double* V = c->V;
        for (int k = 0; k < NV2; ++k)
            for (int i = 0; i < n; ++i) {
                double s = 0.0;
                for (int l = 0; l < NV2; ++l) s += c->Pc[k * NV2 + l] * V[l * 3 + 1 + i];
                PS[k * n + i] = s;
            }
        for (int i = 0; i < n; ++i) {
            for (int j = 0; j < n; ++j) {
                double s = 0.0;
                for (int k = 0; k < NV2; ++k) s += V[k * 3 + 1 + i] * PS[k * n + j];
                c->H[i * n + j] = 2.0 * s;
            }
            double s = 0.0;
            for (int k = 0; k < NV2; ++k) s += PS[k * n + i] * V[k * 3];
            c->f[i] = 2.0 * s;
            trace += c->H[i * n + i];
        }
        /* A direction can be void (no tail yet: t = dx): a relative ridge
           picks the minimum-norm point of the flat valley. */
        const double ridge = RIDGE * (trace > 1e-300 ? trace : 1e-300);
        for (int i = 0; i < n; ++i) c->H[i * n + i] += ridge;
        double s0[NV2];
        for (int k = 0; k < NV2; ++k) s0[k] = V[k * 3];
        c->J0 = quad(c->Pc, s0, NV2);
    }
    /* A row ranges between its values at the vertices over the simplex: one
       missing [lo, hi] everywhere makes the QP infeasible; one inside it
       everywhere can never bind (freed for OSQP). */
    int n_live = 0, hopeless = 0;
    for (int k = 0; k < ROWS; ++k) {
        double vmin = 0.0, vmax = 0.0;
        for (int i = 0; i < n; ++i) {
            const double g = c->G[k * n + i];
            if (g < vmin) vmin = g;
            if (g > vmax) vmax = g;
        }
        c->live[k] = !(vmin >= c->lo[k] && vmax <= c->hi[k]);
        if (vmax < c->lo[k] || vmin > c->hi[k]) hopeless = 1;
        if (c->live[k]) {
            if (n_live < RMPC_SLOTS) {
                for (int i = 0; i < n; ++i) c->Gq[n_live * n + i] = c->G[k * n + i];
                c->loq[n_live] = c->lo[k];
                c->hiq[n_live] = c->hi[k];
            }
            ++n_live;
        }
    }
    const int compact = n_live <= RMPC_SLOTS;
    if (compact) {
        for (int k = n_live; k < RMPC_SLOTS; ++k) {
            for (int i = 0; i < n; ++i) c->Gq[k * n + i] = 0.0;
            c->loq[k] = -INFINITY;
            c->hiq[k] = INFINITY;
        }
    } else {
        memcpy(c->Gq, c->G, sizeof(double) * ROWS * n);
        for (int k = 0; k < ROWS; ++k) {
            c->loq[k] = c->live[k] ? c->lo[k] : -INFINITY;
            c->hiq[k] = c->live[k] ? c->hi[k] : INFINITY;
        }
    }
    r->live_rows = n_live;
    r->qp_instance = compact ? 1 : 2;
    double th[2] = {0.0, 0.0};
    int status;
    RMPC_FN(qp_lock)();
    if (RMPC_ROLLOUT_RANKED) {
        /* every constrained cycle ranked by its clipped rollout, no QP (Python: RolloutScope.CONSTRAINED) */
        r->qp_instance = 0;
        RMPC_FN(infeasible)(c, compact, th, r);
        status = RMPC_STATUS_ROLLOUT_RANKED;
    } else if (hopeless) {
        r->qp_instance = 0;
        RMPC_FN(infeasible)(c, compact, th, r);
        status = RMPC_STATUS_INFEASIBLE_RECOVERED;
    } else {
        const int q = rmpc_qp_index[n][compact ? 0 : 1];
        int solver;
        const int finite = RMPC_FN(qp_solve)(c, q, &solver);
        r->solver_status = solver;
        r->qp_iterations = solver == RMPC_SOLVER_ERROR ? 0 : c->qi[1];
        status = RMPC_FN(accept)(c, q, compact, finite, solver, th, r);
    }
    RMPC_FN(qp_unlock)();
    if (c->deadline_hit && status != RMPC_STATUS_OPTIMAL_CONSTRAINED) {
        status = RMPC_STATUS_DEADLINE_FALLBACK;
        r->deadline_phase = RMPC_PHASE_QP;
    }
    /* the command, checked, and the plan it continues */
    double w0[NX];
    for (int j = 0; j < NU; ++j) {
        double s = c->DU[j * 3];
        for (int i = 0; i < n; ++i) s += c->DU[j * 3 + 1 + i] * th[i];
        r->du[j] = s;
    }
    for (int k = 0; k < NX; ++k) {
        double s = c->V[k * 3], t = c->V[(NX + k) * 3];
        for (int i = 0; i < n; ++i) {
            s += c->V[k * 3 + 1 + i] * th[i];
            t += c->V[(NX + k) * 3 + 1 + i] * th[i];
        }
        w0[k] = s;
        c->w0[k] = s;
        c->z0[k] = t;
    }
    c->used_ml = 1;
    r->alpha = th[0];
    r->beta = n == 2 ? th[1] : 0.0;
    r->cost = RMPC_FN(cost)(c, th);
    r->max_violation = RMPC_FN(violation)(c, th);
    if (!all_finite(r->du, NU) || !isfinite(r->cost) || !isfinite(r->max_violation)) {
        memset(r->du, 0, sizeof r->du);
        r->error = RMPC_ERR_COMMAND_NOT_FINITE;
        return RMPC_INTERNAL_ERROR;
    }
    if (n == 2) continue_plan(c, w0);
    r->status = status;
    int64_t t5 = rmpc_now_ns();
    r->ns[RMPC_PHASE_MODEL] = t1 - t0;
    r->ns[RMPC_PHASE_GAINS] = (t2 - t1) + (t_ml - t_check);
    r->ns[RMPC_PHASE_COST_MATRIX] = t3 - t_ml;
    r->ns[RMPC_PHASE_CONSTRAINTS] = (t_check - t2) + (t4 - t3);
    r->ns[RMPC_PHASE_QP] = t5 - t4;
    return status == RMPC_STATUS_OPTIMAL_CONSTRAINED ? RMPC_OK : RMPC_RECOVERED;
}
