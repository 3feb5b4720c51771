"""The layout header of a control-cycle library: the ``<prefix>_layout.h`` text csrc/ is compiled with.

`layout_header` writes the ``#define`` lines of one layout (sizes, the
policy's switches, OSQP's settings and statuses, the solvers' constants,
the rollout grids), the prototypes of the CasADi functions and of the
embedded OSQP instances, the QP instance table and the full-MPC peer's QP
layout. Only text: describing, generating and building the library is
`robotmpc.native.cycle_codegen`, which calls it.
"""

from __future__ import annotations

import osqp

from ..model.contract import R_CONDITION_MAX, WEIGHT_MIN
from ..problem.config import DEADLINE_MIN_US, ControllerConfig
from ..problem.layout import (
    DEADLINE_RESERVE_NS,
    QP_ROW_SLOTS,
    ROLLOUT_SETUP,
    TIE_REL,
    TIE_VIOL,
    rollout_candidate_ns,
    rollout_grid,
)
from ..problem.qp import MIN_ITER, iteration_ns
from ..problem.settings import InfeasibilityPolicy, RolloutScope

# Largest accepted convergence indicator of the doubling solvers (as
# `robotmpc.control.linalg.CycleLinearAlgebra.CONVERGED`).
CONVERGED = 1e-12
# OSQP's statuses the cycle compares (by name, from the installed osqp).
_STATUSES = (
    "OSQP_SOLVED",
    "OSQP_SOLVED_INACCURATE",
    "OSQP_PRIMAL_INFEASIBLE",
    "OSQP_PRIMAL_INFEASIBLE_INACCURATE",
    "OSQP_DUAL_INFEASIBLE",
    "OSQP_TIME_LIMIT_REACHED",
)
CONTROLLERS = ("lq", "lm", "lmt", "mpc")


