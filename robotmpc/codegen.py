"""Generate, build and guard the compiled C (acados-style separate stages).

describe  -> `robotmpc.symbolic.build_functions` (CasADi SX functions)
generate  -> `generate_model`: CasADi emits C, we add a thin flat-pointer API
build     -> `compile_library`: gcc into one shared object per model
load      -> `robotmpc.arm.Arm` / `load_library` here, which refuse anything
             that does not match the manifest

Every model gets a symbol prefix derived from a hash of its description (the
source of the modules that define it) and its parameters, so arms with
different parameters coexist in one process and in one directory, and a
shared object built from an older description is refused, loudly.

``manifest.json`` in the generated directory records, per model: the hashes,
the CasADi version, the compiler and flags, the source and library SHA-256,
and every function's symbol with its input and output shapes.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from .params import ArmParams

MANIFEST_SCHEMA = "robotmpc.generated/1"
# Bump when the layout of the generated API changes.
FORMAT_VERSION = "1"
CFLAGS = ("-O2", "-fPIC", "-std=c99", "-Wall", "-Wextra", "-Wno-unused-parameter")
REPO_ROOT = Path(__file__).resolve().parents[1]
# Modules whose text defines what the generated code computes.
_DESCRIPTION_MODULES = ("symbolic.py", "params.py", "codegen.py")


class GeneratedCodeError(RuntimeError):
    """The compiled code is missing, stale, or does not match what was asked."""


def default_directory() -> Path:
    """Where generated code lives: $ROBOTMPC_GENERATED_DIR or <repo>/generated."""
    env = os.environ.get("ROBOTMPC_GENERATED_DIR")
    return Path(env) if env else REPO_ROOT / "generated"


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _sha256_file(path: Path) -> str:
    return _sha256_bytes(path.read_bytes())


def description_hash(kind: str, parameters: dict) -> str:
    """Hash of the symbolic description (module sources), the format version,
    the CasADi version and the parameters."""
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _DESCRIPTION_MODULES + _EXTRA_MODULES.get(kind, ()):
        h.update(name.encode())
        h.update((here / name).read_bytes())
    h.update(f"format={FORMAT_VERSION};casadi={ca.__version__};kind={kind}".encode())
    h.update(json.dumps(parameters, sort_keys=True).encode())
    return h.hexdigest()


# Extra description modules per kind of generated library.
_EXTRA_MODULES: dict[str, tuple[str, ...]] = {"linalg": ("linalg_symbolic.py",)}


def arm_prefix(params: ArmParams) -> str:
    """C symbol prefix of the model for ``params``: ``arm_<12 hex>``."""
    return "arm_" + description_hash("arm", params.to_dict())[:12]


@dataclass(frozen=True)
class FunctionSpec:
    """Shapes of one generated function as seen through the flat API."""

    name: str
    symbol: str
    inputs: tuple[tuple[str, tuple[int, ...]], ...]
    outputs: tuple[tuple[str, tuple[int, ...]], ...]

    @staticmethod
    def from_casadi(name: str, f: ca.Function):
        """Shapes as numpy sees the flat buffers.

        Matrix inputs and outputs are transposes on the CasADi side (see
        `robotmpc.symbolic`), so the column-major buffer of an (r, c) CasADi
        matrix is the C-order array of shape (c, r): the recorded shape is
        that reversed one.
        """
        def shape(sp, reverse):
            if sp.size2() == 1:
                return (sp.size1(),)
            return (sp.size2(), sp.size1()) if reverse else (sp.size1(), sp.size2())

        ins = tuple((f.name_in(i), shape(f.sparsity_in(i), True)) for i in range(f.n_in()))
        outs = tuple((f.name_out(i), shape(f.sparsity_out(i), True)) for i in range(f.n_out()))
        return FunctionSpec(name, f.name(), ins, outs)

    def to_dict(self) -> dict:
        return {
            "symbol": self.symbol,
            "flat_symbol": self.symbol + "_flat",
            "inputs": [[n, list(s)] for n, s in self.inputs],
            "outputs": [[n, list(s)] for n, s in self.outputs],
        }


def _numel(shape) -> int:
    n = 1
    for s in shape:
        n *= s
    return n


def _spec_hash(specs: dict) -> str:
    """SHA-256 of the manifest's function specs (symbols and shapes)."""
    return _sha256_bytes(json.dumps(specs, sort_keys=True).encode())


