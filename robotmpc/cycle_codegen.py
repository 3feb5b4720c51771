"""Generate one whole control cycle as C: the controller module a real-time loop links.

describe -> the arm's ``linearize`` and the controllers' ``riccati`` as CasADi
functions (the same descriptions as the arm and linalg libraries), plus the
cycle written here as C text with the sizes of the description substituted;
generate + build -> `robotmpc.codegen.generate_library` emits and compiles them
into ONE shared object, ``libcycle_<hash>.so``, guarded by the manifest like
every generated library; load -> `robotmpc.controllers.cycle_c`.

The C API is documented in the emitted header ``<prefix>_cycle.h``: the
conventions and enums every cycle library shares, then this library's
sizes, structs and functions. A C or C++ loop includes it and links the
shared object; no Python.

Status of this module (issue 10, step 1): the cycle of **LQ** runs in C
(linearise at (x_k, u_{k-1}), K_LQ by the generated doubling Riccati solver,
``du = -K_LQ dx``, every input and output checked). LM and LMT (the horizon
rows, the vertex pre-check and the (alpha, beta) QP on OSQP's embedded C)
are the next step; until then their contexts are refused at creation with
``RMPC_BAD_INPUT`` / ``RMPC_ARG_SETTINGS``.
"""

from __future__ import annotations

from pathlib import Path

from .params import ArmParams

# Largest accepted convergence indicator of the doubling Riccati solver (as
# `robotmpc.controllers.linalg.CycleLinearAlgebra.CONVERGED`).
CONVERGED = 1e-12

COMMON_HEADER = r"""/* The C API of a generated robotmpc control cycle (robotmpc/cycle_codegen.py).
 *
 * Each cycle library libcycle_<hash>.so comes with <prefix>_cycle.h, which
 * declares that library's sizes, structs and functions (all symbols carry
 * the library's prefix, so libraries of different arms or layouts coexist in
 * one process).
 *
 * Conventions, once for the whole API
 * - Units: angles [rad], rates [rad/s], torques [N m], times [ns].
 * - State x = [q1, dq1, q2, dq2] (NX entries), input u = [u1, u2] (NU);
 *   deviations from the plan: dx = x - x_N, du = u - U_N.
 * - Arrays are double and ROW-MAJOR (C order): an r x c matrix M is
 *   M[i * c + j]; the nominal window U_N (N x NU) holds torque j of step
 *   k + i at U[i * NU + j].
 * - Ownership: the caller owns every array it passes. The library reads
 *   inputs during a call only and keeps no pointer to them. A context is
 *   allocated once by <prefix>_create and freed by <prefix>_destroy; nothing
 *   is allocated inside <prefix>_cycle (work arrays live in the context and
 *   on the stack).
 * - Thread safety: a context must not be used by two threads at once.
 *   Distinct contexts, of one library or several, share nothing and may run
 *   concurrently. There is no global state.
 * - Every call returns an rmpc_code. Inputs are checked (NaN/inf) before
 *   anything is touched: on RMPC_BAD_INPUT the result names the argument
 *   (result.bad_argument) and the context is unchanged and usable for the
 *   next call. The command in a result is valid only when the code is
 *   RMPC_OK or RMPC_RECOVERED.
 */
#ifndef ROBOTMPC_CYCLE_H
#define ROBOTMPC_CYCLE_H

#include <stdint.h>

typedef enum {
    RMPC_OK = 0,             /* the command is the controller's optimum */
    RMPC_BAD_INPUT = 1,      /* an argument is NaN/inf or invalid: see bad_argument; nothing changed */
    RMPC_RECOVERED = 2,      /* a valid, checked command, obtained by a documented recovery (status says which) */
    RMPC_INTERNAL_ERROR = 3  /* no valid command: see error; the context stays usable */
} rmpc_code;

typedef enum {
    RMPC_ARG_NONE = 0,
    RMPC_ARG_CONTEXT = 1,    /* a NULL context or result pointer */
    RMPC_ARG_SETTINGS = 2,   /* <prefix>_create: the settings (see rmpc_error for the field) */
    RMPC_ARG_DX = 3,
    RMPC_ARG_X = 4,
    RMPC_ARG_U_PREV = 5,
    RMPC_ARG_U_NOMINAL = 6,
    RMPC_ARG_X_NOMINAL = 7
} rmpc_arg;

typedef enum {
    RMPC_ERR_NONE = 0,
    RMPC_ERR_MODEL_NOT_FINITE = 1,      /* the linearisation overflowed: state far outside the model's range */
    RMPC_ERR_RICCATI_NOT_CONVERGED = 2, /* the doubling Riccati solver did not converge to its tolerance */
    RMPC_ERR_COMMAND_NOT_FINITE = 3,    /* the computed command is not finite */
    RMPC_ERR_SETTINGS_Q = 10,           /* Q not finite or not symmetric */
    RMPC_ERR_SETTINGS_R = 11,           /* R not finite, not symmetric or not positive definite */
    RMPC_ERR_SETTINGS_U_MAX = 12,       /* u_max not finite and positive */
    RMPC_ERR_SETTINGS_CONTROLLER = 13,  /* a controller this library does not run (yet) */
    RMPC_ERR_SETTINGS_TOL = 14,         /* riccati_tol not finite and positive */
    RMPC_ERR_OUT_OF_MEMORY = 20
} rmpc_error;

/* The controller a context runs. */
typedef enum { RMPC_LQ = 0, RMPC_LM = 1, RMPC_LMT = 2 } rmpc_controller;

/* How the command was obtained (as robotmpc.controllers.ControlStatus). */
typedef enum {
    RMPC_STATUS_OPTIMAL_UNCONSTRAINED = 0,
    RMPC_STATUS_OPTIMAL_CONSTRAINED = 1,
    RMPC_STATUS_INFEASIBLE_RECOVERED = 2,
    RMPC_STATUS_SOLVER_FAILED_RECOVERED = 3
} rmpc_status;

/* Phases of a cycle, indexing result.ns (as robotmpc.controllers.PHASES). */
enum { RMPC_PHASE_MODEL = 0, RMPC_PHASE_GAINS, RMPC_PHASE_COST_MATRIX, RMPC_PHASE_CONSTRAINTS, RMPC_PHASE_QP,
       RMPC_N_PHASES };

#define RMPC_SOLVER_NOT_RUN (-1)

#endif
"""

