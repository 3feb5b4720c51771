"""The C text of the embedded-OSQP QP libraries: wrappers, input packing and polishing.

`robotmpc.qp_codegen` drives the generation (instances, OSQP's own codegen,
tracing the data layout, the AMD orderings, the build); this module writes
the C that goes around OSQP's embedded sources: the polish step OSQP's
embedded mode compiles out (redone on static buffers), each instance's entry
points and the packing of (H, f, G, lo, hi) into OSQP's arrays. Its text is
part of the QP libraries' description hash.
"""

from __future__ import annotations

from .controllers.qp import RHO0

# Shared with robotmpc.qp_codegen (which imports them from here).
ISTAT = ("status_val", "iter", "status_polish", "rho_updates")
DSTAT = ("obj_val", "prim_res", "dual_res", "rho")
OSQP_INFTY = 1e30  # osqp.constant("OSQP_INFTY"); the Python interface clips l, u to it
_TARGETS = ("Px", "Ax", "q", "l", "u")


def instance_prefix(lib_prefix: str, role: str) -> str:
    return f"{lib_prefix}_{role}_"


def _c_double(v: float) -> str:
    """Exact C99 literal (hex float); bounds beyond OSQP_INFTY are clipped
    as the Python interface does."""
    v = float(v)
    if v >= OSQP_INFTY:
        return "OSQP_INFTY"
    if v <= -OSQP_INFTY:
        return "-OSQP_INFTY"
    if v == 0.0:
        return "0.0"
    return v.hex()


def _c_array(ctype: str, name: str, values, fmt=str, const=True) -> str:
    values = list(values)
    if not values:
        return f"/* {name}: empty */"
    body = ", ".join(fmt(v) for v in values)
    return f"static {'const ' if const else ''}{ctype} {name}[{len(values)}] = {{{body}}};"


_POLISH_C = r"""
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
"""

