"""Generate one whole control cycle as C: the controller module a real-time loop links.

describe  -> what a cycle library is specialised on (`cycle_parameters`): the
             arm, and the controller *layout* (horizon N, state bounds on or
             off, the infeasibility policy, OSQP's settings); the CasADi
             functions of the arm (``linearize``) and of the controllers'
             linear algebra (the Riccati and cost-matrix solves in steps, and
             ``lq_prediction``, one mode's plan, from which the cycle makes
             every column's: the same descriptions as the arm and linalg
             libraries); the (alpha, beta) QPs of LM and LMT as OSQP's own
             embedded C (`robotmpc.native.qp_codegen.generate_qp`, matrices
             updatable, one prefix per instance)
generate  -> CasADi's C, OSQP's C, the wrapper, the cycle (robotmpc/native/csrc/: real C
             files, configured by the generated ``<prefix>_layout.h``)
             and the public header ``<prefix>_cycle.h`` (`robotmpc.native.cycle_header`)
build     -> `robotmpc.native.model_codegen.generate_library`: ONE shared object,
             ``libcycle_<hash>.so``, guarded by the manifest like every
             generated library (the OSQP version and every source's hash recorded)
load      -> `robotmpc.control.cycle_c`

Only the layout is compiled in. Q, R, u_max, the ML factor, the state bounds'
values and the acceptance tolerances are a context's settings, copied at
creation. LQ ignores the layout; its cycles run in the default layout's
library whatever the configuration.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import osqp

from ..model.contract import R_CONDITION_MAX, WEIGHT_MIN
from ..model.params import ArmParams
from ..model.robot import Robot
from ..problem.config import DEADLINE_MIN_US, ControllerConfig, InfeasibilityPolicy, RolloutScope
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
from .cycle_header import public_header

# Largest accepted convergence indicator of the doubling solvers (as
# `robotmpc.control.linalg.CycleLinearAlgebra.CONVERGED`).
CONVERGED = 1e-12
KIND = "cycle"
CSRC_DIR = Path(__file__).resolve().parent / "csrc"
# The C of the cycle (csrc/) and the name of each file's copy in a library;
# the copies' includes of "RMPC_LAYOUT_H" and "RMPC_INTERNAL_H" point at the
# library's own headers.
CSRC = {
    "cycle_internal.h": "{prefix}_cycle_internal.h",
    "context.c": "{prefix}_context.c",
    "cycle.c": "{prefix}_cycle.c",
    "rollout.c": "{prefix}_rollout.c",
    "gains.c": "{prefix}_gains.c",
    "entry.c": "{prefix}_entry.c",
    "answer.c": "{prefix}_answer.c",
    "mpc.c": "{prefix}_mpc.c",
}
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


def layout(config: ControllerConfig | None, controller: str = "lmt") -> dict:
    """The part of ``config`` compiled into a cycle library (JSON-ready).
    LQ's cycle does not depend on it: LQ gets the default layout."""
    from .qp_codegen import osqp_settings_dict

    c = config if config is not None and controller != "lq" else ControllerConfig()
    return {
        "horizon": c.horizon,
        "state_bounds": c.has_state_bounds,
        "policy": c.policy.value,
        "soft_penalty": c.soft_penalty if c.policy is InfeasibilityPolicy.SOFT else None,
        "rollout_scope": c.rollout_scope.value if c.policy is InfeasibilityPolicy.ROLLOUT else None,
        "osqp": osqp_settings_dict(c.osqp),
    }