LIBRARY_HEADER = r"""/* {prefix}_cycle.h -- the control cycle of one robotmpc library.
 *
 * Description hash {dhash_short}: an arm with other parameters is another
 * library with other symbols. The first part (conventions and enums) is the
 * same in every cycle library's header and guarded, so headers of several
 * libraries can be included together.
 */
{common}
#ifndef {guard}
#define {guard}

#define {PFX}_NX {nx}
#define {PFX}_NU {nu}
enum {{ {prefix}_nx = {nx}, {prefix}_nu = {nu} }};  /* the same sizes, named by the lower-case prefix */

/* Constant settings of a context, copied at creation. */
typedef struct {{
    int32_t controller;          /* rmpc_controller */
    double Q[{nx} * {nx}];           /* state weight, symmetric positive semidefinite (row-major) */
    double R[{nu} * {nu}];           /* input weight, symmetric positive definite (row-major) */
    double u_max[{nu}];            /* torque limits |u_i| <= u_max_i [N m] */
    double riccati_tol;          /* largest accepted relative Riccati residual (1e-8 in robotmpc) */
}} {prefix}_settings;

/* One cycle's answer. */
typedef struct {{
    double du[{nu}];               /* feedback torque deviation [N m]: the command is U_N,k + du */
    double alpha, beta;          /* interpolation weights (LQ: 0, 0) */
    int32_t status;              /* rmpc_status */
    int32_t error;               /* rmpc_error (RMPC_ERR_NONE unless the code says otherwise) */
    int32_t bad_argument;        /* rmpc_arg on RMPC_BAD_INPUT, else RMPC_ARG_NONE */
    int32_t solver_status;       /* OSQP's status value, or RMPC_SOLVER_NOT_RUN */
    int32_t qp_iterations;
    int32_t reserved;
    double cost;                 /* predicted cost of the chosen plan */
    double max_violation;        /* largest predicted horizon violation (LQ: NaN, not computed) */
    int64_t ns[RMPC_N_PHASES];   /* CLOCK_MONOTONIC nanoseconds per phase */
}} {prefix}_result;

typedef struct {prefix}_context {prefix}_context;

/* Allocate a context (the only allocation the library makes). On
 * RMPC_BAD_INPUT *out is NULL and *error (if not NULL) names the setting. */
int {prefix}_create(const {prefix}_settings* settings, {prefix}_context** out, int32_t* error);

/* Free a context (NULL is allowed). */
void {prefix}_destroy({prefix}_context* context);

/* Forget the previous plan and warm starts (before a new run). */
void {prefix}_reset({prefix}_context* context);

/* One control cycle.
 *   dx        (NX)      x_k - x_N,k
 *   x         (NX)      the measured state x_k: the model is linearised at (x, u_prev)
 *   u_prev    (NU)      the torque applied over the last period, u_{{k-1}}
 *   u_nominal (N x NU)  U_N,k .. U_N,k+N-1 (LM, LMT; LQ: may be NULL)
 *   x_nominal (N x NX)  x_N,k+1 .. x_N,k+N (with state bounds; else may be NULL)
 *   result              written on every return
 */
int {prefix}_cycle({prefix}_context* context, const double* dx, const double* x, const double* u_prev,
                   const double* u_nominal, const double* x_nominal, {prefix}_result* result);

#endif
"""

