"""Embedded OSQP C for the interpolation QPs (describe, generate, build).

The LM/LMT controllers solve their (alpha, beta) QP with OSQP through its
Python interface (`robotmpc.problem.qp.SimplexQP`). This module turns the
very same problems into OSQP's own embedded C, so that a control cycle can
run without Python:

describe  -> `robotmpc.native.qp_describe`: `qp_instances`, the `SimplexQP` instances a controller config
             builds (`robotmpc.control.base.Controller.__init__`), and
             `qp_parameters`: what the generated code is specialised on
generate  -> each instance is a real `SimplexQP` whose ``solver.codegen``
             writes the OSQP workspace (``parameters="matrices"``: the dense
             sparsity pattern is fixed, every value of P, A, q, l, u can
             change per solve); one copy of OSQP's solver sources serves all
             of a library's workspaces, each named by its own prefix. A thin
             C wrapper adds flat entry points (below).
build     -> `robotmpc.native.model_codegen.compile_library`: one ``libqp_<hash>.so`` per
             controller layout, recorded in the manifest like the arm
load      -> `robotmpc.control.qp_embedded`, through
             `robotmpc.native.manifest.load_library`

What the wrapper adds to OSQP's embedded API
--------------------------------------------
* **Packing.** ``<p>solve(H, f, G, lo, hi, ...)`` takes the QP as
  `SimplexQP.solve` does and writes it into OSQP's P, A, q, l, u itself. The
  map from (H, f, G, lo, hi) to those arrays is not re-implemented: it is
  traced from `SimplexQP.solve` at generation time (every input entry gets
  a distinct tag value, a stand-in solver records what `solve` hands OSQP),
  checked with a second set of tags (`robotmpc.native.qp_tracing`), and emitted as index tables; the fixed
  entries (simplex rows, slack column, bounds) are emitted as they were.
* **Polishing.** OSQP's embedded mode compiles polishing out (``polish.c``
  allocates), yet the controllers rely on it (`OSQPSettings.polish`). The
  wrapper redoes OSQP 1.x ``polish()`` step by step on static buffers: the
  same active-set guess from the ADMM iterates, the same reduced KKT matrix
  ``[P + sigma I, Ared'; Ared, -sigma I]`` assembled and permuted as OSQP
  assembles and permutes it, factored and solved by OSQP's own QDLDL (which
  the embedded sources include), the same ``polish_refine_iter`` refinement
  steps, projection, residuals and acceptance test, and on success the same
  write-back into the iterates (so the next warm start matches too). The
  one thing polish() computes that embedded OSQP cannot is the fill-reducing
  AMD ordering of that matrix; since A is structurally dense it depends only
  on the number k of active rows, so it is tabulated for k = 1 .. m at
  generation time, read from the workspaces OSQP itself writes for problems
  of that pattern (`amd_order`). Result: the embedded solver reproduces the
  Python one bit for bit (statuses, iteration counts, points), warm starts
  included (tests/test_qp_embedded.py).
* ``<p>cold_start()`` = `SimplexQP.cold_start` (zero warm start, rho reset
  to ``RHO0`` via ``osqp_update_rho``, which embedded mode 2 has);
  ``<p>set_eps`` = ``osqp_update_settings`` with new tolerances (what
  `SimplexQP.refine` needs); ``<p>update_solve`` = update any of the raw
  arrays (NULL keeps) and solve (and polish), which with all NULL is the
  re-solve of `refine`.
* ``<lib>_description_hash()`` / ``<lib>_spec_hash()`` for the loader's
  guard, and ``<p>dims()`` so the Python side can check the compiled
  dimensions against the manifest's.

Each workspace is a C global (that is how OSQP's embedded code works): one
solve at a time per instance, and one owner per instance per process
(`robotmpc.control.qp_embedded` enforces it). OSQP's solver sources go
into ``<lib>_osqp/`` next to the library's other sources (a directory, one
copy per library, so pruning one library never removes another's).

Every symbol but the wrapper's entry points is hidden (``-fvisibility=hidden``),
so several libraries (each with its own copy of OSQP) and the osqp Python
extension never bind to one another's OSQP functions.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import osqp

from ..problem.config import ControllerConfig
from ..problem.settings import InfeasibilityPolicy, OSQPSettings
from .manifest import (
    default_directory,
    description_hash,
    prune_stale,
    read_manifest,
    sha256_file,
    spec_hash,
    write_manifest,
)
from .model_codegen import CFLAGS, compile_library, compiler_version
from .qp_describe import KIND, MPCInstance, qp_instances, qp_parameters
from .qp_tracing import EMBEDDED, STAMP, append_state_functions, normalise, polish_orders, trace_packing
from .qp_wrapper_c import DSTAT, ISTAT, _wrapper_c, instance_prefix

# -O3 for the ADMM loops (measured ~15% faster than -O2; the results are
# unchanged: ISO C99 mode does not contract floating-point operations).
# OSQP's solver sources are third-party code: -Wextra finds harmless things
# in them (zero-initialised fields, empty if bodies); silence just those.
QP_CFLAGS = CFLAGS + (
    "-O3",
    "-fvisibility=hidden",
    "-Wno-missing-field-initializers",
    "-Wno-empty-body",
    "-Wno-parentheses",
    "-Wno-unused-function",
)


def _function_spec(lib_prefix: str, inst, d: dict) -> dict:
    p = instance_prefix(lib_prefix, inst.role)
    packed = not isinstance(inst, MPCInstance)
    return {
        "prefix": p,
        "symbols": {
            name: p + name
            for name in (
                "solve",
                "update_solve",
                "cold_start",
                "warm_start",
                "update_rho",
                "set_eps",
                "get_eps",
                "set_max_iter",
                "dims",
            )
            if packed or name != "solve"
        },
        "instance": inst.to_dict(),
        "dims": d,
        "inputs": [
            ["H", [inst.n, inst.n]],
            ["f", [inst.n]],
            ["G", [inst.rows, inst.n]],
            ["lo", [inst.rows]],
            ["hi", [inst.rows]],
        ]
        if packed
        else [],
        "raw_inputs": [["Px", [d["nnz_P"]]], ["Ax", [d["nnz_A"]]], ["q", [d["nv"]]], ["l", [d["m"]]], ["u", [d["m"]]]],
        "outputs": [["x", [d["nv"]]], ["y", [d["m"]]], ["istat", [len(ISTAT)]], ["dstat", [len(DSTAT)]]],
        "istat": list(ISTAT),
        "dstat": list(DSTAT),
    }


def remove_empty_osqp_dirs(directory: Path, manifest: dict) -> None:
    """`robotmpc.native.manifest.prune_stale` removes a stale entry's files but not
    the (then empty) directory tree of its OSQP sources."""
    used = {e.get("osqp_dir") for e in manifest["libraries"].values()}
    for d in [*directory.glob("qp_*_osqp"), *directory.glob("cycle_*_osqp")]:
        if d.is_dir() and d.name not in used and not any(p.is_file() for p in d.rglob("*")):
            shutil.rmtree(d, ignore_errors=True)


@dataclass
class GeneratedQP:
    """The written (not yet compiled) embedded-OSQP sources of a set of instances."""

    sources: list  # .c files (OSQP's, the workspaces, the wrapper), compiled with `flags`
    headers: list  # recorded in the manifest, not compiled
    specs: dict  # per role: the manifest's function spec
    osqp_dir: str  # the directory (relative to the library's) holding OSQP's solver sources
    includes: list  # the include flags, relative to the library's directory
    flags: tuple  # QP_CFLAGS plus the include flags, absolute


def generate_qp(
    instances, settings: OSQPSettings, lib_prefix: str, directory: Path, dhash: str, library_symbols: bool = True
) -> GeneratedQP:
    """Write the embedded-OSQP C of ``instances`` into ``directory``: one
    workspace per instance (named ``<lib_prefix>_<role>_``), one copy of
    OSQP's solver sources, and the wrapper (`robotmpc.native.qp_wrapper_c`).
    ``library_symbols`` adds the library's description and spec hash getters
    (off when the QP is compiled into a library that has its own)."""
    osqp_dir = f"{lib_prefix}_osqp"
    traces, dims, amd = {}, {}, {}
    sources: list[Path] = []
    headers: list[Path] = []
    with tempfile.TemporaryDirectory(dir=directory, prefix=".qpgen.") as tmp:
        tmp = Path(tmp)
        configure = None
        for k, inst in enumerate(instances):
            mpc = isinstance(inst, MPCInstance)
            # set up, never solved: its state is the workspace's
            if mpc:
                qp, solver = inst.setup(settings)
            else:
                qp = inst.simplex_qp(settings)
                solver = qp.solver
            p = instance_prefix(lib_prefix, inst.role)
            out = tmp / inst.role
            solver.codegen(
                str(out),
                extension_name=None,
                include_codegen_src=(k == 0),
                force_rewrite=True,
                prefix=p,
                compile=False,
                **EMBEDDED,
            )
            text = (out / "osqp_configure.h").read_text()
            if configure is not None and STAMP.sub("", text) != STAMP.sub("", configure):
                raise RuntimeError("OSQP wrote different osqp_configure.h for two instances of one library")
            configure = text
            for suffix in ("workspace.c", "workspace.h"):
                dst = directory / f"{p}{suffix}"
                shutil.copyfile(out / f"{p}{suffix}", dst)
                normalise(dst)
                if suffix.endswith(".c"):
                    append_state_functions(dst, p)
                (sources if suffix.endswith(".c") else headers).append(dst)
            if mpc:
                dims[inst.role] = {"nv": qp.nv, "m": qp.m, "nnz_P": len(qp.P_tags), "nnz_A": len(qp.A_tags)}
                continue
            traces[inst.role] = trace_packing(inst, settings)
            nnz_P = len(traces[inst.role]["Px"]["template"])
            nnz_A = len(traces[inst.role]["Ax"]["template"])
            dims[inst.role] = {"nv": qp.nv, "m": qp.m, "nnz_P": nnz_P, "nnz_A": nnz_A}
            amd[inst.role] = polish_orders((out / f"{p}workspace.c").read_text(), p, qp.nv, qp.m)
            if (solver.n, solver.m) != (qp.nv, qp.m):
                raise RuntimeError(f"OSQP sees ({solver.n}, {solver.m}), SimplexQP says ({qp.nv}, {qp.m})")
        # One copy of OSQP's solver sources for all the workspaces.
        first = tmp / instances[0].role
        if (directory / osqp_dir).exists():
            shutil.rmtree(directory / osqp_dir)
        for rel in [
            "osqp_configure.h",
            *sorted(str(q.relative_to(first)) for q in (first / "inc").rglob("*.h")),
            *sorted(str(q.relative_to(first)) for q in (first / "src").glob("*.c")),
        ]:
            dst = directory / osqp_dir / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(first / rel, dst)
            if rel == "osqp_configure.h":
                normalise(dst)
            (sources if rel.endswith(".c") else headers).append(dst)
    specs = {inst.role: _function_spec(lib_prefix, inst, dims[inst.role]) for inst in instances}
    api = directory / f"{lib_prefix}_qp_api.c"
    api.write_text(
        _wrapper_c(
            lib_prefix,
            instances,
            traces,
            dims,
            amd,
            dhash,
            spec_hash(specs),
            settings.polish,
            library_symbols=library_symbols,
        )
    )
    sources.append(api)
    includes = [f"-I{osqp_dir}/inc/public", f"-I{osqp_dir}/inc/private", f"-I{osqp_dir}"]
    flags = QP_CFLAGS + tuple(f"-I{directory.resolve() / i[2:]}" for i in includes)
    return GeneratedQP(sources, headers, specs, osqp_dir, includes, flags)


def build_qp(
    config: ControllerConfig | None = None, directory: Path | None = None, cc: str = "gcc", n_params: int = 2
) -> dict:
    """Generate and build the embedded-OSQP library of the QPs a controller
    with ``config`` and ``n_params`` interpolation parameters uses (1: LM,
    2: LMT), into ``directory`` (default: the generated-code directory).

    Returns the manifest entry. `robotmpc.control.qp_embedded` loads it.
    """
    c = config if config is not None else ControllerConfig()
    directory = Path(directory) if directory is not None else default_directory()
    directory.mkdir(parents=True, exist_ok=True)
    params = qp_parameters(c, n_params)
    dhash = description_hash(KIND, params)
    lib_prefix = "qp_" + dhash[:12]
    gen = generate_qp(qp_instances(c, n_params), c.osqp, lib_prefix, directory, dhash)
    library = directory / f"lib{lib_prefix}.so"
    compile_library(gen.sources, library, cc=cc, flags=gen.flags)
    entry = {
        "kind": KIND,
        "description_hash": dhash,
        "parameters": params,
        "casadi_version": ca.__version__,
        "osqp_version": osqp.__version__,
        "compiler": compiler_version(cc),
        "flags": list(QP_CFLAGS) + gen.includes + ["-shared"],
        "osqp_dir": gen.osqp_dir,
        "sources": {p.relative_to(directory).as_posix(): sha256_file(p) for p in gen.sources + gen.headers},
        "library": library.name,
        "library_sha256": sha256_file(library),
        "functions": gen.specs,
    }
    manifest = read_manifest(directory)
    prune_stale(directory, manifest)
    remove_empty_osqp_dirs(directory, manifest)
    manifest["libraries"][lib_prefix] = entry
    write_manifest(directory, manifest)
    return entry


def _builder(n_params: int, policy: InfeasibilityPolicy):
    def build(directory: Path | None = None, cc: str = "gcc") -> dict:
        return build_qp(ControllerConfig(policy=policy), directory, cc, n_params=n_params)

    return build


# What `make codegen` builds, by label: the default config's LM and LMT
# layouts, and those of the SOFT policy (which add the slack instances).
BUILDERS = {
    "QP (embedded OSQP), LM": _builder(1, InfeasibilityPolicy.SATURATE),
    "QP (embedded OSQP), LMT": _builder(2, InfeasibilityPolicy.SATURATE),
    "QP (embedded OSQP), LM, soft policy": _builder(1, InfeasibilityPolicy.SOFT),
    "QP (embedded OSQP), LMT, soft policy": _builder(2, InfeasibilityPolicy.SOFT),
}
