"""The manifest of generated code: where it lives, what it records, and the load-time guard.

`robotmpc.codegen` describes, generates and builds; this module is the
*load* stage. `load_library` refuses any generated library that does not
match its manifest entry and what is asked for now: a missing manifest or
entry, another description or parameters, another CasADi version, a missing
or edited source, a missing or rebuilt shared object, and a shared object
whose embedded description or shape hash differs from the manifest's.

It is kept apart from `robotmpc.codegen` on purpose: the text of the
describing modules (codegen.py among them, which writes the C wrapper) goes
into the description hash, so an edit there invalidates every build; the
guard does not define what the C computes and can change without a rebuild.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import tempfile
from pathlib import Path

import casadi as ca

from .params import ArmParams

MANIFEST_SCHEMA = "robotmpc.generated/1"
# Bump when the layout of the generated API changes.
FORMAT_VERSION = "1"
REPO_ROOT = Path(__file__).resolve().parents[1]
# Modules whose text defines what the generated code computes.
_DESCRIPTION_MODULES = ("symbolic.py", "params.py", "codegen.py")


class GeneratedCodeError(RuntimeError):
    """The compiled code is missing, stale, or does not match what was asked."""


class NotBuiltError(GeneratedCodeError):
    """No build at all for what was asked (no manifest, or no entry for these
    parameters): nothing stale was found, only nothing. The C backend of a
    controller runs the Python pipeline then (with a RuntimeWarning); a
    stale, edited or foreign build is always refused."""


def default_directory() -> Path:
    """Where generated code lives when no directory is given:
    $ROBOTMPC_GENERATED_DIR, the checkout's ``generated/``, or the per-user
    cache (`robotmpc.locate.generated_directory`)."""
    from .locate import generated_directory

    return generated_directory(None)[0]


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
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


# Extra description modules per kind of generated library (paths below robotmpc/).
_QP_SOURCES = ("qp_codegen.py", "qp_tracing.py", "qp_wrapper_c.py", "csrc/qp_polish.c", "controllers/qp.py")
_EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "linalg": ("linalg_symbolic.py",),
    "cycle": (
        "linalg_symbolic.py",
        "cycle_codegen.py",
        "cycle_header.py",
        "csrc/cycle_internal.h",
        "csrc/context.c",
        "csrc/cycle.c",
        "csrc/entry.c",
        "csrc/answer.c",
        "csrc/mpc.c",
        "controllers/mpc.py",
        *_QP_SOURCES,
    ),
    "qp": _QP_SOURCES,
}


def spec_hash(specs: dict) -> str:
    """SHA-256 of the manifest's function specs (symbols and shapes)."""
    return _sha256_bytes(json.dumps(specs, sort_keys=True).encode())


def read_manifest(directory: Path) -> dict:
    path = Path(directory) / "manifest.json"
    if not path.exists():
        return {"schema": MANIFEST_SCHEMA, "libraries": {}}
    data = json.loads(path.read_text())
    if data.get("schema") != MANIFEST_SCHEMA:
        raise GeneratedCodeError(
            f"{path} has schema {data.get('schema')!r}, expected {MANIFEST_SCHEMA!r}; run `make codegen`"
        )
    return data


def write_manifest(directory: Path, manifest: dict) -> None:
    path = Path(directory) / "manifest.json"
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".manifest.")
    with os.fdopen(fd, "w") as fh:
        json.dump(manifest, fh, indent=2, sort_keys=True)
        fh.write("\n")
    os.replace(tmp, path)


def prune_stale(directory: Path, manifest: dict) -> None:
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


def load_library(prefix: str, kind: str, parameters: dict, directory: Path | None = None):
    """Load a generated library after checking it against the manifest.

    Raises
    ------
    GeneratedCodeError
        If the manifest, the entry, a source or the library is missing, or
        any recorded hash or version differs from what is asked for now.
    """
    directory = Path(directory) if directory is not None else default_directory()
    hint = 'run `robotmpc codegen` (`make codegen` in a checkout), or load with build="auto"' + (
        ""
        if kind != "arm" or parameters == ArmParams().to_dict()
        else " or robotmpc.codegen.build_arm(params, directory)"
    )
    if kind == "cycle":
        hint += (
            " (it builds the paper arm's cycle in the paper's layout and with the soft policy), or for "
            "this arm and layout robotmpc.cycle_codegen.build_cycle(arm.params, config, directory)"
        )
    if not (directory / "manifest.json").exists():
        raise NotBuiltError(f"no generated code in {directory} (manifest.json missing): {hint}")
    manifest = read_manifest(directory)
    entry = manifest["libraries"].get(prefix)
    expected = description_hash(kind, parameters)
    if entry is None:
        known = sorted(manifest["libraries"])
        raise NotBuiltError(
            f"no generated {kind} library {prefix} for these parameters in {directory} "
            f"(manifest has {known}); the description or parameters changed since the last build: {hint}"
        )
    if entry["description_hash"] != expected or entry["parameters"] != parameters:
        raise GeneratedCodeError(
            f"{prefix} in {directory} was generated from another description or parameters: {hint}"
        )
    if entry["casadi_version"] != ca.__version__:
        raise GeneratedCodeError(
            f"{prefix} was generated with CasADi {entry['casadi_version']}, this is {ca.__version__}: {hint}"
        )
    for name, digest in entry["sources"].items():
        path = directory / name
        if not path.exists() or sha256_file(path) != digest:
            raise GeneratedCodeError(f"generated source {path} is missing or edited since the build: {hint}")
    library = directory / entry["library"]
    if not library.exists():
        raise GeneratedCodeError(f"shared object {library} is missing (it is built, never committed): {hint}")
    if sha256_file(library) != entry["library_sha256"]:
        raise GeneratedCodeError(f"shared object {library} does not match the manifest (rebuilt by hand?): {hint}")
    lib = ctypes.CDLL(str(library))
    getter = getattr(lib, f"{prefix}_description_hash")
    getter.restype = ctypes.c_char_p
    if getter().decode() != expected:
        raise GeneratedCodeError(f"{library} embeds another description hash: {hint}")
    spec_getter = getattr(lib, f"{prefix}_spec_hash")
    spec_getter.restype = ctypes.c_char_p
    if spec_getter().decode() != spec_hash(entry["functions"]):
        raise GeneratedCodeError(
            f"the function shapes in {directory / 'manifest.json'} were edited since {library} was built: {hint}"
        )
    return lib, entry
