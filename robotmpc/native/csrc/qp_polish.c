/* qp_polish.c -- OSQP's polish step for its embedded mode (robotmpc).
 *
 * Not compiled on its own: robotmpc.native.qp_wrapper_c inlines this text into each
 * QP wrapper it writes, after the includes of OSQP's headers and the
 * RMPC_MAX_N / RMPC_MAX_M / RMPC_MAX_PNZ sizes of that wrapper's instances.
 */
/* ---- Polishing: OSQP 1.x polish() (src/polish.c), which embedded mode
   compiles out because it allocates, redone step by step on static buffers:
   the same active-set guess from the ADMM iterates, the same reduced KKT
   matrix [P + sigma I, Ared'; Ared, -sigma I] assembled as form_KKT() does,
   permuted as csc_symperm() does with the AMD ordering OSQP computes for it
   (tabulated per number of active rows at generation time, from OSQP
   itself), factored and solved by OSQP's own QDLDL, the same iterative
   refinement, projection, residuals and acceptance test, and on success the
   same write-back into the ADMM iterates. Works on OSQP's scaled data, as
   polish() does. Not re-entrant (one solve at a time per library). */
#define RMPC_MAX_NK (RMPC_MAX_N + RMPC_MAX_M)
#define RMPC_MAX_KNZ (RMPC_MAX_PNZ + RMPC_MAX_N + (RMPC_MAX_N + 1) * RMPC_MAX_M)
#define RMPC_MAX_LNZ (RMPC_MAX_NK * (RMPC_MAX_NK - 1) / 2 + 1)
static OSQPInt rmpc_flag[RMPC_MAX_M], rmpc_pos[RMPC_MAX_M];
static OSQPInt rmpc_Ared_p[RMPC_MAX_N + 1], rmpc_Ared_i[RMPC_MAX_N * RMPC_MAX_M];
static OSQPFloat rmpc_Ared_x[RMPC_MAX_N * RMPC_MAX_M];
static OSQPInt rmpc_Kp[RMPC_MAX_NK + 1], rmpc_Ki[RMPC_MAX_KNZ];
static OSQPFloat rmpc_Kx[RMPC_MAX_KNZ];
static OSQPInt rmpc_Cp[RMPC_MAX_NK + 1], rmpc_Ci[RMPC_MAX_KNZ];
static OSQPFloat rmpc_Cx[RMPC_MAX_KNZ];
static OSQPInt rmpc_perm[RMPC_MAX_NK], rmpc_pinv[RMPC_MAX_NK], rmpc_w[RMPC_MAX_NK];
static OSQPInt rmpc_Lp[RMPC_MAX_NK + 1], rmpc_Li[RMPC_MAX_LNZ];
static OSQPFloat rmpc_Lx[RMPC_MAX_LNZ];
static OSQPFloat rmpc_D[RMPC_MAX_NK], rmpc_Dinv[RMPC_MAX_NK], rmpc_fwork[RMPC_MAX_NK], rmpc_bp[RMPC_MAX_NK];
static OSQPInt rmpc_Lnz[RMPC_MAX_NK], rmpc_etree[RMPC_MAX_NK], rmpc_iwork[3 * RMPC_MAX_NK];
static QDLDL_bool rmpc_bwork[RMPC_MAX_NK];
static OSQPFloat rmpc_rhs_red[RMPC_MAX_NK], rmpc_sol[RMPC_MAX_NK], rmpc_rhs[RMPC_MAX_NK];
static OSQPFloat rmpc_pol_x[RMPC_MAX_N], rmpc_pol_z[RMPC_MAX_M], rmpc_pol_y[RMPC_MAX_M];

/* LDLSolve of qdldl_interface.c: b <- K^{-1} b through the permuted factor. */
static void rmpc_ldl_solve(OSQPInt N, OSQPFloat* b) {
  OSQPInt j;
  for (j = 0; j < N; j++) rmpc_bp[j] = b[rmpc_perm[j]];
  QDLDL_solve(N, rmpc_Lp, rmpc_Li, rmpc_Lx, rmpc_Dinv, rmpc_bp);
  for (j = 0; j < N; j++) b[rmpc_perm[j]] = rmpc_bp[j];
}

