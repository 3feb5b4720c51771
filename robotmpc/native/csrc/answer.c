/* answer.c -- the (alpha, beta) QP's answer checked, re-solved once or recovered (robotmpc).
 *
 * Python: controllers/interpolation.py _Interpolating._accept, _infeasible,
 * _project. How it is built into each cycle library: cycle_internal.h.
 */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <string.h>

#include "RMPC_INTERNAL_H"

#define all_finite rmpc_all_finite

/* Largest predicted violation of the horizon rows at theta. */
double RMPC_FN(violation)(const RMPC_CONTEXT* c, const double* th) {
    double v = 0.0;
    const int n = c->n;
    for (int r = 0; r < ROWS; ++r) {
        double g = 0.0;
        for (int i = 0; i < n; ++i) g += c->G[r * n + i] * th[i];
        if (c->lo[r] - g > v) v = c->lo[r] - g;
        if (g - c->hi[r] > v) v = g - c->hi[r];
    }
    return v;
}

double RMPC_FN(cost)(const RMPC_CONTEXT* c, const double* th) {
    const int n = c->n;
    double lin = 0.0, q = 0.0;
    for (int i = 0; i < n; ++i) lin += c->f[i] * th[i];
    for (int i = 0; i < n; ++i) {
        double t = 0.0;
        for (int j = 0; j < n; ++j) t += c->H[i * n + j] * th[j];
        q += th[i] * t;
    }
    return c->J0 + lin + 0.5 * q;
}

/* The nearest simplex point if t is within tol of the simplex (else 0). */
static int project(const double* t, int n, double tol, double* p) {
    double lo = t[0], hi = t[0], total = 0.0;
    for (int i = 0; i < n; ++i) {
        if (t[i] < lo) lo = t[i];
        if (t[i] > hi) hi = t[i];
        total += t[i];
    }
    if (lo < -tol || hi > 1.0 + tol || total > 1.0 + tol) return 0;
    total = 0.0;
    for (int i = 0; i < n; ++i) {
        p[i] = t[i] < 0.0 ? 0.0 : (t[i] > 1.0 ? 1.0 : t[i]);
        total += p[i];
    }
    if (total > 1.0)
        for (int i = 0; i < n; ++i) p[i] /= total;
    return 1;
}

/* The cheapest point of the segment from the feasible v towards p that keeps
   every row inside its bounds (Python: toward in _Interpolating._finish). */
static void toward(const RMPC_CONTEXT* c, const double* v, const double* p, double* out) {
    const int n = c->n;
    double d[2] = {0.0, 0.0}, s = 1.0;
    for (int i = 0; i < n; ++i) d[i] = p[i] - v[i];
    for (int r = 0; r < ROWS; ++r) {
        double gv = 0.0, gd = 0.0;
        for (int i = 0; i < n; ++i) {
            gv += c->G[r * n + i] * v[i];
            gd += c->G[r * n + i] * d[i];
        }
        if (gd > 0) {
            const double b = (c->hi[r] - gv) / gd;
            if (b < s) s = b;
        } else if (gd < 0) {
            const double b = (c->lo[r] - gv) / gd;
            if (b < s) s = b;
        }
    }
    if (s < 0.0) s = 0.0;
    double slope = 0.0, curv = 0.0;
    for (int i = 0; i < n; ++i) {
        double hv = 0.0, hd = 0.0;
        for (int j = 0; j < n; ++j) {
            hv += c->H[i * n + j] * v[j];
            hd += c->H[i * n + j] * d[j];
        }
        slope += (c->f[i] + hv) * d[i];
        curv += d[i] * hd;
    }
    double t = s;
    if (curv > 0) {
        t = -slope / curv;
        t = t < 0.0 ? 0.0 : (t > s ? s : t);
    }
    out[0] = v[0] + t * d[0];
    out[1] = v[1] + t * d[1];
}

/* Pure candidate k: LQ, ML (LM); LQ, tail, ML (LMT). */
static void vertex(int k, double* th) {
    th[0] = th[1] = 0.0;
    if (k > 0) th[k - 1] = 1.0;
}

/* Solve instance q on the packed rows; 1 if x is a finite point. */
/* The deadline (Python: _Interpolating._solve): the iteration cap the
   cycle's budget still pays for, or 0 when no solve may start (fewer than
   RMPC_MIN_ITER left, or, with deadline_clock, the cycle's clock past
   deadline_us). */