CYCLE_C = r"""/* {prefix}_cycle.c -- one control cycle in C (written by robotmpc/cycle_codegen.py). */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "{prefix}_cycle.h"

#define NX {nx}
#define NU {nu}

/* The generated CasADi functions' flat entry points ({prefix}_api.c): they
 * check their inputs and outputs for NaN/inf and return 1 / 2 if not. */
int {prefix}_linearize_flat(const double* x, const double* u, double* A, double* B);
int {prefix}_riccati_flat(const double* A, const double* B, const double* Q, const double* R, double* K, double* P,
                          double* residual);

struct {prefix}_context {{
    {prefix}_settings s;
    /* work arrays, reused every cycle */
    double A[NX * NX], B[NX * NU], K[NU * NX], P[NX * NX], residual[2];
}};

static int64_t now_ns(void) {{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000LL + t.tv_nsec;
}}

static int all_finite(const double* v, int n) {{
    if (!v) return 0;
    for (int i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
    return 1;
}}

static int symmetric(const double* M, int n) {{
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < i; ++j)
            if (fabs(M[i * n + j] - M[j * n + i]) > 1e-12 * (fabs(M[i * n + j]) + fabs(M[j * n + i]) + 1e-300))
                return 0;
    return 1;
}}

/* Positive definite by Cholesky (n small). */
static int positive_definite(const double* M, int n) {{
    double L[NU * NU > NX * NX ? NU * NU : NX * NX];
    for (int i = 0; i < n; ++i)
        for (int j = 0; j <= i; ++j) {{
            double s = M[i * n + j];
            for (int k = 0; k < j; ++k) s -= L[i * n + k] * L[j * n + k];
            if (i == j) {{
                if (!(s > 0.0)) return 0;
                L[i * n + i] = sqrt(s);
            }} else {{
                L[i * n + j] = s / L[j * n + j];
            }}
        }}
    return 1;
}}

int {prefix}_create(const {prefix}_settings* settings, {prefix}_context** out, int32_t* error) {{
    int32_t err = RMPC_ERR_NONE;
    if (!out) return RMPC_BAD_INPUT;
    *out = NULL;
    if (!settings) err = RMPC_ERR_SETTINGS_CONTROLLER;
    else if (settings->controller != RMPC_LQ) err = RMPC_ERR_SETTINGS_CONTROLLER;
    else if (!all_finite(settings->Q, NX * NX) || !symmetric(settings->Q, NX)) err = RMPC_ERR_SETTINGS_Q;
    else if (!all_finite(settings->R, NU * NU) || !symmetric(settings->R, NU) || !positive_definite(settings->R, NU))
        err = RMPC_ERR_SETTINGS_R;
    else if (!all_finite(settings->u_max, NU)) err = RMPC_ERR_SETTINGS_U_MAX;
    else if (!(isfinite(settings->riccati_tol) && settings->riccati_tol > 0.0)) err = RMPC_ERR_SETTINGS_TOL;
    if (err == RMPC_ERR_NONE)
        for (int i = 0; i < NU; ++i) if (!(settings->u_max[i] > 0.0)) err = RMPC_ERR_SETTINGS_U_MAX;
    if (err != RMPC_ERR_NONE) {{
        if (error) *error = err;
        return RMPC_BAD_INPUT;
    }}
    {prefix}_context* c = ({prefix}_context*)calloc(1, sizeof *c);
    if (!c) {{
        if (error) *error = RMPC_ERR_OUT_OF_MEMORY;
        return RMPC_INTERNAL_ERROR;
    }}
    c->s = *settings;
    *out = c;
    if (error) *error = RMPC_ERR_NONE;
    return RMPC_OK;
}}

void {prefix}_destroy({prefix}_context* context) {{ free(context); }}

void {prefix}_reset({prefix}_context* context) {{
    (void)context; /* LQ keeps no plan between cycles */
}}

static int bad(int32_t arg, {prefix}_result* r) {{
    r->bad_argument = arg;
    return RMPC_BAD_INPUT;
}}

int {prefix}_cycle({prefix}_context* c, const double* dx, const double* x, const double* u_prev,
                   const double* u_nominal, const double* x_nominal, {prefix}_result* r) {{
    (void)u_nominal;
    (void)x_nominal;
    if (!r) return RMPC_BAD_INPUT;
    memset(r, 0, sizeof *r);
    r->solver_status = RMPC_SOLVER_NOT_RUN;
    r->max_violation = NAN;
    if (!c) return bad(RMPC_ARG_CONTEXT, r);
    int64_t t0 = now_ns();
    /* Every input checked before anything is touched. */
    if (!all_finite(dx, NX)) return bad(RMPC_ARG_DX, r);
    if (!all_finite(x, NX)) return bad(RMPC_ARG_X, r);
    if (!all_finite(u_prev, NU)) return bad(RMPC_ARG_U_PREV, r);
    /* model: (A, B) at (x_k, u_{{k-1}}) */
    if ({prefix}_linearize_flat(x, u_prev, c->A, c->B)) {{
        r->error = RMPC_ERR_MODEL_NOT_FINITE;
        return RMPC_INTERNAL_ERROR;
    }}
    int64_t t1 = now_ns();
    /* gains: K_LQ, P_LQ */
    if ({prefix}_riccati_flat(c->A, c->B, c->s.Q, c->s.R, c->K, c->P, c->residual)
        || !(c->residual[0] <= c->s.riccati_tol) || !(c->residual[1] <= {converged})) {{
        r->error = RMPC_ERR_RICCATI_NOT_CONVERGED;
        r->ns[RMPC_PHASE_MODEL] = t1 - t0;
        return RMPC_INTERNAL_ERROR;
    }}
    /* du = -K_LQ dx; cost = dx' P dx */
    double cost = 0.0;
    for (int i = 0; i < NU; ++i) {{
        double s = 0.0;
        for (int j = 0; j < NX; ++j) s += c->K[i * NX + j] * dx[j];
        r->du[i] = -s;
    }}
    for (int i = 0; i < NX; ++i) {{
        double s = 0.0;
        for (int j = 0; j < NX; ++j) s += c->P[i * NX + j] * dx[j];
        cost += dx[i] * s;
    }}
    if (!all_finite(r->du, NU) || !isfinite(cost)) {{
        r->error = RMPC_ERR_COMMAND_NOT_FINITE;
        r->du[0] = r->du[1] = 0.0;
        return RMPC_INTERNAL_ERROR;
    }}
    int64_t t2 = now_ns();
    r->cost = cost;
    r->status = RMPC_STATUS_OPTIMAL_UNCONSTRAINED;
    r->ns[RMPC_PHASE_MODEL] = t1 - t0;
    r->ns[RMPC_PHASE_GAINS] = t2 - t1;
    return RMPC_OK;
}}
"""