def layout_config(lay: dict, nu: int = 2) -> ControllerConfig:
    """A config with this layout for an arm of ``nu`` joints (defaults, or unit
    weights, elsewhere): what the QPs are generated from."""
    from ..problem.config import OSQPSettings
    from .qp_codegen import _unit_weights

    bounds = {"x_min": [-1.0] * (2 * nu), "x_max": [1.0] * (2 * nu)} if lay["state_bounds"] else {}
    extra = {"soft_penalty": lay["soft_penalty"]} if lay["soft_penalty"] is not None else {}
    if lay.get("rollout_scope") is not None:
        extra["rollout_scope"] = lay["rollout_scope"]
    sized = {} if nu == 2 else _unit_weights(nu)
    return ControllerConfig(
        horizon=lay["horizon"],
        policy=InfeasibilityPolicy(lay["policy"]),
        osqp=OSQPSettings(**lay["osqp"]),
        **bounds,
        **extra,
        **sized,
    )


def arm_sizes(params) -> tuple[int, int]:
    """(nx, nu) of an arm's parameters: a `Robot`'s, or the paper arm's (4, 2)."""
    nq = getattr(params, "nq", 2)
    return 2 * nq, nq


def cycle_parameters(
    params: ArmParams | Robot, config: ControllerConfig | None = None, controller: str = "lmt"
) -> dict:
    """What a cycle library is specialised on: the arm, the layout and the
    OSQP that generated its QPs (the text of csrc/ and of the generating
    modules is in the description hash, `robotmpc.native.manifest`)."""
    from .qp_codegen import QP_FORMAT, osqp_codegen_digest

    return {
        "arm": params.to_dict(),
        "layout": layout(config, controller),
        "controllers": list(CONTROLLERS),
        "converged": CONVERGED,
        "qp_format": QP_FORMAT,
        "osqp_version": osqp.__version__,
        "osqp_codegen_sha256": osqp_codegen_digest(),
    }


def cycle_prefix(params: ArmParams | Robot, config: ControllerConfig | None = None, controller: str = "lmt") -> str:
    from .manifest import description_hash

    return "cycle_" + description_hash(KIND, cycle_parameters(params, config, controller))[:12]


def qp_roles(config: ControllerConfig) -> list:
    """The QP instances of LM and LMT in a cycle library, in the order of
    the cycle's table: ``lm_compact``, ``lm_full`` (, ``lm_soft_full``,
    ``lm_soft_compact``), then the same for ``lmt``, then (without state
    bounds) the full-MPC peer's ``mpc``."""
    from .qp_codegen import MPCInstance, qp_instances

    out = []
    for name, n in (("lm", 1), ("lmt", 2)):
        out += [replace(inst, role=f"{name}_{inst.role}") for inst in qp_instances(config, n)]
    if not config.has_state_bounds:  # the MPC peer imposes input limits only
        out.append(MPCInstance("mpc", config.horizon, config.nx, config.nu))
    return out


