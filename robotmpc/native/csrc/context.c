/* context.c -- a generated control cycle's contexts: create, destroy, reset,
 * the tail, the last good cycle's gains and plan, and the OSQP solver state
 * they share in turn (robotmpc; see cycle_internal.h for how it is built). */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "RMPC_INTERNAL_H"

#define all_finite rmpc_all_finite

/* ------------------------------------------------------------------ helpers */
static int symmetric(const double* M, int n) {
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < i; ++j)
            if (fabs(M[i * n + j] - M[j * n + i]) > 1e-12 * (fabs(M[i * n + j]) + fabs(M[j * n + i]) + 1e-300))
                return 0;
    return 1;
}

/* R positive definite within the contract's conditioning, by Cholesky (n small).
 * Every pivot of a symmetric positive definite M lies in [lambda_min, lambda_max],
 * so an R the contract accepts (eigenvalues >= RMPC_WEIGHT_MIN, condition number
 * <= RMPC_R_CONDITION_MAX) has every pivot >= max(RMPC_WEIGHT_MIN, max_i M_ii /
 * RMPC_R_CONDITION_MAX); half that floor is the bound, so rounding at the contract's
 * edge is no refusal. A pivot only > 0 is not enough: an exactly singular R
 * ([[2, 2], [2, 2]]) leaves a pivot of 4.4e-16 by rounding. */
static int weight_definite(const double* M, int n) {
    double L[NU * NU];
    double diag = 0.0;
    for (int i = 0; i < n; ++i) diag = fmax(diag, M[i * n + i]);
    const double floor = 0.5 * fmax(RMPC_WEIGHT_MIN, diag / RMPC_R_CONDITION_MAX);
    for (int i = 0; i < n; ++i)
        for (int j = 0; j <= i; ++j) {
            double s = M[i * n + j];
            for (int k = 0; k < j; ++k) s -= L[i * n + k] * L[j * n + k];
            if (i == j) {
                if (!(s >= floor)) return 0;
                L[i * n + i] = sqrt(s);
            } else {
                L[i * n + j] = s / L[j * n + j];
            }
        }
    return 1;
}

static int positive(double v) { return isfinite(v) && v > 0.0; }

/* ------------------------------------------------ the QP instances' state
 * OSQP's embedded workspace of an instance is a set of C globals. Each
 * context keeps its own copy of it; the instance's globals hold the copy of
 * the context that used it last (owner), and a context whose turn follows
 * another's saves that one's and loads its own. The pristine state (as OSQP's
 * codegen wrote it: set up, never solved) is captured at the first create,
 * before any solve, and is what create and reset give a context. */
static pthread_mutex_t qp_lock = PTHREAD_MUTEX_INITIALIZER;
static RMPC_CONTEXT* qp_owner[RMPC_N_QP];
static unsigned char* qp_pristine[RMPC_N_QP];

void RMPC_FN(qp_lock)(void) { pthread_mutex_lock(&qp_lock); }
void RMPC_FN(qp_unlock)(void) { pthread_mutex_unlock(&qp_lock); }

void RMPC_FN(qp_acquire)(RMPC_CONTEXT* c, int q) {
    if (qp_owner[q] == c) return;
    if (qp_owner[q]) rmpc_qp[q].save(qp_owner[q]->state[q]);
    rmpc_qp[q].load(c->state[q]);
    qp_owner[q] = c;
}

/* After an error OSQP reported: the instance back to its initial state. */
void RMPC_FN(qp_restore_pristine)(RMPC_CONTEXT* c, int q) {
    memcpy(c->state[q], qp_pristine[q], rmpc_qp[q].state_bytes());
    rmpc_qp[q].load(c->state[q]);
    qp_owner[q] = c;
}

