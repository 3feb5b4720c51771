"""The C API of a generated control cycle: its header text and struct layouts.

One description of the two structs a caller fills and reads
(`settings_fields`, `result_fields`) gives both the C header
``<prefix>_cycle.h`` (`public_header`) and the ctypes structures of
`robotmpc.control.cycle_c`, so the two cannot drift apart.
"""

from __future__ import annotations

COMMON_HEADER = r"""/* The C API of a generated robotmpc control cycle (robotmpc/native/cycle_codegen.py).
 *
 * Each cycle library libcycle_<hash>.so comes with <prefix>_cycle.h, which
 * declares that library's sizes, structs and functions (all symbols carry
 * the library's prefix, so libraries of different arms or layouts coexist in
 * one process). A library runs LQ, LM, LMT (and the full-MPC peer, for
 * comparisons) for one arm and one layout
 * (horizon, state bounds on or off, infeasibility policy, OSQP settings),
 * which its header states.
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
 *   allocated by <prefix>_create and freed by <prefix>_destroy; nothing is
 *   allocated inside <prefix>_cycle (work arrays live in the context).
 * - Thread safety: a context must not be used by two threads at once.
 *   Contexts of different libraries share nothing. Contexts of one library
 *   are independent (each keeps its own plan and its own copy of the QP
 *   solver's state) but take turns on OSQP's embedded workspace, which is a
 *   C global: the QP phase of a cycle holds a library-wide mutex, and a
 *   context whose turn follows another's first loads its own solver state
 *   (a copy of a few kB). One context per library costs neither.
 * - Every call returns an rmpc_code. Inputs are checked before anything is
 *   touched: finite, and inside the magnitude bounds the settings give
 *   (state_bound, deviation_bound, torque_bound, model_bound: robotmpc's
 *   input contract, robotmpc/model/contract.py, recommends 3 pi rad and 50 rad/s
 *   per state entry, twice that for deviations, 1e4 N m, 1e6). On
 *   RMPC_BAD_INPUT the result names the argument (result.bad_argument), the
 *   reason (result.bad_reason) and the first offending element
 *   (result.bad_index), and the context is unchanged and usable for the
 *   next call. The command in a result is valid only when the code is
 *   RMPC_OK or RMPC_RECOVERED; it has then been checked to be finite, and
 *   an (alpha, beta) inside the simplex whose predicted horizon rows were
 *   rechecked (result.max_violation).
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
    RMPC_ARG_X_NOMINAL = 7,
    RMPC_ARG_A = 8,          /* <prefix>_cycle_model */
    RMPC_ARG_B = 9,
    RMPC_ARG_TAIL = 10       /* <prefix>_set_tail */
} rmpc_arg;

typedef enum {
    RMPC_ERR_NONE = 0,
    RMPC_ERR_MODEL_NOT_FINITE = 1,      /* the linearisation overflowed: state far outside the model's range */
    RMPC_ERR_RICCATI_NOT_CONVERGED = 2, /* a doubling Riccati solve (LQ or ML) missed its tolerance */
    RMPC_ERR_COMMAND_NOT_FINITE = 3,    /* the computed command or its cost is not finite */
    RMPC_ERR_STEIN_NOT_CONVERGED = 4,   /* the cost matrix's Stein solves missed their tolerance */
    RMPC_ERR_PREDICTION_NOT_FINITE = 5, /* the horizon prediction overflowed */
    RMPC_ERR_SETTINGS_Q = 10,           /* Q not finite or not symmetric */
    RMPC_ERR_SETTINGS_R = 11,           /* R not finite, not symmetric, or a Cholesky pivot below half of
                                           max(1e-6, max R_ii / 1e8): not positive definite within the contract */
    RMPC_ERR_SETTINGS_U_MAX = 12,       /* u_max not finite and positive */
    RMPC_ERR_SETTINGS_CONTROLLER = 13,  /* not one of rmpc_controller */
    RMPC_ERR_SETTINGS_TOL = 14,         /* riccati_tol, simplex_tol or constraint_tol not finite and positive */
    RMPC_ERR_SETTINGS_ML_FACTOR = 15,   /* ml_factor not finite or below 1 */
    RMPC_ERR_SETTINGS_X_BOUNDS = 16,    /* x_min, x_max NaN or not x_min < x_max (with state bounds) */
    RMPC_ERR_SETTINGS_INPUT_BOUNDS = 17,/* state_bound, deviation_bound, torque_bound or model_bound not finite and positive */
    RMPC_ERR_SETTINGS_DEADLINE = 18,    /* deadline_us not finite or below 150 us, or deadline_clock not 0 or 1 */
    RMPC_ERR_OUT_OF_MEMORY = 20
} rmpc_error;

/* Why an argument was refused (result.bad_reason on RMPC_BAD_INPUT). */
typedef enum {
    RMPC_BAD_NONE = 0,          /* not refused; or a NULL context or result */
    RMPC_BAD_NOT_FINITE = 1,
    RMPC_BAD_OUT_OF_BOUNDS = 2,
    RMPC_BAD_MISSING = 3        /* NULL where the cycle reads it: u_nominal (LM, LMT), x_nominal (state bounds) */
} rmpc_bad_reason;

/* The controller a context runs. */
typedef enum { RMPC_LQ = 0, RMPC_LM = 1, RMPC_LMT = 2, RMPC_MPC = 3 /* the full-MPC peer (no state bounds) */
} rmpc_controller;

/* How the command was obtained (as robotmpc.control.ControlStatus). */
typedef enum {
    RMPC_STATUS_OPTIMAL_UNCONSTRAINED = 0,  /* the LQ plan meets every horizon row */
    RMPC_STATUS_OPTIMAL_CONSTRAINED = 1,    /* the QP's answer, checked */
    RMPC_STATUS_INFEASIBLE_RECOVERED = 2,   /* no (alpha, beta) meets the rows: the policy's choice */
    RMPC_STATUS_SOLVER_FAILED_RECOVERED = 3,/* the QP's answer failed its checks: the best certified candidate */
    RMPC_STATUS_DEADLINE_FALLBACK = 4,      /* settings.deadline_us cut or skipped a QP solve (or the rollout
                                               policy's ranking), or (deadline_clock) the clock left no time
                                               for a phase: the best checked command at hand; result.
                                               deadline_phase names the phase not paid for */
    RMPC_STATUS_ROLLOUT_RANKED = 5          /* the rollout policy, constrained scope: the LQ plan breaks a row and
                                               the candidate whose clipped rollout costs least was applied, no QP */
} rmpc_status;

/* How a cycle's LQ gain K_LQ and cost P_LQ were obtained (result.gains_path). */
typedef enum {
    RMPC_GAINS_NONE = 0, /* no gain: the call was refused, or the model failed */
    RMPC_GAINS_WARM = 1, /* Newton steps from the previous cycle's P, each gain checked to stabilise the model */
    RMPC_GAINS_COLD = 2, /* the doubling solve from scratch: the first cycle, after a reset, or a warm start refused */
    RMPC_GAINS_KEPT = 3  /* deadline_clock: no time for this cycle's gain; the last good cycle's K_LQ on this dx */
} rmpc_gains_path;

/* Phases of a cycle, indexing result.ns (as robotmpc.control.PHASES). */
enum { RMPC_PHASE_MODEL = 0, RMPC_PHASE_GAINS, RMPC_PHASE_COST_MATRIX, RMPC_PHASE_CONSTRAINTS, RMPC_PHASE_QP,
       RMPC_N_PHASES };

#define RMPC_SOLVER_NOT_RUN (-1)   /* result.solver_status / soft_status: no QP solved */
#define RMPC_SOLVER_ERROR (-2)     /* OSQP rejected the data (its instance is then reset to its initial state) */

#endif
"""