def _layout_header(prefix: str, lay: dict, c: ControllerConfig, sizes: dict, roles, specs: dict) -> str:
    """The internal header csrc/cycle.c is compiled with: sizes, names and
    the QP instance table (``c``: a config of the layout ``lay``)."""
    N = lay["horizon"]
    rows = sizes["nu"] * N + (sizes["nx"] * N if lay["state_bounds"] else 0)
    st = {name: int(getattr(osqp.SolverStatus, name)) for name in _STATUSES}
    lines = [
        f"/* {prefix}_layout.h -- the layout csrc/cycle.c is compiled for (robotmpc.native.cycle_codegen). */",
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


def _cycle_sources(prefix: str) -> dict:
    """csrc/'s files as a library's copies, their includes pointed at its headers."""
    includes = {'"RMPC_LAYOUT_H"': f'"{prefix}_layout.h"', '"RMPC_INTERNAL_H"': f'"{prefix}_cycle_internal.h"'}
    out = {}
    for name, copy in CSRC.items():
        text = (CSRC_DIR / name).read_text()
        for token, header in includes.items():
            text = text.replace(f"#include {token}", f"#include {header}")
        if '#include "RMPC_' in text:
            raise RuntimeError(f"csrc/{name} includes a header the generator does not know; update CSRC")
        out[copy.format(prefix=prefix)] = text
    return out


def build_cycle(
    params: ArmParams | Robot | None = None,
    config: ControllerConfig | None = None,
    directory: Path | None = None,
    cc: str = "gcc",
) -> dict:
    """Describe, generate and build the control-cycle library of ``params``
    and the layout of ``config`` (default: the paper's)."""
    from ..model import linalg_symbolic
    from .manifest import default_directory, description_hash
    from .model_codegen import generate_library
    from .qp_codegen import generate_qp, remove_empty_osqp_dirs

    params = params or ArmParams()
    if isinstance(params, Robot):
        from ..model.robot_functions import build_functions
    else:
        from ..model.symbolic import build_functions
    nx, nu = arm_sizes(params)
    parameters = cycle_parameters(params, config)
    lay = parameters["layout"]
    dhash = description_hash(KIND, parameters)
    prefix = "cycle_" + dhash[:12]
    directory = Path(directory) if directory is not None else default_directory()
    directory.mkdir(parents=True, exist_ok=True)
    arm_fns = build_functions(params, prefix)
    la_fns = linalg_symbolic.build_functions(prefix, nx=nx, nu=nu)
    functions = {
        "linearize": arm_fns["linearize"],
        **linalg_symbolic.build_riccati_steps(prefix, nx, nu),
        **linalg_symbolic.cost_steps(prefix, nx, nu),
        "lq_prediction": la_fns["lq_prediction"],
    }
    sizes = {
        "nx": int(functions["linearize"].sparsity_in(0).numel()),
        "nu": int(functions["linearize"].sparsity_in(1).numel()),
        "block": linalg_symbolic.PREDICTION_BLOCK,
        "doubling_steps": linalg_symbolic.DOUBLING_STEPS,
        "newton_steps": linalg_symbolic.NEWTON_STEPS,
        "gain_tol": linalg_symbolic.GAIN_TOL,
        "direct_stein": linalg_symbolic.direct_stein(nx),
        "lyapunov_margin": linalg_symbolic.LYAPUNOV_MARGIN,
        "stein_exit": linalg_symbolic.STEIN_EXIT,
    }
    lay_config = layout_config(lay, nu)
    roles = qp_roles(lay_config)
    gen = generate_qp(roles, lay_config.osqp, prefix, directory, dhash, library_symbols=False)
    extra_sources = {
        f"{prefix}_cycle.h": public_header(prefix, dhash, sizes, lay),
        f"{prefix}_layout.h": _layout_header(prefix, lay, lay_config, sizes, roles, gen.specs),
        **_cycle_sources(prefix),
    }

    return generate_library(
        prefix,
        KIND,
        parameters,
        functions,
        directory,
        cc,
        extra={
            "sizes": sizes,
            "layout": lay,
            "osqp_version": osqp.__version__,
            "osqp_dir": gen.osqp_dir,
            "qp": gen.specs,
        },
        extra_sources=extra_sources,
        compiled_sources=[(s, gen.flags) for s in gen.sources] + gen.headers,
        link_flags=("-pthread",),
        on_manifest=remove_empty_osqp_dirs,
    )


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


def _builder(policy: InfeasibilityPolicy, scope: str = "infeasible"):
    def build(directory: Path | None = None, cc: str = "gcc") -> dict:
        extra = {"rollout_scope": scope} if policy is InfeasibilityPolicy.ROLLOUT else {}
        return build_cycle(ArmParams(), ControllerConfig(policy=policy, **extra), directory, cc)

    return build


# What `make codegen` builds: the paper arm's cycle in the paper's layout, and
# with each other policy (the rollout policy in both scopes).
BUILDERS = {
    "control cycle in C (paper arm and layout)": _builder(InfeasibilityPolicy.SATURATE),
    "control cycle in C (paper arm, soft policy)": _builder(InfeasibilityPolicy.SOFT),
    "control cycle in C (paper arm, rollout policy)": _builder(InfeasibilityPolicy.ROLLOUT),
    "control cycle in C (paper arm, rollout policy, constrained scope)": _builder(
        InfeasibilityPolicy.ROLLOUT, "constrained"
    ),
}
