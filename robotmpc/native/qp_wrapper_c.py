"""The C text of the embedded-OSQP QP libraries: wrappers, input packing and polishing.

`robotmpc.native.qp_codegen` drives the generation (instances, OSQP's own codegen,
tracing the data layout, the AMD orderings, the build); this module writes
the C that goes around OSQP's embedded sources: the polish step OSQP's
embedded mode compiles out (redone on static buffers), each instance's entry
points and the packing of (H, f, G, lo, hi) into OSQP's arrays. Its text is
part of the QP libraries' description hash.
"""

from __future__ import annotations

from pathlib import Path

from ..problem.qp import RHO0

# Shared with robotmpc.native.qp_codegen (which imports them from here).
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


# OSQP's polish(), redone for embedded mode: C inlined into every wrapper.
_POLISH_C = (Path(__file__).resolve().parent / "csrc" / "qp_polish.c").read_text()

_INSTANCE_C = r"""
/* ================= instance {role}: n = {nv}, m = {m}, rows = {rows}{soft} ================= */
#define S_ (&{p}solver)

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
{polish}
  for (j = 0; j < {nv}; ++j) x[j] = S_->solution->x[j];
  if (y) for (j = 0; j < {m}; ++j) y[j] = S_->solution->y[j];
  istat[0] = (int)S_->info->status_val; istat[1] = (int)S_->info->iter;
  istat[2] = (int)S_->info->status_polish; istat[3] = (int)S_->info->rho_updates;
  dstat[0] = S_->info->obj_val; dstat[1] = S_->info->prim_res; dstat[2] = S_->info->dual_res;
  dstat[3] = S_->settings->rho;
  return 0;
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
/* The iteration cap of the next solves (>= 1; as SimplexQP.solve's max_iter). */
RMPC_API void {p}set_max_iter(int n) {{ S_->settings->max_iter = n; }}
#undef S_
"""

# The packed entry point of a SimplexQP instance (the MPC peer's has none: its
# caller fills OSQP's arrays itself, robotmpc/native/csrc/cycle.c).
_SOLVE_C = r"""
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
"""
_POLISH_CALL = (
    "  if (RMPC_POLISH && S_->info->status_val == OSQP_SOLVED) rmpc_polish(S_, {amd}_off, {amd}_perm, {amd}_kmax);"
)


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


def _wrapper_c(
    lib_prefix: str,
    instances,
    traces,
    dims,
    amd: dict,
    dhash: str,
    shash: str,
    polish: bool,
    library_symbols: bool = True,
) -> str:
    simplex = [inst for inst in instances if inst.role in traces]  # polished, packed; the others (MPC) are not
    max_n = max(dims[i.role]["nv"] for i in simplex)
    max_m = max(dims[i.role]["m"] for i in simplex)
    max_pnz = max(dims[i.role]["nnz_P"] for i in simplex)
    head = [
        "/* Generated by robotmpc.native.qp_codegen: flat entry points over OSQP's embedded solvers",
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
        *(
            [
                f'RMPC_API const char* {lib_prefix}_description_hash(void) {{ return "{dhash}"; }}',
                "/* The shapes the manifest gives Python for this library's buffers: an",
                "   edited manifest must not make the C write past them. */",
                f'RMPC_API const char* {lib_prefix}_spec_hash(void) {{ return "{shash}"; }}',
                "",
            ]
            if library_symbols
            else []
        ),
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
    for inst in simplex:
        key, orders = amd[inst.role]["key"], amd[inst.role]["orders"]
        if len(orders) > len(longest.get(key, ())):
            longest[key] = orders
    groups = {}
    for inst in simplex:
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
            parts.append(
                f"/* OSQP's AMD orderings of the reduced KKT matrix for k = 1 .. {len(orders)} active rows "
                f"(P pattern {list(key[0])}, {list(key[1])}) */\n"
                + f"#define {g}_kmax {len(orders)}\n"
                + _c_array("int", f"{g}_off", off)
                + "\n"
                + _c_array("int", f"{g}_perm", [v for order in orders for v in order])
            )
    for inst in instances:
        p = instance_prefix(lib_prefix, inst.role)
        d = dims[inst.role]
        packed = inst.role in traces
        polish = _POLISH_CALL.format(amd=groups[amd[inst.role]["key"]]) if packed else "  /* not polished */"
        parts.append(
            _INSTANCE_C.format(
                role=inst.role,
                p=p,
                n=inst.n,
                nv=d["nv"],
                m=d["m"],
                rows=inst.rows,
                nnz_P=d["nnz_P"],
                nnz_A=d["nnz_A"],
                soft=f", soft (penalty {inst.soft_penalty!r})" if inst.soft else "",
                polish=polish,
                rho0=RHO0.hex(),
                istat="{" + ", ".join(ISTAT) + "}",
                dstat="{" + ", ".join(DSTAT) + "}",
            )
        )
        if packed:
            arrays, loops = _packing_c(p, traces[inst.role])
            parts.append(arrays + "\n" + _SOLVE_C.format(p=p, n=inst.n, rows=inst.rows, packing=loops))
    return "\n".join(parts) + "\n"