/* ---------------------------------------------------------- create & co. */
int RMPC_FN(create)(const rmpc_settings* settings, RMPC_CONTEXT** out, int32_t* error) {
    int32_t err = RMPC_ERR_NONE;
    if (!out) return RMPC_BAD_INPUT;
    *out = NULL;
    if (!settings || settings->controller < RMPC_LQ || settings->controller > RMPC_MPC
        || (settings->controller == RMPC_MPC && RMPC_QP_MPC < 0))
        err = RMPC_ERR_SETTINGS_CONTROLLER;
    else if (!all_finite(settings->Q, NX * NX) || !symmetric(settings->Q, NX))
        err = RMPC_ERR_SETTINGS_Q;
    else if (!all_finite(settings->R, NU * NU) || !symmetric(settings->R, NU) || !weight_definite(settings->R, NU))
        err = RMPC_ERR_SETTINGS_R;
    else if (!all_finite(settings->u_max, NU))
        err = RMPC_ERR_SETTINGS_U_MAX;
    else if (!positive(settings->riccati_tol) || !positive(settings->simplex_tol) || !positive(settings->constraint_tol))
        err = RMPC_ERR_SETTINGS_TOL;
    else if (!(isfinite(settings->ml_factor) && settings->ml_factor >= 1.0))
        err = RMPC_ERR_SETTINGS_ML_FACTOR;
    if (err == RMPC_ERR_NONE)
        for (int i = 0; i < NU; ++i)
            if (!(settings->u_max[i] > 0.0)) err = RMPC_ERR_SETTINGS_U_MAX;
    if (err == RMPC_ERR_NONE) {
        int ok = positive(settings->torque_bound) && positive(settings->model_bound);
        for (int i = 0; i < NX; ++i) ok = ok && positive(settings->state_bound[i]) && positive(settings->deviation_bound[i]);
        if (!ok) err = RMPC_ERR_SETTINGS_INPUT_BOUNDS;
        else if (!(isfinite(settings->deadline_us) && settings->deadline_us >= RMPC_DEADLINE_MIN_US)
                 || (settings->deadline_clock != 0 && settings->deadline_clock != 1))
            err = RMPC_ERR_SETTINGS_DEADLINE;
    }
    if (err == RMPC_ERR_NONE && RMPC_SB && settings->controller != RMPC_LQ)
        for (int i = 0; i < NX; ++i)
            if (isnan(settings->x_min[i]) || isnan(settings->x_max[i]) || !(settings->x_min[i] < settings->x_max[i]))
                err = RMPC_ERR_SETTINGS_X_BOUNDS;
    if (err != RMPC_ERR_NONE) {
        if (error) *error = err;
        return RMPC_BAD_INPUT;
    }
    size_t bytes[RMPC_N_QP], total = 0;
    for (int q = 0; q < RMPC_N_QP; ++q) total += (bytes[q] = rmpc_qp[q].state_bytes());
    RMPC_CONTEXT* c = (RMPC_CONTEXT*)calloc(1, sizeof *c + total);
    if (!c) {
        if (error) *error = RMPC_ERR_OUT_OF_MEMORY;
        return RMPC_INTERNAL_ERROR;
    }
    pthread_mutex_lock(&qp_lock);
    int oom = 0;
    for (int q = 0; q < RMPC_N_QP && !oom; ++q)
        if (!qp_pristine[q]) { /* the first create: nothing has solved yet */
            qp_pristine[q] = (unsigned char*)malloc(bytes[q]);
            if (qp_pristine[q]) rmpc_qp[q].save(qp_pristine[q]);
            else oom = 1;
        }
    if (!oom) {
        unsigned char* at = (unsigned char*)(c + 1);
        for (int q = 0; q < RMPC_N_QP; ++q) {
            c->state[q] = at;
            memcpy(at, qp_pristine[q], bytes[q]);
            at += bytes[q];
        }
    }
    pthread_mutex_unlock(&qp_lock);
    if (oom) {
        free(c);
        if (error) *error = RMPC_ERR_OUT_OF_MEMORY;
        return RMPC_INTERNAL_ERROR;
    }
    c->s = *settings;
    for (int i = 0; i < NU * NU; ++i) c->R_ml[i] = settings->R[i] * settings->ml_factor;
    c->n = settings->controller == RMPC_LM ? 1 : (settings->controller == RMPC_LMT ? 2 : 0);
#if RMPC_QP_MPC >= 0
    if (settings->controller == RMPC_MPC) {
        for (int k = 0; k < RMPC_MPC_NNZ_P; ++k) {
            const int i = rmpc_mpc_P_i[k], j = rmpc_mpc_P_j[k];
            c->mpc_P[k] = rmpc_mpc_P_kind[k] == 0 ? 2.0 * settings->Q[i * NX + j]
                        : (rmpc_mpc_P_kind[k] == 1 ? 2.0 * settings->R[i * NU + j] : 0.0);
        }
        for (int k = 0; k < RMPC_MPC_NNZ_A; ++k) c->mpc_Ax[k] = rmpc_mpc_A_kind[k] == 0 ? 1.0 : 0.0;
    }
#endif
    *out = c;
    if (error) *error = RMPC_ERR_NONE;
    return RMPC_OK;
}