static int deadline_cap(RMPC_CONTEXT* c, int q) {
    const int64_t cap = c->budget_ns / rmpc_qp[q].iter_ns;
    if (cap < RMPC_MIN_ITER
        || (c->s.deadline_clock && (double)(rmpc_now_ns() - c->t_cycle) > c->s.deadline_us * 1e3)) {
        c->deadline_hit = 1;
        c->qi[0] = RMPC_OSQP_TIME_LIMIT_REACHED;
        c->qi[1] = 0;
        return 0;
    }
    return cap < RMPC_MAX_ITER ? (int)cap : RMPC_MAX_ITER;
}

/* What a solve of instance q capped at cap spent, and whether the cap cut it. */
static void deadline_spent(RMPC_CONTEXT* c, int q, int cap) {
    const int st = c->qi[0];
    c->budget_ns -= (int64_t)c->qi[1] * rmpc_qp[q].iter_ns;
    if (cap < RMPC_MAX_ITER && c->qi[1] >= cap && st != RMPC_OSQP_SOLVED && st != RMPC_OSQP_PRIMAL_INFEASIBLE
        && st != RMPC_OSQP_DUAL_INFEASIBLE)
        c->deadline_hit = 1;
}

int RMPC_FN(qp_solve)(RMPC_CONTEXT* c, int q, int* status) {
    const int cap = deadline_cap(c, q);
    c->qx_fresh = 0;
    if (!cap) {
        *status = RMPC_OSQP_TIME_LIMIT_REACHED;
        return 0;
    }
    RMPC_FN(qp_acquire)(c, q);
    rmpc_qp[q].set_max_iter(cap);
    int rc = rmpc_qp[q].solve(c->H, c->f, c->Gq, c->loq, c->hiq, c->qx, c->qy, c->qi, c->qd);
    if (rc) {
        RMPC_FN(qp_restore_pristine)(c, q);
        *status = RMPC_SOLVER_ERROR;
        return 0;
    }
    deadline_spent(c, q, cap);
    *status = c->qi[0];
    return c->qx_fresh = all_finite(c->qx, rmpc_qp[q].nv);
}

/* The first of the k candidates whose cost is within RMPC_TIE_REL of the least
   (Python: cheapest in interpolation.py; a tie goes to the earlier candidate,
   so both backends choose the same point of a mirrored pair). */
static int cheapest(const double* J, int k) {
    double bar = J[0];
    for (int i = 1; i < k; ++i)
        if (J[i] < bar) bar = J[i];
    bar += RMPC_TIE_REL * fabs(bar);
    int i = 0;
    while (J[i] > bar) ++i;
    return i;
}

/* The policy's choice when no candidate is feasible (Python: _infeasible). */
void RMPC_FN(infeasible)(RMPC_CONTEXT* c, int compact, double* th, rmpc_result* r) {
    const int n = c->n;
    double best[2] = {0.0, 0.0}, viol[3] = {0.0, 0.0, 0.0}, J[3] = {0.0, 0.0, 0.0}, cand[2], least = 0.0;
    int idx[3] = {0, 0, 0}, k = 0;
    /* the least-violating pure candidate, violations within RMPC_TIE_VIOL tied */
    for (int i = 0; i <= n; ++i) {
        vertex(i, cand);
        viol[i] = RMPC_FN(violation)(c, cand);
        if (i == 0 || viol[i] < least) least = viol[i];
    }
    least += RMPC_TIE_VIOL;
    for (int i = 0; i <= n; ++i) {
        if (viol[i] > least) continue;
        vertex(i, cand);
        J[k] = RMPC_FN(cost)(c, cand);
        idx[k++] = i;
    }
    vertex(idx[cheapest(J, k)], best);
    th[0] = best[0];
    th[1] = best[1];
#if RMPC_ROLLOUT
    /* the candidate whose clipped rollout costs least; this vertex if none could be ranked */
    (void)RMPC_FN(rollout)(c, th, r);
    (void)compact;
    return;
#endif
    if (!RMPC_SOFT) return;
    int q = rmpc_qp_index[n][compact ? 2 : 3];
    int status;
    /* From a defined point (zero, OSQP's first rho), not from the last soft
       solve, which may be any earlier cycle: a cut solve depends on this
       cycle's data alone (Python: soft.cold_start() in _infeasible). */
    RMPC_FN(qp_acquire)(c, q);
    if (rmpc_qp[q].cold_start()) RMPC_FN(qp_restore_pristine)(c, q);
    int finite = RMPC_FN(qp_solve)(c, q, &status);
    r->soft_status = status;
    double p[2] = {0.0, 0.0};
    if (finite && status != RMPC_SOLVER_ERROR && project(c->qx, n, c->s.simplex_tol, p)
        && RMPC_FN(violation)(c, p) < RMPC_FN(violation)(c, best) - RMPC_TIE_VIOL) {
        th[0] = p[0];
        th[1] = p[1];
        r->soft_kept_candidate = 0;
    } else {
        r->soft_kept_candidate = 1;
    }
}