# The fields that are arrays (whatever their length).
ARRAYS = ("Q", "R", "u_max", "x_min", "x_max", "state_bound", "deviation_bound", "du", "u", "ns")


def settings_fields(nx: int, nu: int) -> list:
    """(name, C type, count, comment) of ``<prefix>_settings``, in order."""
    return [
        ("controller", "int32_t", 1, "rmpc_controller"),
        (
            "deadline_clock",
            "int32_t",
            1,
            "1: the cycle's clock also pays for every phase of LQ, LM and LMT: none starts that its last "
            "measured cost would take past deadline_us, the QP's caps are at most what is left, and no QP "
            "solve starts once the clock is past it (machine-dependent); "
            "0: the QP's iteration caps alone (deterministic)",
        ),
        ("Q", "double", nx * nx, "state weight, symmetric positive semidefinite (row-major)"),
        ("R", "double", nu * nu, "input weight, symmetric positive definite (row-major)"),
        ("u_max", "double", nu, "torque limits |u_i| <= u_max_i on the total torque [N m]"),
        ("x_min", "double", nx, "state bounds on the predicted states (layouts with state bounds; may be -inf)"),
        ("x_max", "double", nx, "... (may be +inf); x_min < x_max entrywise"),
        ("ml_factor", "double", 1, "the mean-level weight is R * ml_factor (>= 1; 1000 in the paper)"),
        ("riccati_tol", "double", 1, "largest accepted relative Riccati / Stein residual (1e-8 in robotmpc)"),
        ("simplex_tol", "double", 1, "how far outside the simplex a QP answer may be and still be projected (1e-6)"),
        ("constraint_tol", "double", 1, "accepted predicted violation of a horizon row [N m, rad, rad/s] (1e-6)"),
        ("state_bound", "double", nx, "|x_i|, |x_N,i| <= state_bound_i, else RMPC_BAD_INPUT (3 pi, 50, 3 pi, 50)"),
        ("deviation_bound", "double", nx, "|dx_i| <= deviation_bound_i (twice state_bound)"),
        ("torque_bound", "double", 1, "|u_prev|, |U_N| entries <= torque_bound [N m] (1e4)"),
        ("model_bound", "double", 1, "|A_ij|, |B_ij| <= model_bound in <prefix>_cycle_model (1e6)"),
        (
            "deadline_us",
            "double",
            1,
            "the cycle's budget [us] (>= 150; 1000 in robotmpc): QP solves are capped at "
            "the ADMM iterations it pays for, none starts past it",
        ),
    ]