/* amd_perm[amd_off[k] ..] is OSQP's AMD ordering of the reduced KKT matrix
   with k active rows (k = 1 .. m). */
static OSQPInt rmpc_polish(OSQPSolver* solver, const int* amd_off, const int* amd_perm, OSQPInt amd_kmax) {
  OSQPWorkspace* work = solver->work;
  OSQPSettings* settings = solver->settings;
  OSQPInfo* info = solver->info;
  OSQPData* data = work->data;
  OSQPInt n = data->n, m = data->m, N, i, j, p, q, it, k = 0, polish_successful, sum_Lnz, factor_status;
  const OSQPFloat* z = work->z->values;
  const OSQPFloat* y = work->y->values;
  const OSQPFloat* l = data->l->values;
  const OSQPFloat* u = data->u->values;
  const OSQPCscMatrix* P = data->P->csc;
  const OSQPCscMatrix* A = data->A->csc;
  OSQPFloat sigma = settings->sigma, prim_res, dual_res;
  OSQPCscMatrix Ared_csc;
  OSQPMatrix Ared;
  OSQPVectorf pol_x, pol_z, pol_y, rhs, rhs1, rhs2, sol, sol1, sol2, b;

  /* form_Ared: lower-active (or equality) -1, upper-active +1, free 0. */
  for (j = 0; j < m; j++) {
    if ((z[j] - l[j] < -y[j]) || (l[j] == u[j])) rmpc_flag[j] = -1;
    else if (u[j] - z[j] < y[j]) rmpc_flag[j] = +1;
    else rmpc_flag[j] = 0;
    rmpc_pos[j] = rmpc_flag[j] ? k++ : -1;
  }
  if (k == 0) {
    info->status_polish = OSQP_POLISH_NO_ACTIVE_SET_FOUND;
    return 0;
  }
  if (k > amd_kmax || amd_off[k + 1] - amd_off[k] != n + k) {  /* cannot happen: tables cover k <= m */
    info->status_polish = OSQP_POLISH_LINSYS_ERROR;
    return 1;
  }
  /* csc_submatrix_byrows */
  q = 0;
  for (j = 0; j < n; j++) {
    rmpc_Ared_p[j] = q;
    for (p = A->p[j]; p < A->p[j + 1]; p++)
      if (rmpc_flag[A->i[p]]) { rmpc_Ared_i[q] = rmpc_pos[A->i[p]]; rmpc_Ared_x[q] = A->x[p]; q++; }
  }
  rmpc_Ared_p[n] = q;
  Ared_csc.m = k; Ared_csc.n = n; Ared_csc.p = rmpc_Ared_p; Ared_csc.i = rmpc_Ared_i; Ared_csc.x = rmpc_Ared_x;
  Ared_csc.nzmax = q; Ared_csc.nz = -1; Ared_csc.owned = 0;
  Ared.csc = &Ared_csc; Ared.symmetry = NONE;

  /* form_KKT(P, Ared, CSC, sigma, NULL, sigma): _kkt_assemble_csc, then the shifts. */
  N = n + k;
  for (j = 0; j <= N; j++) rmpc_Kp[j] = 0;
  for (j = 0; j < n; j++) {
    rmpc_Kp[j] += P->p[j + 1] - P->p[j];
    if ((P->p[j] == P->p[j + 1]) || (P->i[P->p[j + 1] - 1] != j)) rmpc_Kp[j]++;
  }
  for (p = 0; p < rmpc_Ared_p[n]; p++) rmpc_Kp[rmpc_Ared_i[p] + n]++;
  for (j = n; j < N; j++) rmpc_Kp[j]++;
  { OSQPInt cur = 0, cnt; for (j = 0; j <= N; j++) { cnt = rmpc_Kp[j]; rmpc_Kp[j] = cur; cur += cnt; } }
  for (j = 0; j < n; j++)
    for (p = P->p[j]; p < P->p[j + 1]; p++) { q = rmpc_Kp[j]++; rmpc_Ki[q] = P->i[p]; rmpc_Kx[q] = P->x[p]; }
  for (j = 0; j < n; j++)
    if ((P->p[j] == P->p[j + 1]) || (P->i[P->p[j + 1] - 1] != j)) {
      q = rmpc_Kp[j]; rmpc_Ki[q] = j; rmpc_Kx[q] = 0.0; rmpc_Kp[j]++;
    }
  for (j = 0; j < n; j++)
    for (p = rmpc_Ared_p[j]; p < rmpc_Ared_p[j + 1]; p++) {
      q = rmpc_Kp[rmpc_Ared_i[p] + n]++; rmpc_Ki[q] = j; rmpc_Kx[q] = rmpc_Ared_x[p];
    }
  for (j = 0; j < k; j++) { q = rmpc_Kp[j + n]; rmpc_Ki[q] = j + n; rmpc_Kx[q] = 0.0; rmpc_Kp[j + n]++; }
  for (j = N; j > 0; j--) rmpc_Kp[j] = rmpc_Kp[j - 1];
  rmpc_Kp[0] = 0;
  for (j = 0; j < n; j++) rmpc_Kx[rmpc_Kp[j + 1] - 1] += sigma;
  for (j = 0; j < k; j++) rmpc_Kx[rmpc_Kp[j + n + 1] - 1] -= sigma;

  /* permute_KKT: AMD ordering (tabulated), csc_pinv, csc_symperm. */
  for (j = 0; j < N; j++) rmpc_perm[j] = amd_perm[amd_off[k] + j];
  for (j = 0; j < N; j++) rmpc_pinv[rmpc_perm[j]] = j;
  for (j = 0; j < N; j++) rmpc_w[j] = 0;
  for (j = 0; j < N; j++)
    for (p = rmpc_Kp[j]; p < rmpc_Kp[j + 1]; p++) {
      i = rmpc_Ki[p];
      if (i > j) continue;
      rmpc_w[c_max(rmpc_pinv[i], rmpc_pinv[j])]++;
    }
  { /* csc_cumsum: column pointers, and w = where each column's fill starts */
    OSQPInt cur = 0;
    for (j = 0; j < N; j++) { rmpc_Cp[j] = cur; cur += rmpc_w[j]; rmpc_w[j] = rmpc_Cp[j]; }
    rmpc_Cp[N] = cur;
  }
  for (j = 0; j < N; j++)
    for (p = rmpc_Kp[j]; p < rmpc_Kp[j + 1]; p++) {
      OSQPInt i2, j2 = rmpc_pinv[j];
      i = rmpc_Ki[p];
      if (i > j) continue;
      i2 = rmpc_pinv[i];
      q = rmpc_w[c_max(i2, j2)]++;
      rmpc_Ci[q] = c_min(i2, j2);
      rmpc_Cx[q] = rmpc_Kx[p];
    }

  /* LDL_factor */
  sum_Lnz = QDLDL_etree(N, rmpc_Cp, rmpc_Ci, rmpc_iwork, rmpc_Lnz, rmpc_etree);
  if (sum_Lnz < 0 || sum_Lnz > RMPC_MAX_LNZ) {
    info->status_polish = OSQP_POLISH_LINSYS_ERROR;
    return 1;
  }
  factor_status = QDLDL_factor(N, rmpc_Cp, rmpc_Ci, rmpc_Cx, rmpc_Lp, rmpc_Li, rmpc_Lx, rmpc_D, rmpc_Dinv,
                               rmpc_Lnz, rmpc_etree, rmpc_bwork, rmpc_iwork, rmpc_fwork);
  if (factor_status < n) {
    info->status_polish = OSQP_POLISH_LINSYS_ERROR;
    return 1;
  }

  /* form_rhs_red, solve, iterative_refinement */
  for (j = 0; j < n; j++) rmpc_rhs_red[j] = -data->q->values[j];
  q = 0;
  for (j = 0; j < m; j++) {
    if (rmpc_flag[j] == -1) rmpc_rhs_red[n + q++] = l[j];
    else if (rmpc_flag[j] == 1) rmpc_rhs_red[n + q++] = u[j];
  }
  for (j = 0; j < N; j++) rmpc_sol[j] = rmpc_rhs_red[j];
  rmpc_ldl_solve(N, rmpc_sol);
  b.values = rmpc_rhs_red; b.length = N;
  rhs.values = rmpc_rhs; rhs.length = N;
  rhs1.values = rmpc_rhs; rhs1.length = n;
  rhs2.values = rmpc_rhs + n; rhs2.length = k;
  sol.values = rmpc_sol; sol.length = N;
  sol1.values = rmpc_sol; sol1.length = n;
  sol2.values = rmpc_sol + n; sol2.length = k;
  for (it = 0; it < settings->polish_refine_iter; it++) {
    OSQPVectorf_copy(&rhs, &b);
    OSQPMatrix_Axpy(data->P, &sol1, &rhs1, -1.0, 1.0);
    OSQPMatrix_Atxpy(&Ared, &sol2, &rhs1, -1.0, 1.0);
    OSQPMatrix_Axpy(&Ared, &sol1, &rhs2, -1.0, 1.0);
    rmpc_ldl_solve(N, rmpc_rhs);
    OSQPVectorf_plus(&sol, &sol, &rhs);
  }

  /* The polished (x, z, y); then z in C and y in the normal cone at z. */
  pol_x.values = rmpc_pol_x; pol_x.length = n;
  pol_z.values = rmpc_pol_z; pol_z.length = m;
  pol_y.values = rmpc_pol_y; pol_y.length = m;
  OSQPVectorf_copy(&pol_x, &sol1);
  OSQPMatrix_Axpy(data->A, &pol_x, &pol_z, 1.0, 0.0);
  q = 0;
  for (j = 0; j < m; j++) rmpc_pol_y[j] = rmpc_flag[j] ? rmpc_sol[n + q++] : 0.0;
  OSQPVectorf_plus(&pol_y, &pol_y, &pol_z);
  OSQPVectorf_ew_bound_vec(&pol_z, &pol_y, data->l, data->u);
  OSQPVectorf_minus(&pol_y, &pol_y, &pol_z);

  /* update_info(solver, 0, 1): residuals, objective and gap at the polished point. */
  OSQPMatrix_Axpy(data->A, &pol_x, work->Ax, 1.0, 0.0);
  OSQPVectorf_minus(work->z_prev, work->Ax, &pol_z);
  work->scaled_prim_res = OSQPVectorf_norm_inf(work->z_prev);
  if (settings->scaling && !settings->scaled_termination)
    prim_res = OSQPVectorf_scaled_norm_inf(work->scaling->Einv, work->z_prev);
  else
    prim_res = work->scaled_prim_res;
  OSQPVectorf_copy(work->x_prev, data->q);
  OSQPMatrix_Axpy(data->P, &pol_x, work->Px, 1.0, 0.0);
  OSQPVectorf_plus(work->x_prev, work->x_prev, work->Px);
  if (m) {
    OSQPMatrix_Atxpy(data->A, &pol_y, work->Aty, 1.0, 0.0);
    OSQPVectorf_plus(work->x_prev, work->x_prev, work->Aty);
  }
  work->scaled_dual_res = OSQPVectorf_norm_inf(work->x_prev);
  if (settings->scaling && !settings->scaled_termination)
    dual_res = work->scaling->cinv * OSQPVectorf_scaled_norm_inf(work->scaling->Dinv, work->x_prev);
  else
    dual_res = work->scaled_dual_res;
  {
    OSQPFloat obj_val, dual_obj_val, duality_gap;
    compute_obj_val_dual_gap(solver, &pol_x, &pol_y, &obj_val, &dual_obj_val, &duality_gap);
    info->rel_kkt_error = c_max(c_max(dual_res, prim_res), duality_gap);

    polish_successful = (prim_res < info->prim_res && dual_res < info->dual_res) ||
                        (prim_res < info->prim_res && info->dual_res < 1e-10) ||
                        (dual_res < info->dual_res && info->prim_res < 1e-10);
    if (polish_successful) {
      info->obj_val = obj_val;
      info->dual_obj_val = dual_obj_val;
      info->duality_gap = duality_gap;
      info->prim_res = prim_res;
      info->dual_res = dual_res;
      info->status_polish = OSQP_POLISH_SUCCESS;
      OSQPVectorf_copy(work->x, &pol_x);
      OSQPVectorf_copy(work->z, &pol_z);
      OSQPVectorf_copy(work->y, &pol_y);
      store_solution(solver, solver->solution);
    } else {
      info->status_polish = OSQP_POLISH_FAILED;
    }
  }
  return 0;
}