/* Check OSQP's answer, re-solve tighter once, or recover (Python: _accept). */
int RMPC_FN(accept)(RMPC_CONTEXT* c, int q, int compact, int finite, int status, double* th, rmpc_result* r) {
    const int n = c->n;
    const double tol = c->s.constraint_tol;
    double p[2] = {0.0, 0.0};
    int have = finite && project(c->qx, n, c->s.simplex_tol, p);
    if (status == RMPC_OSQP_SOLVED && have && RMPC_FN(violation)(c, p) <= tol) {
        th[0] = p[0];
        th[1] = p[1];
        return RMPC_STATUS_OPTIMAL_CONSTRAINED;
    }
    if (status == RMPC_OSQP_SOLVED || status == RMPC_OSQP_SOLVED_INACCURATE) {
        /* Polishing failed and plain ADMM accuracy misses the checks: one
           tighter, warm-started solve of the same data. */
        const int cap = deadline_cap(c, q);
        int rc = 0;
        c->qx_fresh = 0;
        if (cap) {
            rmpc_qp[q].set_max_iter(cap);
            rmpc_qp[q].set_eps(REFINE_EPS, REFINE_EPS);
            rc = rmpc_qp[q].update_solve(NULL, NULL, NULL, NULL, NULL, c->qx, c->qy, c->qi, c->qd);
            rmpc_qp[q].set_eps(RMPC_EPS_ABS, RMPC_EPS_REL);
        }
        if (!cap) {
            status = RMPC_OSQP_TIME_LIMIT_REACHED;
            have = 0;
        } else if (rc) {
            RMPC_FN(qp_restore_pristine)(c, q);
            status = RMPC_SOLVER_ERROR;
            have = 0;
        } else {
            deadline_spent(c, q, cap);
            status = c->qi[0];
            c->qx_fresh = all_finite(c->qx, rmpc_qp[q].nv);
            have = c->qx_fresh && project(c->qx, n, c->s.simplex_tol, p);
        }
        if (status == RMPC_OSQP_SOLVED && have && RMPC_FN(violation)(c, p) <= tol) {
            th[0] = p[0];
            th[1] = p[1];
            return RMPC_STATUS_OPTIMAL_CONSTRAINED;
        }
    }
    /* The feasible candidates we can certify, in Python's order: the pure
       ones, OSQP's point, then the segments from each feasible pure one. */
    int found = 0, ok[4] = {0, 0, 0, 0}; /* ok[k]: candidate k (the vertices, then OSQP's point) is feasible */
    double kept[7][2] = {{0.0, 0.0}}, J[7] = {0.0}, cand[2];
    for (int k = 0; k <= n + (have ? 1 : 0); ++k) {
        if (k <= n) vertex(k, cand);
        else {
            cand[0] = p[0];
            cand[1] = p[1];
        }
        if ((ok[k] = RMPC_FN(violation)(c, cand) <= tol)) {
            J[found] = RMPC_FN(cost)(c, cand);
            kept[found][0] = cand[0];
            kept[found++][1] = cand[1];
        }
    }
    if (found && c->qx_fresh && !(have && ok[n + 1])) {
        /* OSQP's last iterate is not feasible but points towards the optimum:
           the best feasible point on the way there from each feasible vertex
           (Python: toward in _Interpolating._finish). */
        double pc[2] = {0.0, 0.0}, q[2], total = 0.0;
        for (int i = 0; i < n; ++i) {
            pc[i] = c->qx[i] < 0.0 ? 0.0 : (c->qx[i] > 1.0 ? 1.0 : c->qx[i]);
            total += pc[i];
        }
        if (total > 1.0)
            for (int i = 0; i < n; ++i) pc[i] /= total;
        for (int k = 0; k <= n; ++k) {
            if (!ok[k]) continue;
            vertex(k, cand);
            toward(c, cand, pc, q);
            if (RMPC_FN(violation)(c, q) <= tol) {
                J[found] = RMPC_FN(cost)(c, q);
                kept[found][0] = q[0];
                kept[found++][1] = q[1];
            }
        }
    }
    if (found) {
        const int i = cheapest(J, found);
        th[0] = kept[i][0];
        th[1] = kept[i][1];
    }
    if (found) return RMPC_STATUS_SOLVER_FAILED_RECOVERED;
    int claimed = status == RMPC_OSQP_PRIMAL_INFEASIBLE || status == RMPC_OSQP_PRIMAL_INFEASIBLE_INACCURATE;
    RMPC_FN(infeasible)(c, compact, th, r);
    return claimed ? RMPC_STATUS_INFEASIBLE_RECOVERED : RMPC_STATUS_SOLVER_FAILED_RECOVERED;
}
