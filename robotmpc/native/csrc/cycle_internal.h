/* cycle_internal.h -- what the two halves of a generated control cycle share (robotmpc).
 *
 * robotmpc.native.cycle_codegen copies this header and csrc/context.c, csrc/cycle.c
 * into each cycle library (as <prefix>_cycle_internal.h, <prefix>_context.c,
 * <prefix>_cycle.c), pointing the include below at the library's generated
 * <prefix>_layout.h: the sizes, the layout, the generated functions' names and
 * the table of the embedded OSQP instances. The public API is <prefix>_cycle.h.
 *
 * context.c: a context's life (create, destroy, reset, the tail, the last
 *            good cycle's gains and plan) and the
 *            solver state contexts of one library share in turn.
 * cycle.c:   one cycle, step for step as the Python reference.
 * answer.c:  the QP's answer checked, re-solved once or recovered.
 * rollout.c: the rollout policy's ranking of the simplex's grid.
 * mpc.c:     the full-MPC peer's QP (the benchmark's reference).
 * Each .c file defines _POSIX_C_SOURCE before including this header.
 */
#ifndef RMPC_CYCLE_INTERNAL_H
#define RMPC_CYCLE_INTERNAL_H
#include <math.h>
#include <time.h>

#include "RMPC_LAYOUT_H"

#define NX RMPC_NX
#define NU RMPC_NU
#define N RMPC_N
#define ROWS RMPC_ROWS
#define NV2 (2 * NX) /* the split [w; z] */
/* Steps predicted: x_1 .. x_N need N + 1 with state bounds. */
#define NPRED (RMPC_SB ? N + 1 : N)
#define NBLOCKS ((NPRED + RMPC_BLOCK - 1) / RMPC_BLOCK)
#define PRED (NBLOCKS * RMPC_BLOCK)
#define RIDGE 1e-10
/* The phases the clock pays for (deadline_clock), indexing est_ns: K_LQ, the
   LQ plan's check, K_ML, the cost matrix, the rows. */
enum { RMPC_EST_GAIN = 0, RMPC_EST_CHECK, RMPC_EST_ML, RMPC_EST_COST, RMPC_EST_ROWS };
#define REFINE_EPS 1e-10

RMPC_CONTEXT {
    rmpc_settings s;
    double R_ml[NU * NU];
    int has_tail;
    double tail[NX];
    int has_warm;          /* P_warm holds the last cycle's P_LQ: the next LQ gain starts from it */
    double P_warm[NX * NX];
    /* work arrays, reused every cycle */
    double A[NX * NX], B[NX * NU];
    double K[NU * NX], P[NX * NX], res[2];
    double K_ml[NU * NX], P_ml[NX * NX], res_ml[2];
    double Pc[NV2 * NV2], res_c[4];
    double V[NV2 * 3];
    double DU[NU * PRED * 3], DX[NX * PRED * 3];
    /* the single-mode plans the columns are made of (cycle.c: column_plans):
       LQ of dx, ML of dx, LQ of t - dx, ML of dx - t */
    double du_lq[NU * PRED], dx_lq[NX * PRED], du_m[NU * PRED], dx_m[NX * PRED];
    double du_a[NU * PRED], dx_a[NX * PRED], du_b[NU * PRED], dx_b[NX * PRED];
    double lo_raw[ROWS], hi_raw[ROWS], lo[ROWS], hi[ROWS], G[ROWS * 2];
    double Gq[ROWS * 2], loq[ROWS], hiq[ROWS];
    unsigned char live[ROWS]; /* 1: the row can bind somewhere on the simplex */
    double H[4], f[2], J0;
    double qx[RMPC_MAX_NV], qy[RMPC_MAX_M], qd[4];
    int qi[4];
    /* the deadline (Python: _Interpolating._solve): this cycle's QP budget in
       budgeted iteration-nanoseconds, its start, and whether it cut a solve */
    int64_t budget_ns, t_cycle;
    int deadline_hit;
    /* deadline_clock (cycle.c: late): each phase's cost measured when it last
       ran, RMPC_EST_*; what the clock must still leave for it. A reset keeps
       them: they measure the machine, not the run. */
    int64_t est_ns[5];
    int qx_fresh; /* qx is the last solve call's finite point (Python: sol.theta is not None) */
    int n; /* interpolation parameters: 0 (LQ, MPC), 1 (LM), 2 (LMT) */
    double rollout_J[RMPC_GRID_MAX]; /* the rollout policy's cost per candidate */
    /* this cycle's split [w; z] of dx and whether it solved K_ML (cycle.c), and
       the last good cycle's model, gains and split, copied when a cycle
       succeeds (context.c: keep_plan, from cycle.c: finish) and read by
       <prefix>_gains and <prefix>_plan; has_plan 0 before the first cycle
       and after a reset */
    double w0[NX], z0[NX];
    int used_ml, has_plan, plan_ml, plan_qp;
    double plan_A[NX * NX], plan_B[NX * NU], plan_K[NU * NX], plan_K_ml[NU * NX], plan_w[NX], plan_z[NX];
#if RMPC_QP_MPC >= 0
    double plan_qx[RMPC_MPC_NV]; /* the MPC peer's last solved QP point: x_0 .. x_N, then du_0 .. du_N-1 */
#endif
    /* the full-MPC peer's QP data (RMPC_MPC): P with Q and R filled in at
       creation, A with its identity entries, the bounds */
    double mpc_P[RMPC_MPC_NNZ_P], mpc_Px[RMPC_MPC_NNZ_P], mpc_Ax[RMPC_MPC_NNZ_A];
    double mpc_l[RMPC_MPC_M], mpc_u[RMPC_MPC_M];
    unsigned char* state[RMPC_N_QP]; /* this context's copy of each QP instance's solver state */
};

