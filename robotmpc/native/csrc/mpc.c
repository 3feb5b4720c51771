/* mpc.c -- the full-MPC peer's cycle after the gains (robotmpc).
 *
 * The comparison the benchmark needs: the same linearisation and Riccati
 * solve as the interpolating controllers (cycle.c), then the sparse MPC QP
 * (controllers/mpc.py SparseMPC) on OSQP's embedded C. How it is built into
 * each cycle library: cycle_internal.h.
 */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <string.h>
#include <time.h>

#include "RMPC_INTERNAL_H"

#define all_finite rmpc_all_finite

/* The full-MPC peer (Python: controllers/mpc.py MPC._finish): the sparse QP
   of this model on OSQP's embedded C, its first input clipped to the limits;
   if OSQP gives no solved, finite answer, the LQ command clipped. */
int RMPC_FN(finish_mpc)(RMPC_CONTEXT* c, const double* dx, const double* U, rmpc_result* r, int64_t t0, int64_t t1,
                      int64_t t2) {
#if RMPC_QP_MPC >= 0
    const int q = RMPC_QP_MPC;
    /* cost_matrix: P's terminal block, A's model entries */
    for (int k = 0; k < RMPC_MPC_NNZ_P; ++k)
        c->mpc_Px[k] = rmpc_mpc_P_kind[k] == 2 ? 2.0 * c->P[rmpc_mpc_P_i[k] * NX + rmpc_mpc_P_j[k]] : c->mpc_P[k];
    for (int k = 0; k < RMPC_MPC_NNZ_A; ++k) {
        const int kind = rmpc_mpc_A_kind[k], i = rmpc_mpc_A_i[k], j = rmpc_mpc_A_j[k];
        if (kind == 1) c->mpc_Ax[k] = -c->A[i * NX + j];
        else if (kind == 2) c->mpc_Ax[k] = -c->B[i * NU + j];
    }
    int64_t t3 = rmpc_now_ns();
    /* constraints: x_0 = dx, the input boxes */
    for (int i = 0; i < NX; ++i) c->mpc_l[i] = c->mpc_u[i] = dx[i];
    for (int k = 0; k < N; ++k)
        for (int j = 0; j < NU; ++j) {
            c->mpc_l[RMPC_MPC_NEQ + k * NU + j] = -c->s.u_max[j] - U[k * NU + j];
            c->mpc_u[RMPC_MPC_NEQ + k * NU + j] = c->s.u_max[j] - U[k * NU + j];
        }
    int64_t t4 = rmpc_now_ns();
    RMPC_FN(qp_lock)();
    RMPC_FN(qp_acquire)(c, q);
    int rc = rmpc_qp[q].update_solve(c->mpc_Px, c->mpc_Ax, NULL, c->mpc_l, c->mpc_u, c->qx, c->qy, c->qi, c->qd);
    if (rc) RMPC_FN(qp_restore_pristine)(c, q);
    RMPC_FN(qp_unlock)();
    r->solver_status = rc ? RMPC_SOLVER_ERROR : c->qi[0];
    r->qp_iterations = rc ? 0 : c->qi[1];
    const double* lo = c->mpc_l + RMPC_MPC_NEQ;
    const double* hi = c->mpc_u + RMPC_MPC_NEQ;
    int status;
    if (!rc && c->qi[0] == RMPC_OSQP_SOLVED && all_finite(c->qx, RMPC_MPC_NV)) {
        for (int j = 0; j < NU; ++j) r->du[j] = c->qx[RMPC_MPC_NXV + j];
        r->cost = c->qd[0];
        status = RMPC_STATUS_OPTIMAL_CONSTRAINED;
    } else {
        rmpc_matvec(c->K, dx, NU, NX, r->du);
        for (int j = 0; j < NU; ++j) r->du[j] = -r->du[j];
        r->cost = NAN;
        status = RMPC_STATUS_SOLVER_FAILED_RECOVERED;
    }
    for (int j = 0; j < NU; ++j) r->du[j] = r->du[j] < lo[j] ? lo[j] : (r->du[j] > hi[j] ? hi[j] : r->du[j]);
    if (!all_finite(r->du, NU)) {
        memset(r->du, 0, sizeof r->du);
        r->error = RMPC_ERR_COMMAND_NOT_FINITE;
        return RMPC_INTERNAL_ERROR;
    }
    r->status = status;
    r->max_violation = 0.0;
    int64_t t5 = rmpc_now_ns();
    r->ns[RMPC_PHASE_MODEL] = t1 - t0;
    r->ns[RMPC_PHASE_GAINS] = t2 - t1;
    r->ns[RMPC_PHASE_COST_MATRIX] = t3 - t2;
    r->ns[RMPC_PHASE_CONSTRAINTS] = t4 - t3;
    r->ns[RMPC_PHASE_QP] = t5 - t4;
    return status == RMPC_STATUS_OPTIMAL_CONSTRAINED ? RMPC_OK : RMPC_RECOVERED;
#else
    (void)c, (void)dx, (void)U, (void)t0, (void)t1, (void)t2;
    r->error = RMPC_ERR_SETTINGS_CONTROLLER; /* create refuses MPC in this layout */
    return RMPC_INTERNAL_ERROR;
#endif
}
