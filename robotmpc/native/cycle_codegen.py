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
             (the layout header's text: `robotmpc.native.cycle_layout_header`)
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

from ..model.params import ArmParams
from ..model.robot import Robot
from ..problem.config import ControllerConfig
from ..problem.settings import InfeasibilityPolicy
from .cycle_header import public_header
from .cycle_layout_header import CONTROLLERS, CONVERGED, layout_header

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


def layout(config: ControllerConfig | None, controller: str = "lmt") -> dict:
    """The part of ``config`` compiled into a cycle library (JSON-ready).
    LQ's cycle does not depend on it: LQ gets the default layout."""
    from .qp_describe import osqp_settings_dict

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
    from ..problem.settings import OSQPSettings
    from .qp_describe import _unit_weights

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
    from .qp_describe import QP_FORMAT, osqp_codegen_digest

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
    from .qp_describe import MPCInstance, qp_instances

    out = []
    for name, n in (("lm", 1), ("lmt", 2)):
        out += [replace(inst, role=f"{name}_{inst.role}") for inst in qp_instances(config, n)]
    if not config.has_state_bounds:  # the MPC peer imposes input limits only
        out.append(MPCInstance("mpc", config.horizon, config.nx, config.nu))
    return out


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
    from ..model import linalg_algorithms, linalg_symbolic
    from .kernels import kernels_for, tangent_kernel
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
        **({"fj": arm_fns["fj"]} if isinstance(params, Robot) else {}),
        "linearize": arm_fns["linearize"],
        **linalg_symbolic.build_riccati_steps(prefix, nx, nu),
        **linalg_symbolic.cost_steps(prefix, nx, nu),
        "lq_prediction": la_fns["lq_prediction"],
    }
    sizes = {
        "nx": int(functions["linearize"].sparsity_in(0).numel()),
        "nu": int(functions["linearize"].sparsity_in(1).numel()),
        "block": linalg_symbolic.PREDICTION_BLOCK,
        "doubling_steps": linalg_algorithms.DOUBLING_STEPS,
        "newton_steps": linalg_algorithms.NEWTON_STEPS,
        "gain_tol": linalg_algorithms.GAIN_TOL,
        "direct_stein": linalg_algorithms.direct_stein(nx),
        "lyapunov_margin": linalg_algorithms.LYAPUNOV_MARGIN,
        "stein_exit": linalg_algorithms.STEIN_EXIT,
    }
    lay_config = layout_config(lay, nu)
    roles = qp_roles(lay_config)
    gen = generate_qp(roles, lay_config.osqp, prefix, directory, dhash, library_symbols=False)
    extra_sources = {
        f"{prefix}_cycle.h": public_header(prefix, dhash, sizes, lay),
        f"{prefix}_layout.h": layout_header(prefix, lay, lay_config, sizes, roles, gen.specs),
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
        kernels=(
            kernels_for(functions, nx, nu),
            tangent_kernel(params, arm_fns["fj"]) if isinstance(params, Robot) else None,
        ),
    )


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