def _flat_wrapper_c(prefix: str, headers: list[str], functions: dict[str, ca.Function], dhash: str,
                    spec_hash: str) -> str:
    """C source of the flat API: one plain-pointer entry point per function.

    Each ``<symbol>_flat(in..., out...)`` checks every input is finite
    (returns 1 otherwise), runs the CasADi function with its work arrays on
    the stack (re-entrant, nothing allocated), and checks every output is
    finite (returns 2 otherwise). The check costs nanoseconds in C against
    microseconds in numpy, which is why it lives here.
    """
    lines = [
        "/* Generated by robotmpc.codegen: flat entry points over the CasADi functions. */",
        "#include <math.h>",
        *[f'#include "{h}"' for h in headers],
        "",
        "static int rmpc_all_finite(const casadi_real* v, int n) {",
        "  for (int i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;",
        "  return 1;",
        "}",
        "",
        f'const char* {prefix}_description_hash(void) {{ return "{dhash}"; }}',
        "/* The shapes the manifest gives Python for this library's buffers: an",
        "   edited manifest must not make the C write past them. */",
        f'const char* {prefix}_spec_hash(void) {{ return "{spec_hash}"; }}',
        "",
    ]
    for f in functions.values():
        sym = f.name()
        ins = [f.nnz_in(i) for i in range(f.n_in())]
        outs = [f.nnz_out(i) for i in range(f.n_out())]
        params = [f"const casadi_real* in{i}" for i in range(len(ins))] + [f"casadi_real* out{i}" for i in range(len(outs))]
        lines.append(f"int {sym}_flat({', '.join(params)}) {{")
        for i, n in enumerate(ins):
            lines.append(f"  if (!rmpc_all_finite(in{i}, {n})) return 1;")
        lines.append(f"  const casadi_real* arg[{max(f.sz_arg(), 1)}];")
        lines.append(f"  casadi_real* res[{max(f.sz_res(), 1)}];")
        lines.append(f"  casadi_int iw[{f.sz_iw() + 1}];")
        lines.append(f"  casadi_real w[{f.sz_w() + 1}];")
        for i in range(len(ins)):
            lines.append(f"  arg[{i}] = in{i};")
        for i in range(len(outs)):
            lines.append(f"  res[{i}] = out{i};")
        lines.append(f"  if ({sym}(arg, res, iw, w, 0)) return 3;")
        for i, n in enumerate(outs):
            lines.append(f"  if (!rmpc_all_finite(out{i}, {n})) return 2;")
        lines.append("  return 0;")
        lines.append("}")
        lines.append("")
    return "\n".join(lines)


def compiler_version(cc: str = "gcc") -> str:
    out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True).stdout
    return out.splitlines()[0].strip()


def _run_compiler(cmd: list[str]) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise GeneratedCodeError(f"compilation failed: {' '.join(cmd)}\n{proc.stderr}")
    if proc.stderr.strip():
        # Warnings are on; show them rather than hide them.
        print(proc.stderr.strip())


def compile_library(sources: list[Path], library: Path, cc: str = "gcc", flags=CFLAGS) -> None:
    """Compile C sources (in parallel, one object each) and link them into
    one shared object, atomically replacing any previous one."""
    if shutil.which(cc) is None:
        raise GeneratedCodeError(f"C compiler {cc!r} not found on PATH; it is needed to build generated code")
    with tempfile.TemporaryDirectory(dir=library.parent) as tmpdir:
        objects = [Path(tmpdir) / (s.stem + ".o") for s in sources]
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            list(pool.map(_run_compiler, [[cc, *flags, "-c", str(s), "-o", str(o)] for s, o in zip(sources, objects)]))
        tmp = Path(tmpdir) / library.name
        _run_compiler([cc, "-shared", *map(str, objects), "-o", str(tmp), "-lm"])
        os.replace(tmp, library)