def result_fields(nx: int, nu: int) -> list:
    """(name, C type, count, comment) of ``<prefix>_result``, in order."""
    return [
        ("du", "double", nu, "feedback torque deviation [N m]: the command is U_N,k + du"),
        (
            "u",
            "double",
            nu,
            "clip(U_N,k + du, -u_max, u_max) [N m], the torque the command implies (LQ: NaN when u_nominal is NULL)",
        ),
        ("alpha", "double", 1, "interpolation weights (LQ: 0, 0; LM: beta = 0)"),
        ("beta", "double", 1, ""),
        ("cost", "double", 1, "predicted cost of the chosen plan"),
        ("max_violation", "double", 1, "largest predicted horizon-row violation of it (LQ: NaN, not computed)"),
        ("status", "int32_t", 1, "rmpc_status"),
        ("error", "int32_t", 1, "rmpc_error (RMPC_ERR_NONE unless the code is RMPC_INTERNAL_ERROR)"),
        ("bad_argument", "int32_t", 1, "rmpc_arg on RMPC_BAD_INPUT, else RMPC_ARG_NONE"),
        ("solver_status", "int32_t", 1, "OSQP's status value of the QP, RMPC_SOLVER_NOT_RUN or RMPC_SOLVER_ERROR"),
        ("qp_iterations", "int32_t", 1, "OSQP's iterations of that solve"),
        ("soft_status", "int32_t", 1, "the soft policy's slack QP: OSQP's status or RMPC_SOLVER_NOT_RUN"),
        ("soft_kept_candidate", "int32_t", 1, "1 if the slack QP's point was not better than a pure candidate"),
        ("qp_instance", "int32_t", 1, "0: no QP, 1: the compact instance, 2: the full one"),
        ("live_rows", "int32_t", 1, "horizon rows that can bind somewhere on the simplex"),
        ("bad_reason", "int32_t", 1, "rmpc_bad_reason on RMPC_BAD_INPUT, else RMPC_BAD_NONE"),
        ("bad_index", "int32_t", 1, "the first offending element of bad_argument (row-major), else -1"),
        ("gains_path", "int32_t", 1, "rmpc_gains_path: how this cycle's LQ gain was obtained"),
        ("newton_steps", "int32_t", 1, "Newton steps of a warm gain (RMPC_GAINS_WARM), else 0"),
        (
            "rollout_ranked",
            "int32_t",
            1,
            "the rollout policy: candidates ranked (those the deadline paid for), or -1 if it did not run",
        ),
        ("rollout_kept_candidate", "int32_t", 1, "1 if the ranking gave no finite cost: the pure candidate was kept"),
        (
            "deadline_phase",
            "int32_t",
            1,
            "RMPC_PHASE_* of the phase the deadline did not pay for (status RMPC_STATUS_DEADLINE_FALLBACK), "
            "else RMPC_PHASE_MODEL (0: the model phase is never skipped)",
        ),
        ("ns", "int64_t", 5, "CLOCK_MONOTONIC nanoseconds per phase (RMPC_PHASE_*)"),
    ]