_INSTANCE_C = r"""
/* ================= instance {role}: n = {nv}, m = {m}, rows = {rows}{soft} ================= */
#define S_ (&{p}solver)
{arrays}

RMPC_API void {p}dims(int* out) {{
  out[0] = (int)S_->work->data->n; out[1] = (int)S_->work->data->m;
  out[2] = (int)S_->work->data->P->csc->p[S_->work->data->n];
  out[3] = (int)S_->work->data->A->csc->p[S_->work->data->n];
  out[4] = {n}; out[5] = {rows};
}}

/* Update the raw OSQP data (NULL keeps an array; l, u as OSQP takes them),
   solve, polish as the Python interface's OSQP does, and write x (n), y (m,
   may be NULL), istat = {istat}, dstat = {dstat}.
   Returns 0, or 10 + OSQP's error code of the vector update, 20 + that of the
   matrix update, 30 + that of the solve. */
RMPC_API int {p}update_solve(const double* Px, const double* Ax, const double* q, const double* l,
                             const double* u, double* x, double* y, int* istat, double* dstat) {{
  OSQPInt e, j;
  if (q || l || u) {{
    e = osqp_update_data_vec(S_, q, l, u);
    if (e) return 10 + (int)e;
  }}
  if (Px || Ax) {{
    e = osqp_update_data_mat(S_, Px, OSQP_NULL, {nnz_P}, Ax, OSQP_NULL, {nnz_A});
    if (e) return 20 + (int)e;
  }}
  e = osqp_solve(S_);
  if (e) return 30 + (int)e;
  if (RMPC_POLISH && S_->info->status_val == OSQP_SOLVED) rmpc_polish(S_, {amd}_off, {amd}_perm, {amd}_kmax);
  for (j = 0; j < {nv}; ++j) x[j] = S_->solution->x[j];
  if (y) for (j = 0; j < {m}; ++j) y[j] = S_->solution->y[j];
  istat[0] = (int)S_->info->status_val; istat[1] = (int)S_->info->iter;
  istat[2] = (int)S_->info->status_polish; istat[3] = (int)S_->info->rho_updates;
  dstat[0] = S_->info->obj_val; dstat[1] = S_->info->prim_res; dstat[2] = S_->info->dual_res;
  dstat[3] = S_->settings->rho;
  return 0;
}}

/* SimplexQP.solve(H, f, G, lo, hi): H (n x n), G (rows x n) C-order. Returns
   1 if H, f or G is not finite or lo, hi has a NaN (nothing changed then),
   else as {p}update_solve. */
RMPC_API int {p}solve(const double* H, const double* f, const double* G, const double* lo,
                      const double* hi, double* x, double* y, int* istat, double* dstat) {{
  int k;
  if (!rmpc_all_finite(H, {n} * {n}) || !rmpc_all_finite(f, {n}) || !rmpc_all_finite(G, {rows} * {n})
      || rmpc_any_nan(lo, {rows}) || rmpc_any_nan(hi, {rows})) return 1;
{packing}
  return {p}update_solve({p}Px, {p}Ax, {p}q, {p}l, {p}u, x, y, istat, dstat);
}}

/* SimplexQP.cold_start: zero warm start, rho back to RHO0. */
RMPC_API int {p}cold_start(void) {{
  static const OSQPFloat zx[{nv}] = {{0}};
  static const OSQPFloat zy[{m}] = {{0}};
  OSQPInt e = osqp_warm_start(S_, zx, zy);
  if (e) return (int)e;
  return (int)osqp_update_rho(S_, {rho0});
}}

RMPC_API int {p}warm_start(const double* x, const double* y) {{ return (int)osqp_warm_start(S_, x, y); }}
RMPC_API int {p}update_rho(double rho) {{ return (int)osqp_update_rho(S_, rho); }}

/* New eps_abs, eps_rel through osqp_update_settings (as SimplexQP.refine). */
RMPC_API int {p}set_eps(double eps_abs, double eps_rel) {{
  OSQPSettings s = *S_->settings;
  s.eps_abs = eps_abs;
  s.eps_rel = eps_rel;
  return (int)osqp_update_settings(S_, &s);
}}
RMPC_API void {p}get_eps(double* out) {{ out[0] = S_->settings->eps_abs; out[1] = S_->settings->eps_rel; }}
#undef S_
"""


def _packing_c(p: str, trace: dict) -> tuple[str, str]:
    """Static arrays (template values, copy tables) and the copy loops."""
    arrays, loops = [], []
    for t in _TARGETS:
        tr = trace[t]
        arrays.append(_c_array("OSQPFloat", f"{p}{t}", tr["template"], _c_double, const=False))
        by_source: dict[str, list[tuple[int, int]]] = {}
        for ti, s, si in tr["copies"]:
            by_source.setdefault(s, []).append((ti, si))
        for s, pairs in by_source.items():
            at = f"{p}{t}_at_{s}"
            src = f"{p}{t}_from_{s}"
            arrays.append(_c_array("int", at, [a for a, _ in pairs]))
            arrays.append(_c_array("int", src, [b for _, b in pairs]))
            value = f"{s}[{src}[k]]"
            if t in ("l", "u"):
                value = f"rmpc_clip({value})"
            loops.append(f"  for (k = 0; k < {len(pairs)}; ++k) {p}{t}[{at}[k]] = {value};")
    return "\n".join(arrays), "\n".join(loops)