void RMPC_FN(destroy)(RMPC_CONTEXT* c) {
    if (!c) return;
    pthread_mutex_lock(&qp_lock);
    for (int q = 0; q < RMPC_N_QP; ++q)
        if (qp_owner[q] == c) qp_owner[q] = NULL;
    pthread_mutex_unlock(&qp_lock);
    free(c);
}

void RMPC_FN(reset)(RMPC_CONTEXT* c) {
    if (!c) return;
    c->has_tail = 0;
    c->has_warm = 0;
    c->has_plan = 0;
    memset(c->P_warm, 0, sizeof c->P_warm); /* as create left it: calloc'd */
    pthread_mutex_lock(&qp_lock);
    for (int q = 0; q < RMPC_N_QP; ++q) {
        memcpy(c->state[q], qp_pristine[q], rmpc_qp[q].state_bytes());
        if (qp_owner[q] == c) qp_owner[q] = NULL; /* its next use loads the pristine copy */
    }
    pthread_mutex_unlock(&qp_lock);
}

int RMPC_FN(tail)(const RMPC_CONTEXT* c, double* tail) {
    if (!c || !c->has_tail) return 0;
    if (tail) memcpy(tail, c->tail, sizeof c->tail);
    return 1;
}

int RMPC_FN(set_tail)(RMPC_CONTEXT* c, const double* tail) {
    if (!c) return RMPC_BAD_INPUT;
    if (!tail) {
        c->has_tail = 0;
        return RMPC_OK;
    }
    if (!all_finite(tail, NX)) return RMPC_BAD_INPUT;
    memcpy(c->tail, tail, sizeof c->tail);
    c->has_tail = 1;
    return RMPC_OK;
}

int RMPC_FN(warm_p)(const RMPC_CONTEXT* c, double* P) {
    if (!c || !c->has_warm) return 0;
    if (P) memcpy(P, c->P_warm, sizeof c->P_warm);
    return 1;
}

int RMPC_FN(set_warm_p)(RMPC_CONTEXT* c, const double* P) {
    if (!c) return RMPC_BAD_INPUT;
    if (!P) {
        c->has_warm = 0;
        memset(c->P_warm, 0, sizeof c->P_warm);
        return RMPC_OK;
    }
    if (!all_finite(P, NX * NX)) return RMPC_BAD_INPUT;
    memcpy(c->P_warm, P, sizeof c->P_warm);
    c->has_warm = 1;
    return RMPC_OK;
}

/* ------------------------------------------- the last good cycle's plan */
/* A cycle that succeeded (cycle.c: finish): its model, gains and split become
   the last good cycle's, what <prefix>_gains and <prefix>_plan read. Copies
   only (a few hundred bytes); the plan is rolled out when it is asked for. */
