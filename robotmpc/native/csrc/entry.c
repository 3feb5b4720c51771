/* entry.c -- the public entry points of a cycle library (robotmpc): every
 * input checked against the settings' bounds before anything is touched,
 * then the cycle (cycle.c), then the total torque the command implies.
 *
 * Python's side of the same checks: robotmpc/model/contract.py and
 * robotmpc/control/base.py (Controller.compute).
 */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <string.h>
#include <time.h>

#include "RMPC_INTERNAL_H"

/* ------------------------------------------------------------ the checks */
static int refuse(int32_t arg, int32_t reason, int32_t index, rmpc_result* r) {
    r->bad_argument = arg;
    r->bad_reason = reason;
    r->bad_index = index;
    return RMPC_BAD_INPUT;
}

/* v (n entries) finite and |v[i]| <= bound[i % nb]; else refused, naming arg. */
static int check(const double* v, int n, const double* bound, int nb, int32_t arg, rmpc_result* r) {
    for (int i = 0; i < n; ++i) {
        if (!isfinite(v[i])) return refuse(arg, RMPC_BAD_NOT_FINITE, i, r);
        if (fabs(v[i]) > bound[i % nb]) return refuse(arg, RMPC_BAD_OUT_OF_BOUNDS, i, r);
    }
    return RMPC_OK;
}

static void begin(rmpc_result* r) {
    memset(r, 0, sizeof *r);
    r->solver_status = RMPC_SOLVER_NOT_RUN;
    r->soft_status = RMPC_SOLVER_NOT_RUN;
    r->rollout_ranked = -1;
    r->max_violation = NAN;
    r->bad_index = -1;
}

/* The horizon window: each array given is checked whole, read or not (LQ
   reads only U's first row; X is read only with state bounds). NULL stands
   for "not given": allowed where the cycle does not read it, refused where
   it does (LM and LMT need U, state bounds need X). */
static int check_window(const RMPC_CONTEXT* c, const double* U, const double* X, rmpc_result* r) {
    const int lq = c->s.controller == RMPC_LQ;
    int code = RMPC_OK;
    if (U) code = check(U, N * NU, &c->s.torque_bound, 1, RMPC_ARG_U_NOMINAL, r);
    else if (!lq) code = refuse(RMPC_ARG_U_NOMINAL, RMPC_BAD_MISSING, -1, r);
    if (code) return code;
    if (X) return check(X, N * NX, c->s.state_bound, NX, RMPC_ARG_X_NOMINAL, r);
    if (RMPC_SB && !lq) return refuse(RMPC_ARG_X_NOMINAL, RMPC_BAD_MISSING, -1, r);
    return RMPC_OK;
}

/* The total torque the command implies, clip(U_N,k + du) (result.u), on a
   valid command; NaN when U is not given (check_window checked it if given). */
static int with_command(const RMPC_CONTEXT* c, const double* U, int code, rmpc_result* r) {
    if (code != RMPC_OK && code != RMPC_RECOVERED) return code;
    for (int j = 0; j < NU; ++j) {
        const double v = U ? U[j] + r->du[j] : NAN, m = c->s.u_max[j];
        r->u[j] = v < -m ? -m : (v > m ? m : v);
    }
    return code;
}

/* The checks every cycle starts with (result, context, dx); the result cleared. */
static int start(const RMPC_CONTEXT* c, const double* dx, rmpc_result* r) {
    if (!r) return RMPC_BAD_INPUT;
    begin(r);
    if (!c) return refuse(RMPC_ARG_CONTEXT, RMPC_BAD_NONE, -1, r);
    return check(dx, NX, c->s.deviation_bound, NX, RMPC_ARG_DX, r);
}

int RMPC_FN(cycle)(RMPC_CONTEXT* c, const double* dx, const double* x, const double* u_prev, const double* U,
                   const double* X, rmpc_result* r) {
    int64_t t0 = rmpc_now_ns();
    /* Every input checked before anything is touched. */
    int code = start(c, dx, r);
    if (!code) code = check(x, NX, c->s.state_bound, NX, RMPC_ARG_X, r);
    if (!code) code = check(u_prev, NU, &c->s.torque_bound, 1, RMPC_ARG_U_PREV, r);
    if (!code) code = check_window(c, U, X, r);
    if (code) return code;
    /* model: (A, B) at (x_k, u_{k-1}) */
    if (rmpc_linearize(x, u_prev, c->A, c->B)) {
        r->error = RMPC_ERR_MODEL_NOT_FINITE;
        return RMPC_INTERNAL_ERROR;
    }
    return with_command(c, U, RMPC_FN(finish)(c, dx, U, X, r, t0, rmpc_now_ns()), r);
}

int RMPC_FN(cycle_model)(RMPC_CONTEXT* c, const double* dx, const double* A, const double* B, const double* U,
                         const double* X, rmpc_result* r) {
    int64_t t0 = rmpc_now_ns();
    int code = start(c, dx, r);
    if (!code) code = check(A, NX * NX, &c->s.model_bound, 1, RMPC_ARG_A, r);
    if (!code) code = check(B, NX * NU, &c->s.model_bound, 1, RMPC_ARG_B, r);
    if (!code) code = check_window(c, U, X, r);
    if (code) return code;
    memcpy(c->A, A, sizeof c->A);
    memcpy(c->B, B, sizeof c->B);
    return with_command(c, U, RMPC_FN(finish)(c, dx, U, X, r, t0, rmpc_now_ns()), r);
}