def layout_header(prefix: str, lay: dict, c: ControllerConfig, sizes: dict, roles, specs: dict) -> str:
    """The internal header csrc/cycle.c is compiled with: sizes, names and
    the QP instance table (``c``: a config of the layout ``lay``)."""
    N = lay["horizon"]
    rows = sizes["nu"] * N + (sizes["nx"] * N if lay["state_bounds"] else 0)
    st = {name: int(getattr(osqp.SolverStatus, name)) for name in _STATUSES}
    lines = [
        f"/* {prefix}_layout.h -- the layout csrc/cycle.c is compiled for (robotmpc.native.cycle_layout_header). */",
        f"#ifndef {prefix.upper()}_LAYOUT_H",
        f"#define {prefix.upper()}_LAYOUT_H",
        "#include <stddef.h>",
        f'#include "{prefix}_cycle.h"',
        "",
        f"#define RMPC_FN(name) {prefix}_##name",
        f"#define RMPC_CONTEXT struct {prefix}_context",
        f"typedef {prefix}_settings rmpc_settings;",
        f"typedef {prefix}_result rmpc_result;",
        f"#define RMPC_NX {sizes['nx']}",
        f"#define RMPC_NU {sizes['nu']}",
        f"#define RMPC_N {N}",
        f"#define RMPC_ROWS {rows}",
        f"#define RMPC_SLOTS {min(QP_ROW_SLOTS, rows)}",
        f"#define RMPC_SB {1 if lay['state_bounds'] else 0}",
        f"#define RMPC_SOFT {1 if c.policy is InfeasibilityPolicy.SOFT else 0}",
        f"#define RMPC_ROLLOUT {1 if c.policy is InfeasibilityPolicy.ROLLOUT else 0}",
        f"#define RMPC_ROLLOUT_RANKED {1 if c.rollout_scope is RolloutScope.CONSTRAINED else 0}",
        f"#define RMPC_ROLLOUT_NS {rollout_candidate_ns(sizes['nx'], sizes['nu'], N)}",
        f"#define RMPC_ROLLOUT_SETUP {ROLLOUT_SETUP}",
        f"#define RMPC_BLOCK {sizes['block']}",
        f"#define RMPC_CONVERGED {CONVERGED!r}",
        f"#define RMPC_DOUBLING_STEPS {sizes['doubling_steps']}",
        f"#define RMPC_STEIN_EXIT {sizes['stein_exit']!r}",
        f"#define RMPC_NEWTON_STEPS {sizes['newton_steps']}",
        f"#define RMPC_GAIN_TOL {sizes['gain_tol']!r}",
        f"#define RMPC_DIRECT_STEIN {1 if sizes['direct_stein'] else 0}",
        f"#define RMPC_LYAPUNOV_MARGIN {sizes['lyapunov_margin']!r}",
        f"#define RMPC_EPS_ABS {c.osqp.eps_abs!r}",
        f"#define RMPC_EPS_REL {c.osqp.eps_rel!r}",
        f"#define RMPC_MAX_ITER {c.osqp.max_iter}",
        f"#define RMPC_MIN_ITER {MIN_ITER}",
        f"#define RMPC_DEADLINE_RESERVE_NS {DEADLINE_RESERVE_NS}",
        f"#define RMPC_DEADLINE_MIN_US {DEADLINE_MIN_US!r}",
        f"#define RMPC_WEIGHT_MIN {WEIGHT_MIN!r}",
        f"#define RMPC_R_CONDITION_MAX {R_CONDITION_MAX!r}",
        f"#define RMPC_TIE_REL {TIE_REL!r}",
        f"#define RMPC_TIE_VIOL {TIE_VIOL!r}",
        *[f"#define RMPC_{name} {value}" for name, value in st.items()],
        *_grid_tables(),
        "",
    ]
    m = "const double* A, const double* B, const double* Q, const double* R"
    for fn, args in (
        ("linearize", "const double* x, const double* u, double* A, double* B"),
        ("sda_start", "const double* B, const double* R, double* G"),
        (
            "sda_step",
            "const double* A, const double* G, const double* H, double* A_next, "
            "double* G_next, double* H_next, double* indicator",
        ),
        ("newton_start", f"{m}, const double* X, double* F, double* C"),
        ("stein_step", "const double* X, const double* M, double* X_next, double* M_next, double* indicator"),
        ("riccati_finish", f"{m}, const double* X, double* K, double* P, double* residual"),
        ("closed_loop", f"{m}, const double* K, double* F, double* C"),
        ("gain", "const double* A, const double* B, const double* R, const double* X, double* K"),
        ("certificate", "const double* A, const double* B, const double* K, const double* X, double* pivots"),
        *([("stein_direct", "const double* F, const double* C, double* X")] if sizes["direct_stein"] else []),
        (
            "cost_start",
            "const double* A, const double* B, const double* K_LQ, const double* K_ML, "
            "const double* Q, const double* R, double* F1, double* F2, double* C12, double* C22",
        ),
        (
            "stein_step2",
            "const double* X, const double* M1, const double* M2, double* X_next, double* M1_next, "
            "double* M2_next, double* indicator",
        ),
        (
            "cost_finish",
            "const double* F1, const double* F2, const double* C12, const double* C22, const double* X12, "
            "const double* X22, const double* P_LQ, double* P, double* residual",
        ),
        (
            "lq_prediction",
            "const double* A, const double* B, const double* K_LQ, const double* w, "
            "double* DU, double* DX, double* w_next",
        ),
    ):
        lines.append(f"int {prefix}_{fn}_flat({args});")
        lines.append(f"#define rmpc_{fn} {prefix}_{fn}_flat")
    lines += ["", "/* The embedded OSQP instances (robotmpc.native.qp_codegen, robotmpc.native.qp_wrapper_c). */"]
    qp_args = (
        "(const double*, const double*, const double*, const double*, const double*, double*, double*, int*, double*)"
    )
    for inst in roles:
        p = specs[inst.role]["prefix"]
        lines += [
            f"int {p}solve{qp_args};",
            f"int {p}update_solve{qp_args};",
            f"int {p}set_eps(double, double);",
            f"void {p}set_max_iter(int);",
            f"size_t {p}state_bytes(void);",
            f"void {p}state_save(unsigned char*);",
            f"void {p}state_load(const unsigned char*);",
            f"int {p}cold_start(void);",
        ]
    lines += [
        "typedef struct {",
        f"  int (*solve){qp_args};",
        f"  int (*update_solve){qp_args};",
        "  int (*set_eps)(double, double);",
        "  void (*set_max_iter)(int);",
        "  size_t (*state_bytes)(void);",
        "  void (*save)(unsigned char*);",
        "  void (*load)(const unsigned char*);",
        "  int (*cold_start)(void); /* SimplexQP.cold_start: zero warm start, rho back to RHO0 */",
        "  int n, rows, nv, m, soft;",
        "  int64_t iter_ns; /* the deadline's budgeted ns per ADMM iteration (qp.iteration_ns) */",
        "} rmpc_qp_instance;",
        f"#define RMPC_N_QP {len(roles)}",
    ]
    entries = []
    for inst in roles:
        p = specs[inst.role]["prefix"]
        d = specs[inst.role]["dims"]
        solve = f"{p}solve" if "solve" in specs[inst.role]["symbols"] else "NULL"
        entries.append(
            f"  {{{solve}, {p}update_solve, {p}set_eps, {p}set_max_iter, {p}state_bytes, {p}state_save, "
            f"{p}state_load, {p}cold_start, {inst.n}, {inst.rows}, {d['nv']}, {d['m']}, {1 if inst.soft else 0}, "
            f"{iteration_ns(d['m'])}}}  /* {inst.role} */"
        )
    lines += ["static const rmpc_qp_instance rmpc_qp[RMPC_N_QP] = {", ",\n".join(entries), "};"]
    index = {inst.role: k for k, inst in enumerate(roles)}
    table = []
    for name in CONTROLLERS:
        row = [index.get(f"{name}_{r}", -1) for r in ("compact", "full", "soft_compact", "soft_full")]
        table.append("{" + ", ".join(map(str, row)) + "}")
    lines += [
        "/* Per controller (LQ, LM, LMT, MPC): the compact, full, soft compact and soft full instances. */",
        f"static const int rmpc_qp_index[{len(CONTROLLERS)}][4] = {{" + ", ".join(table) + "};",
        f"#define RMPC_MAX_NV {max(specs[i.role]['dims']['nv'] for i in roles)}",
        f"#define RMPC_MAX_M {max(specs[i.role]['dims']['m'] for i in roles)}",
        *_mpc_tables(lay, index, sizes),
        "",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def _mpc_tables(lay: dict, index: dict, sizes: dict) -> list:
    """The full-MPC peer's QP layout for csrc/cycle.c: per stored entry of P
    and A what fills it (`robotmpc.control.mpc.SparseMPC`)."""
    if "mpc" not in index:
        return [
            "#define RMPC_QP_MPC (-1)  /* no MPC peer with state bounds */",
            "#define RMPC_MPC_NNZ_P 1",
            "#define RMPC_MPC_NNZ_A 1",
            "#define RMPC_MPC_M 1",
        ]
    from ..problem.mpc_qp import sparse_mpc

    qp = sparse_mpc(lay["horizon"], sizes["nx"], sizes["nu"])
    P_kind = {"Q": 0, "R": 1, "T": 2}
    A_kind = {"I": 0, "A": 1, "B": 2}

    def table(name, values):
        return f"static const int {name}[{len(values)}] = {{{', '.join(map(str, values))}}};"

    return [
        f"#define RMPC_QP_MPC {index['mpc']}",
        f"#define RMPC_MPC_NXV {qp.nxv}",
        f"#define RMPC_MPC_NV {qp.nv}",
        f"#define RMPC_MPC_M {qp.m}",
        f"#define RMPC_MPC_NEQ {qp.n_eq}",
        f"#define RMPC_MPC_NNZ_P {len(qp.P_tags)}",
        f"#define RMPC_MPC_NNZ_A {len(qp.A_tags)}",
        "/* P entry k = 2 M[i][j] with M = Q (0), R (1) or the terminal P_LQ (2) */",
        table("rmpc_mpc_P_kind", [P_kind[t] for t, _, _ in qp.P_tags]),
        table("rmpc_mpc_P_i", [i for _, i, _ in qp.P_tags]),
        table("rmpc_mpc_P_j", [j for _, _, j in qp.P_tags]),
        "/* A entry k = 1 (0), -A[i][j] (1) or -B[i][j] (2) */",
        table("rmpc_mpc_A_kind", [A_kind[t] for t, _, _ in qp.A_tags]),
        table("rmpc_mpc_A_i", [i for _, i, _ in qp.A_tags]),
        table("rmpc_mpc_A_j", [j for _, _, j in qp.A_tags]),
    ]


def _grid_tables() -> list:
    """The rollout policy's candidates, in `rollout_grid`'s order (LM's, then LMT's)."""
    lines = []
    for name, n in (("LM", 1), ("LMT", 2)):
        grid = rollout_grid(n)
        flat = ", ".join(repr(v) for point in grid for v in point)
        lines += [
            f"#define RMPC_GRID_{name} {len(grid)}",
            f"static const double rmpc_grid_{name.lower()}[{len(grid) * n}] = {{{flat}}};",
        ]
    return lines + [f"#define RMPC_GRID_MAX {len(rollout_grid(2))}"]