def read_manifest(directory: Path) -> dict:
    path = Path(directory) / "manifest.json"
    if not path.exists():
        return {"schema": MANIFEST_SCHEMA, "libraries": {}}
    data = json.loads(path.read_text())
    if data.get("schema") != MANIFEST_SCHEMA:
        raise GeneratedCodeError(f"{path} has schema {data.get('schema')!r}, expected {MANIFEST_SCHEMA!r}; run `make codegen`")
    return data


def _write_manifest(directory: Path, manifest: dict) -> None:
    path = Path(directory) / "manifest.json"
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".manifest.")
    with os.fdopen(fd, "w") as fh:
        json.dump(manifest, fh, indent=2, sort_keys=True)
        fh.write("\n")
    os.replace(tmp, path)


def generate_library(
    prefix: str,
    kind: str,
    parameters: dict,
    functions: dict[str, ca.Function],
    directory: Path | None = None,
    cc: str = "gcc",
    extra: dict | None = None,
) -> dict:
    """Emit C for ``functions``, compile it, and record it in the manifest.

    Returns the manifest entry of this library.
    """
    directory = Path(directory) if directory is not None else default_directory()
    directory.mkdir(parents=True, exist_ok=True)
    dhash = description_hash(kind, parameters)
    # One C file per function, so the compiler can work on them in parallel.
    sources, headers = [], []
    for name, f in functions.items():
        cname = f"{prefix}_{name}.c"
        gen = ca.CodeGenerator(cname, {"with_header": True})
        gen.add(f)
        # CasADi writes into the current directory unless given a prefix path.
        gen.generate(str(directory) + os.sep)
        sources.append(directory / cname)
        headers.append(f"{prefix}_{name}.h")
    specs = {name: FunctionSpec.from_casadi(name, f).to_dict() for name, f in functions.items()}
    api = directory / f"{prefix}_api.c"
    api.write_text(_flat_wrapper_c(prefix, headers, functions, dhash, _spec_hash(specs)))
    sources.append(api)
    library = directory / f"lib{prefix}.so"
    compile_library(sources, library, cc=cc)
    entry = {
        "kind": kind,
        "description_hash": dhash,
        "parameters": parameters,
        "casadi_version": ca.__version__,
        "compiler": compiler_version(cc),
        "flags": list(CFLAGS) + ["-shared"],
        "sources": {p.name: _sha256_file(p) for p in sources + [directory / h for h in headers]},
        "library": library.name,
        "library_sha256": _sha256_file(library),
        "functions": specs,
    }
    if extra:
        entry.update(extra)
    manifest = read_manifest(directory)
    _prune_stale(directory, manifest)
    manifest["libraries"][prefix] = entry
    _write_manifest(directory, manifest)
    return entry


def _prune_stale(directory: Path, manifest: dict) -> None:
    """Drop entries (and their files) built from an older description: they
    can never load again, and leaving them would only mislead."""
    for prefix, entry in list(manifest["libraries"].items()):
        try:
            current = description_hash(entry["kind"], entry["parameters"])
        except (KeyError, TypeError):
            current = None
        if current != entry.get("description_hash"):
            for name in list(entry.get("sources", {})) + [entry.get("library", "")]:
                if name:
                    (directory / name).unlink(missing_ok=True)
            del manifest["libraries"][prefix]


def build_arm(params: ArmParams | None = None, directory: Path | None = None, cc: str = "gcc") -> dict:
    """Describe, generate and build the arm model for ``params``.

    This is what ``make codegen`` runs for the paper's parameters; call it for
    other parameters, then ``Arm(params, directory=...)`` loads the result.
    """
    from .symbolic import build_functions

    params = params or ArmParams()
    prefix = arm_prefix(params)
    functions = build_functions(params, prefix)
    exposed = {k: functions[k] for k in EXPOSED_ARM_FUNCTIONS}
    return generate_library(prefix, "arm", params.to_dict(), exposed, directory, cc)