def _wrapper_c(lib_prefix: str, instances, traces, dims, amd: dict, dhash: str, shash: str, polish: bool,
               library_symbols: bool = True) -> str:
    max_n = max(d["nv"] for d in dims.values())
    max_m = max(d["m"] for d in dims.values())
    max_pnz = max(d["nnz_P"] for d in dims.values())
    head = [
        "/* Generated by robotmpc.qp_codegen: flat entry points over OSQP's embedded solvers",
        "   (one workspace per SimplexQP instance of one controller layout). */",
        "#include <math.h>",
        '#include "osqp.h"',
        '#include "types.h"',
        '#include "algebra_impl.h"',
        '#include "algebra_vector.h"',
        '#include "algebra_matrix.h"',
        '#include "auxil.h"',
        '#include "glob_opts.h"',
        '#include "qdldl.h"',
        *[f'#include "{instance_prefix(lib_prefix, inst.role)}workspace.h"' for inst in instances],
        "",
        '#define RMPC_API __attribute__((visibility("default")))',
        f"#define RMPC_POLISH {1 if polish else 0}",
        f"#define RMPC_MAX_N {max_n}",
        f"#define RMPC_MAX_M {max_m}",
        f"#define RMPC_MAX_PNZ {max_pnz}",
        "",
        *([f'RMPC_API const char* {lib_prefix}_description_hash(void) {{ return "{dhash}"; }}',
           "/* The shapes the manifest gives Python for this library's buffers: an",
           "   edited manifest must not make the C write past them. */",
           f'RMPC_API const char* {lib_prefix}_spec_hash(void) {{ return "{shash}"; }}', ""]
          if library_symbols else []),
        "static int rmpc_all_finite(const double* v, int n) {",
        "  for (int i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;",
        "  return 1;",
        "}",
        "static int rmpc_any_nan(const double* v, int n) {",
        "  for (int i = 0; i < n; ++i) if (isnan(v[i])) return 1;",
        "  return 0;",
        "}",
        "/* As osqp's Python interface: l = max(l, -OSQP_INFTY), u = min(u, OSQP_INFTY). */",
        "static OSQPFloat rmpc_clip(double v) {",
        "  return v > OSQP_INFTY ? OSQP_INFTY : (v < -OSQP_INFTY ? -OSQP_INFTY : v);",
        "}",
    ]
    parts = ["\n".join(head), _POLISH_C]
    # One table per P pattern, long enough for the largest m that uses it
    # (the orderings for fewer rows do not depend on m).
    longest = {}
    for inst in instances:
        key, orders = amd[inst.role]["key"], amd[inst.role]["orders"]
        if len(orders) > len(longest.get(key, ())):
            longest[key] = orders
    groups = {}
    for inst in instances:
        key = amd[inst.role]["key"]
        if key not in groups:
            g = f"rmpc_amd{len(groups)}"
            groups[key] = g
            orders = longest[key]
            if len(orders) < dims[inst.role]["m"]:
                raise RuntimeError("AMD ordering table shorter than the instance's constraint count")
            off = [0, 0]
            for order in orders:
                off.append(off[-1] + len(order))
            parts.append(f"/* OSQP's AMD orderings of the reduced KKT matrix for k = 1 .. {len(orders)} active rows "
                         f"(P pattern {list(key[0])}, {list(key[1])}) */\n"
                         + f"#define {g}_kmax {len(orders)}\n"
                         + _c_array("int", f"{g}_off", off) + "\n"
                         + _c_array("int", f"{g}_perm", [v for order in orders for v in order]))
    for inst in instances:
        p = instance_prefix(lib_prefix, inst.role)
        d = dims[inst.role]
        arrays, loops = _packing_c(p, traces[inst.role])
        parts.append(_INSTANCE_C.format(
            role=inst.role, p=p, n=inst.n, nv=d["nv"], m=d["m"], rows=inst.rows, nnz_P=d["nnz_P"],
            nnz_A=d["nnz_A"], soft=f", soft (penalty {inst.soft_penalty!r})" if inst.soft else "",
            arrays=arrays, packing=loops, rho0=RHO0.hex(), amd=groups[amd[inst.role]["key"]],
            istat="{" + ", ".join(ISTAT) + "}",
            dstat="{" + ", ".join(DSTAT) + "}"))
    return "\n".join(parts) + "\n"