def cycle_parameters(params: ArmParams) -> dict:
    """What a cycle library is specialised on: the arm and the layout."""
    return {"arm": params.to_dict(), "controllers": ["lq"], "converged": CONVERGED}


def cycle_prefix(params: ArmParams) -> str:
    from .manifest import description_hash

    return "cycle_" + description_hash("cycle", cycle_parameters(params))[:12]


def cycle_sources(prefix: str, dhash: str, nx: int = 4, nu: int = 2) -> dict[str, str]:
    """The C text of the cycle: this library's header and source."""
    fmt = {"prefix": prefix, "PFX": prefix.upper(), "guard": f"{prefix.upper()}_CYCLE_H", "nx": nx, "nu": nu,
           "dhash_short": dhash[:12], "converged": repr(CONVERGED), "common": COMMON_HEADER.strip()}
    return {f"{prefix}_cycle.h": LIBRARY_HEADER.format(**fmt), f"{prefix}_cycle.c": CYCLE_C.format(**fmt)}


def build_cycle(params: ArmParams | None = None, directory: Path | None = None, cc: str = "gcc") -> dict:
    """Describe, generate and build the control-cycle library for ``params``."""
    from . import linalg_symbolic
    from .codegen import generate_library
    from .manifest import description_hash
    from .symbolic import build_functions

    params = params or ArmParams()
    prefix = cycle_prefix(params)
    parameters = cycle_parameters(params)
    arm_fns = build_functions(params, prefix)
    la_fns = linalg_symbolic.build_functions(prefix)
    functions = {"linearize": arm_fns["linearize"], "riccati": la_fns["riccati"]}
    nx = int(functions["linearize"].sparsity_in(0).numel())
    nu = int(functions["linearize"].sparsity_in(1).numel())
    dhash = description_hash("cycle", parameters)
    return generate_library(prefix, "cycle", parameters, functions, directory, cc,
                            extra={"sizes": {"nx": nx, "nu": nu}},
                            extra_sources=cycle_sources(prefix, dhash, nx, nu))