# The functions compiled into an arm library (energy and the energy-based
# Lagrangian are oracles for tests and stay symbolic).
EXPOSED_ARM_FUNCTIONS = ("forward_dynamics", "step", "plant_step", "linearize", "inverse_dynamics", "lagrange")


def load_library(prefix: str, kind: str, parameters: dict, directory: Path | None = None):
    """Load a generated library after checking it against the manifest.

    Raises
    ------
    GeneratedCodeError
        If the manifest, the entry, a source or the library is missing, or
        any recorded hash or version differs from what is asked for now.
    """
    directory = Path(directory) if directory is not None else default_directory()
    hint = "run `make codegen`" + ("" if kind != "arm" or parameters == ArmParams().to_dict()
                                   else " or robotmpc.codegen.build_arm(params, directory)")
    if not (directory / "manifest.json").exists():
        raise GeneratedCodeError(f"no generated code in {directory} (manifest.json missing): {hint}")
    manifest = read_manifest(directory)
    entry = manifest["libraries"].get(prefix)
    expected = description_hash(kind, parameters)
    if entry is None:
        known = sorted(manifest["libraries"])
        raise GeneratedCodeError(
            f"no generated {kind} library {prefix} for these parameters in {directory} "
            f"(manifest has {known}); the description or parameters changed since the last build: {hint}"
        )
    if entry["description_hash"] != expected or entry["parameters"] != parameters:
        raise GeneratedCodeError(f"{prefix} in {directory} was generated from another description or parameters: {hint}")
    if entry["casadi_version"] != ca.__version__:
        raise GeneratedCodeError(
            f"{prefix} was generated with CasADi {entry['casadi_version']}, this is {ca.__version__}: {hint}"
        )
    for name, digest in entry["sources"].items():
        path = directory / name
        if not path.exists() or _sha256_file(path) != digest:
            raise GeneratedCodeError(f"generated source {path} is missing or edited since the build: {hint}")
    library = directory / entry["library"]
    if not library.exists():
        raise GeneratedCodeError(f"shared object {library} is missing (it is built, never committed): {hint}")
    if _sha256_file(library) != entry["library_sha256"]:
        raise GeneratedCodeError(f"shared object {library} does not match the manifest (rebuilt by hand?): {hint}")
    lib = ctypes.CDLL(str(library))
    getter = getattr(lib, f"{prefix}_description_hash")
    getter.restype = ctypes.c_char_p
    if getter().decode() != expected:
        raise GeneratedCodeError(f"{library} embeds another description hash: {hint}")
    spec_getter = getattr(lib, f"{prefix}_spec_hash")
    spec_getter.restype = ctypes.c_char_p
    if spec_getter().decode() != _spec_hash(entry["functions"]):
        raise GeneratedCodeError(f"the function shapes in {directory / 'manifest.json'} were edited since {library} "
                                 f"was built: {hint}")
    return lib, entry


def linalg_parameters() -> dict:
    """What the controller pipeline's generated code is specialised on."""
    from . import linalg_symbolic as ls

    return {"doubling_steps": ls.DOUBLING_STEPS, "prediction_block": ls.PREDICTION_BLOCK}


def linalg_prefix() -> str:
    return "linalg_" + description_hash("linalg", linalg_parameters())[:12]


def build_linalg(directory: Path | None = None, cc: str = "gcc") -> dict:
    """Describe, generate and build the controllers' per-cycle linear algebra
    (Riccati gains, cost matrix, horizon prediction)."""
    from .linalg_symbolic import build_functions

    prefix = linalg_prefix()
    return generate_library(prefix, "linalg", linalg_parameters(), build_functions(prefix), directory, cc)


# What `make codegen` builds, by label.
BUILDERS = {"arm (paper parameters)": build_arm, "controller linear algebra": build_linalg}