def _struct(name: str, fields) -> str:
    lines = ["typedef struct {"]
    for field, ctype, count, comment in fields:
        decl = f"    {ctype} {field}" + (f"[{count}]" if field in ARRAYS else "") + ";"
        lines.append(f"{decl:<34}" + (f"/* {comment} */" if comment else ""))
    lines.append(f"}} {name};")
    return "\n".join(lines)


LIBRARY_HEADER = r"""/* {prefix}_cycle.h -- the control cycle of one robotmpc library.
 *
 * Description hash {dhash_short}: an arm or a layout with other parameters
 * is another library with other symbols. The first part (conventions and
 * enums) is the same in every cycle library's header and guarded, so headers
 * of several libraries can be included together.
 */
{common}
#ifndef {guard}
#define {guard}

#ifdef __cplusplus
extern "C" {{
#endif

#define {PFX}_NX {nx}
#define {PFX}_NU {nu}
#define {PFX}_HORIZON {horizon}          /* N: rows of u_nominal and x_nominal */
#define {PFX}_STATE_BOUNDS {state_bounds}     /* 1: x_min <= x_i <= x_max on the predicted states, needs x_nominal */
#define {PFX}_POLICY_SOFT {soft}          /* 0: saturate (the paper's), 1: soft (slack QP) */
enum {{ {prefix}_nx = {nx}, {prefix}_nu = {nu}, {prefix}_horizon = {horizon} }};  /* the same, by the prefix */

/* Constant settings of a context, copied at creation. */
{settings}

/* One cycle's answer. */
{result}

typedef struct {prefix}_context {prefix}_context;

/* Allocate a context (the only allocations the library makes). On
 * RMPC_BAD_INPUT *out is NULL and *error (if not NULL) names the setting. */
int {prefix}_create(const {prefix}_settings* settings, {prefix}_context** out, int32_t* error);

/* Free a context (NULL is allowed). */
void {prefix}_destroy({prefix}_context* context);

/* Forget the previous plan and the QP solver's state: the context is then
 * exactly as <prefix>_create left it. */
void {prefix}_reset({prefix}_context* context);

/* One control cycle.
 *   dx        (NX)      x_k - x_N,k
 *   x         (NX)      the measured state x_k: the model is linearised at (x, u_prev)
 *   u_prev    (NU)      the torque applied over the last period, u_{{k-1}}
 *   u_nominal (N x NU)  U_N,k .. U_N,k+N-1 (LM, LMT; LQ: may be NULL)
 *   x_nominal (N x NX)  x_N,k+1 .. x_N,k+N (with state bounds; else may be NULL)
 *   An array given is checked whole, read or not (LQ reads u_nominal's
 *   first row only; x_nominal is read only with state bounds); a NULL one
 *   the cycle reads is refused (RMPC_BAD_MISSING).
 *   result              written on every return
 */
int {prefix}_cycle({prefix}_context* context, const double* dx, const double* x, const double* u_prev,
                   const double* u_nominal, const double* x_nominal, {prefix}_result* result);

/* The same cycle on a given discrete model x+ = A x + B u (A: NX x NX, B:
 * NX x NU, row-major) instead of the arm's linearisation. */
int {prefix}_cycle_model({prefix}_context* context, const double* dx, const double* A, const double* B,
                         const double* u_nominal, const double* x_nominal, {prefix}_result* result);

/* LMT's tail, the previous plan continued to now (NX): <prefix>_tail
 * writes it and returns 1, or returns 0 when there is none (first cycle,
 * after a reset, other controllers). <prefix>_set_tail replaces it (NULL:
 * none); returns RMPC_BAD_INPUT on NaN/inf. */
int {prefix}_tail(const {prefix}_context* context, double* tail);
int {prefix}_set_tail({prefix}_context* context, const double* tail);

/* The warm start of the LQ gain, the last cycle's cost-to-go P_LQ (NX x NX,
 * row-major): <prefix>_warm_p writes it and returns 1, or returns 0 when
 * there is none (before the first cycle, after a reset). <prefix>_set_warm_p
 * replaces it (NULL: none, so the next cycle solves cold); returns
 * RMPC_BAD_INPUT on NaN/inf. Any finite P is safe: a gain it gives is used
 * only once its Stein solve shows it stabilises the model. */
int {prefix}_warm_p(const {prefix}_context* context, double* P);
int {prefix}_set_warm_p({prefix}_context* context, const double* P);

/* What the last good cycle (RMPC_OK or RMPC_RECOVERED) computed; a refused or
 * failed cycle changes neither. Both return 0, writing nothing, when there
 * is none (before the first cycle, after a reset).
 * <prefix>_gains writes K_LQ (NU x NX, row-major; du = -K x) and returns 1,
 * or also K_ML (the mean-level gain, R * ml_factor) and returns 2 when that
 * cycle solved it (LM and LMT when the LQ plan broke a horizon row); either
 * pointer may be NULL.
 * <prefix>_plan writes the predicted plan of that cycle's chosen (alpha,
 * beta) over `steps` periods (1 <= steps; the MPC peer: steps <= N):
 *   du (steps x NU)      du_0 .. du_steps-1, du_i = -K_LQ w_i - K_ML z_i [N m]
 *   x  ((steps+1) x NX)  the state deviations dx_0 = dx .. dx_steps, w_i + z_i
 *   w, z (NX)            the split of dx (LQ, and a feasible LQ plan: w = dx,
 *                        z = 0), w_i = Phi_LQ^i w, z_i = Phi_ML^i z with
 *                        Phi = A - B K of that cycle's model
 * and returns 1. The MPC peer's plan is its QP's solution (w, z not written;
 * 0 when the QP was not solved and the command is the LQ recovery). Any
 * pointer may be NULL; -1 for steps out of range or a NULL context. Rolled
 * out on the caller's arrays when asked: a cycle only copies the model,
 * gains and split (no allocation anywhere). */
int {prefix}_gains(const {prefix}_context* context, double* K_lq, double* K_ml);
int {prefix}_plan(const {prefix}_context* context, int32_t steps, double* du, double* x, double* w, double* z);

#ifdef __cplusplus
}}
#endif

#endif
"""


def public_header(prefix: str, dhash: str, sizes: dict, layout: dict) -> str:
    nx, nu = sizes["nx"], sizes["nu"]
    return LIBRARY_HEADER.format(
        prefix=prefix,
        PFX=prefix.upper(),
        guard=f"{prefix.upper()}_CYCLE_H",
        nx=nx,
        nu=nu,
        horizon=layout["horizon"],
        state_bounds=1 if layout["state_bounds"] else 0,
        soft=1 if layout["policy"] == "soft" else 0,
        dhash_short=dhash[:12],
        common=COMMON_HEADER.strip(),
        settings=_struct(f"{prefix}_settings", settings_fields(nx, nu)),
        result=_struct(f"{prefix}_result", result_fields(nx, nu)),
    )