/* Internal to the library (hidden), named with its prefix all the same. */
#define RMPC_HIDDEN __attribute__((visibility("hidden")))

static inline int rmpc_all_finite(const double* v, int n) {
    if (!v) return 0;
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static inline int64_t rmpc_now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000LL + t.tv_nsec;
}

/* y = M v, M (rows x cols) row-major */
static inline void rmpc_matvec(const double* M, const double* v, int rows, int cols, double* y) {
    for (int i = 0; i < rows; ++i) {
        double s = 0.0;
        for (int j = 0; j < cols; ++j) s += M[i * cols + j] * v[j];
        y[i] = s;
    }
}

/* v' M v, M (n x n) row-major */
static inline double rmpc_quad(const double* M, const double* v, int n) {
    double s = 0.0;
    for (int i = 0; i < n; ++i) {
        double t = 0.0;
        for (int j = 0; j < n; ++j) t += M[i * n + j] * v[j];
        s += v[i] * t;
    }
    return s;
}

/* answer.c: the horizon rows' largest violation and the cost at theta; one
 * solve of QP instance q (1 if it gave a finite point); the policy's choice
 * when no candidate is feasible; the checked answer of a solve. */
RMPC_HIDDEN double RMPC_FN(violation)(const RMPC_CONTEXT* c, const double* th);
RMPC_HIDDEN double RMPC_FN(cost)(const RMPC_CONTEXT* c, const double* th);
RMPC_HIDDEN int RMPC_FN(qp_solve)(RMPC_CONTEXT* c, int q, int* status);
RMPC_HIDDEN void RMPC_FN(infeasible)(RMPC_CONTEXT* c, int compact, double* th, rmpc_result* r);
RMPC_HIDDEN int RMPC_FN(accept)(RMPC_CONTEXT* c, int q, int compact, int finite, int status, double* th,
                                rmpc_result* r);
/* rollout.c: the rollout policy's choice (th: the candidate ranked best;
 * returns 0, th untouched, when none could be ranked). */
RMPC_HIDDEN int RMPC_FN(rollout)(RMPC_CONTEXT* c, double* th, rmpc_result* r);
/* gains.c: the stabilising DARE solution (cold, bounded doubling steps), the
 * LQ gain warm from the last P (the Newton steps taken, 0: go cold), the
 * two-mode cost matrix into c->Pc and c->res_c. */
RMPC_HIDDEN int RMPC_FN(riccati)(const double* A, const double* B, const double* Q, const double* R, double* K,
                                 double* P, double* res);
RMPC_HIDDEN int RMPC_FN(riccati_warm)(const double* A, const double* B, const double* Q, const double* R,
                                      const double* P_prev, double* K_out, double* P_out);
RMPC_HIDDEN int RMPC_FN(cost_matrix)(RMPC_CONTEXT* c);
/* cycle.c: the cycle once its inputs are checked (entry.c) and, from (x, u_prev), linearised. */
RMPC_HIDDEN int RMPC_FN(finish)(RMPC_CONTEXT* c, const double* dx, const double* U, const double* X, rmpc_result* r,
                                int64_t t0, int64_t t1);
/* mpc.c: the MPC peer's cycle once (A, B), K_LQ and P_LQ are in the context. */
RMPC_HIDDEN int RMPC_FN(finish_mpc)(RMPC_CONTEXT* c, const double* dx, const double* U, rmpc_result* r, int64_t t0,
                                    int64_t t1, int64_t t2);

/* context.c: the last good cycle's model, gains and split kept (on success). */
RMPC_HIDDEN void RMPC_FN(keep_plan)(RMPC_CONTEXT* c, const rmpc_result* r);
/* context.c: the QP instances' state (see there). Hold the lock around any
 * use of an instance; acquire makes the instance's globals this context's. */
RMPC_HIDDEN void RMPC_FN(qp_lock)(void);
RMPC_HIDDEN void RMPC_FN(qp_unlock)(void);
RMPC_HIDDEN void RMPC_FN(qp_acquire)(RMPC_CONTEXT* c, int q);
RMPC_HIDDEN void RMPC_FN(qp_restore_pristine)(RMPC_CONTEXT* c, int q);

#endif