void RMPC_FN(keep_plan)(RMPC_CONTEXT* c, const rmpc_result* r) {
    memcpy(c->plan_A, c->A, sizeof c->plan_A);
    memcpy(c->plan_B, c->B, sizeof c->plan_B);
    memcpy(c->plan_K, c->K, sizeof c->plan_K);
    if (c->used_ml) memcpy(c->plan_K_ml, c->K_ml, sizeof c->plan_K_ml);
    memcpy(c->plan_w, c->w0, sizeof c->plan_w);
    memcpy(c->plan_z, c->z0, sizeof c->plan_z);
    c->plan_ml = c->used_ml;
    c->plan_qp = 0;
#if RMPC_QP_MPC >= 0
    if (c->s.controller == RMPC_MPC && r->status == RMPC_STATUS_OPTIMAL_CONSTRAINED) {
        memcpy(c->plan_qx, c->qx, sizeof c->plan_qx);
        c->plan_qp = 1;
    }
#else
    (void)r;
#endif
    c->has_plan = 1;
}

int RMPC_FN(gains)(const RMPC_CONTEXT* c, double* K_lq, double* K_ml) {
    if (!c || !c->has_plan) return 0;
    if (K_lq) memcpy(K_lq, c->plan_K, sizeof c->plan_K);
    if (!c->plan_ml) return 1;
    if (K_ml) memcpy(K_ml, c->plan_K_ml, sizeof c->plan_K_ml);
    return 2;
}

/* Phi = A - B K (NX x NX) of the kept model. */
static void closed_loop(const RMPC_CONTEXT* c, const double* K, double* Phi) {
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NX; ++j) {
            double s = 0.0;
            for (int k = 0; k < NU; ++k) s += c->plan_B[i * NU + k] * K[k * NX + j];
            Phi[i * NX + j] = c->plan_A[i * NX + j] - s;
        }
}

/* The two-mode rollout of the kept split, du_i = -K_LQ w_i - K_ML z_i, x_i =
   w_i + z_i, w_i+1 = Phi_LQ w_i, z_i+1 = Phi_ML z_i (z = 0 without K_ML); the
   MPC peer's solved QP point copied. On the caller's arrays and the stack. */
int RMPC_FN(plan)(const RMPC_CONTEXT* c, int32_t steps, double* du, double* x, double* w, double* z) {
    if (!c || steps < 1) return -1;
    if (!c->has_plan) return 0;
    if (c->s.controller == RMPC_MPC) {
#if RMPC_QP_MPC >= 0
        if (!c->plan_qp) return 0;
        if (steps > N) return -1;
        if (x) memcpy(x, c->plan_qx, sizeof(double) * NX * (steps + 1));
        if (du) memcpy(du, c->plan_qx + RMPC_MPC_NXV, sizeof(double) * NU * steps);
        return 1;
#else
        return 0;
#endif
    }
    if (w) memcpy(w, c->plan_w, sizeof c->plan_w);
    if (z) memcpy(z, c->plan_z, sizeof c->plan_z);
    double Phi[NX * NX], Phi_ml[NX * NX], wi[NX], zi[NX], next[NX];
    closed_loop(c, c->plan_K, Phi);
    if (c->plan_ml) closed_loop(c, c->plan_K_ml, Phi_ml);
    memcpy(wi, c->plan_w, sizeof wi);
    memcpy(zi, c->plan_z, sizeof zi);
    for (int i = 0; i <= steps; ++i) {
        if (x)
            for (int k = 0; k < NX; ++k) x[i * NX + k] = wi[k] + zi[k];
        if (i == steps) break;
        if (du)
            for (int j = 0; j < NU; ++j) {
                double s = 0.0;
                for (int k = 0; k < NX; ++k) s += c->plan_K[j * NX + k] * wi[k];
                if (c->plan_ml)
                    for (int k = 0; k < NX; ++k) s += c->plan_K_ml[j * NX + k] * zi[k];
                du[i * NU + j] = -s;
            }
        rmpc_matvec(Phi, wi, NX, NX, next);
        memcpy(wi, next, sizeof wi);
        if (c->plan_ml) {
            rmpc_matvec(Phi_ml, zi, NX, NX, next);
            memcpy(zi, next, sizeof zi);
        }
    }
    return 1;
}
