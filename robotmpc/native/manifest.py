"""The manifest of generated code: where it lives, what it records, and the load-time guard.

`robotmpc.native.model_codegen` describes, generates and builds; this module is the
*load* stage. `load_library` refuses any generated library that does not
match its manifest entry and what is asked for now -- a missing or damaged
manifest or entry, another description, parameters or CasADi version, a
missing or edited source, a missing, rebuilt, foreign or truncated shared
object, one whose embedded hashes differ -- with a `GeneratedCodeError`
whose one-line message names the file and says what to do. Every check runs
on the bytes *before* the object is mapped (dlopen, with
`robotmpc.native.shared_object.check_shared_object`), so a foreign object never runs its
initialisers and a truncated one is refused rather than killing the process
with SIGBUS, even with its SHA-256 rewritten in the manifest. A refusal
changes no file.

It is kept apart from `robotmpc.native.model_codegen` on purpose: the text of the
describing modules (model_codegen.py among them, which writes the C wrapper) goes
into the description hash, so an edit there invalidates every build; the
guard does not define what the C computes and can change without a rebuild.
"""

from __future__ import annotations

import ctypes
import json
import os
import stat
import tempfile
from pathlib import Path, PurePosixPath

import casadi as ca

from ..model.params import ArmParams

# sha256_file and REPO_ROOT are re-exported: the generators and the benchmarks import them from here.
from .description import _sha256_bytes, description_hash, sha256_file, spec_hash  # noqa: F401
from .errors import DamagedManifestError, GeneratedCodeError, MissingSymbolError, NotBuiltError, UnusableFileError
from .paths import REPO_ROOT, default_directory  # noqa: F401
from .shared_object import GuardedLibrary, SharedObjectError, check_shared_object

MANIFEST_SCHEMA = "robotmpc.generated/1"


_KINDS = {stat.S_IFDIR: "directory", stat.S_IFIFO: "named pipe", stat.S_IFSOCK: "socket"}
_KINDS |= {stat.S_IFCHR: "character device", stat.S_IFBLK: "block device"}


def read_file(path: Path, what: str, todo: str) -> bytes | None:
    """The bytes of a regular file, or None if there is none.

    Parameters
    ----------
    path : Path
    what, todo : str
        What the file is ("shared object") and what to do once it is fixed,
        for the message.

    Raises
    ------
    UnusableFileError
        If something other than a regular file is there (a directory, a
        pipe: it is not opened), or it cannot be read (permissions).
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise UnusableFileError(f"{what} {path} cannot be examined ({exc.strerror}): fix that, then {todo}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = _KINDS.get(stat.S_IFMT(st.st_mode), "special file")
        raise UnusableFileError(f"{what} {path} is a {kind}, not a file: remove it, then {todo}")
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except PermissionError:
        raise UnusableFileError(
            f"{what} {path} is not readable by this user (mode {stat.S_IMODE(st.st_mode):#o}, owner uid "
            f"{st.st_uid}): make it readable (chmod a+r) or remove it, then {todo}"
        ) from None
    except OSError as exc:
        raise UnusableFileError(f"{what} {path} cannot be read ({exc.strerror}): fix that, then {todo}") from None


_REBUILD = 'run `robotmpc codegen` (`make codegen` in a checkout), or load with build="auto"'
_SET_ASIDE = '`robotmpc codegen` or build="auto" set it aside (manifest.json.damaged) and rebuild'


def read_manifest(directory: Path) -> dict:
    """The manifest of ``directory`` (an empty one if there is none).

    Raises
    ------
    DamagedManifestError
        If it is not valid JSON, has another schema, or its libraries are not
        a mapping of entries.
    UnusableFileError
        If it is not a readable file.
    """
    path = Path(directory) / "manifest.json"
    raw = read_file(path, "manifest", _REBUILD)
    if raw is None:
        return {"schema": MANIFEST_SCHEMA, "libraries": {}}
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        reason = "empty" if not raw.strip() else f"not valid JSON, truncated or corrupt: {exc}"
        raise DamagedManifestError(f"{path} is damaged ({reason}); {_SET_ASIDE}") from None
    if not isinstance(data, dict):
        raise DamagedManifestError(f"{path} is damaged (not a JSON object); {_SET_ASIDE}")
    if data.get("schema") != MANIFEST_SCHEMA:
        raise DamagedManifestError(
            f"{path} has schema {data.get('schema')!r}, expected {MANIFEST_SCHEMA!r}; run `make codegen` "
            f'(it and build="auto" set it aside as manifest.json.damaged and rebuild)'
        )
    libraries = data.get("libraries")
    if not isinstance(libraries, dict) or not all(isinstance(e, dict) for e in libraries.values()):
        raise DamagedManifestError(f"{path} is damaged (its libraries are not a mapping of entries); {_SET_ASIDE}")
    return data


def _umask() -> int:
    try:
        return int(next(n for n in Path("/proc/self/status").read_text().split("\n") if n[:6] == "Umask:")[6:], 8)
    except (OSError, ValueError, StopIteration):
        return 0o022


def write_manifest(directory: Path, manifest: dict) -> None:
    """Write ``manifest`` atomically, readable as any file the user creates
    (mkstemp's 0600 would hide it from the other users of a shared build)."""
    path = Path(directory) / "manifest.json"
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".manifest.")
    with os.fdopen(fd, "w") as fh:
        os.fchmod(fh.fileno(), 0o666 & ~_umask())
        json.dump(manifest, fh, indent=2, sort_keys=True)
        fh.write("\n")
    os.replace(tmp, path)


def _safe_name(name) -> bool:
    """A relative path inside the generated directory (never absolute, no ``..``)."""
    if not isinstance(name, str) or not name or "\0" in name or "\\" in name:
        return False
    p = PurePosixPath(name)
    return not p.is_absolute() and ".." not in p.parts


def prune_stale(directory: Path, manifest: dict) -> None:
    """Drop entries (and their files) built from an older description, or
    too damaged to say what they were built from: they can never load again,
    and leaving them would only mislead. Only file names inside ``directory``
    are removed, whatever a damaged entry says."""
    for prefix, entry in list(manifest["libraries"].items()):
        try:
            current = description_hash(entry["kind"], entry["parameters"])
        except (KeyError, TypeError, ValueError):
            current = None
        if not isinstance(entry, dict) or current != entry.get("description_hash"):
            entry = entry if isinstance(entry, dict) else {}
            sources = entry.get("sources")
            for name in [*(sources if isinstance(sources, dict) else ()), entry.get("library")]:
                if _safe_name(name) and (directory / name).is_file():
                    (directory / name).unlink()
            del manifest["libraries"][prefix]


# The fields `load_library` reads from an entry, with their types.
_ENTRY_FIELDS = {"kind": str, "description_hash": str, "parameters": dict, "casadi_version": str}
_ENTRY_FIELDS |= {"sources": dict, "library": str, "library_sha256": str, "functions": dict}


def _hint(kind: str, parameters: dict) -> str:
    hint = _REBUILD + (
        ""
        if kind != "arm" or parameters == ArmParams().to_dict()
        else " or robotmpc.native.model_codegen.build_arm(params, directory)"
    )
    if kind == "robot":
        hint += " (it builds the bundled robots; a URDF of your own: robotmpc.native.model_codegen.build_arm(robot, directory))"
    if kind == "cycle":
        hint += (
            " (it builds the paper arm's cycle in the paper's layout and with the soft policy), or for "
            "this arm and layout robotmpc.native.cycle_codegen.build_cycle(arm.params, config, directory)"
        )
    return hint


def _entry_problem(prefix: str, entry: dict) -> str | None:
    """What is wrong with the fields of an entry, or None."""
    for field, typ in _ENTRY_FIELDS.items():
        if field not in entry:
            return f"it lacks the field {field!r}"
        if not isinstance(entry[field], typ):
            return f"its {field!r} is a {type(entry[field]).__name__}, not a {typ.__name__}"
    if entry["library"] != f"lib{prefix}.so":
        return f"its library is {entry['library']!r}, not lib{prefix}.so"
    bad = [n for n, d in entry["sources"].items() if not _safe_name(n) or not isinstance(d, str)]
    if bad:
        return f"its source {bad[0]!r} is not a file name inside the directory with a digest"
    if not all(isinstance(f, dict) for f in entry["functions"].values()):
        return "a function spec is not a mapping"
    return None


def required_symbols(prefix: str, entry: dict) -> set[str]:
    """The functions a library must export for its manifest entry: the hash
    getters, each function's flat entry point, each QP instance's symbols."""
    names = {f"{prefix}_description_hash", f"{prefix}_spec_hash"}
    for spec in entry["functions"].values():
        if isinstance(spec.get("flat_symbol"), str):
            names.add(spec["flat_symbol"])
        if isinstance(spec.get("symbols"), dict):
            names.update(s for s in spec["symbols"].values() if isinstance(s, str))
    return names


def _getter(lib, name: str) -> str:
    fn = lib[name]
    fn.argtypes, fn.restype = [], ctypes.c_char_p
    return (fn() or b"").decode("ascii", "replace")


def load_library(prefix: str, kind: str, parameters: dict, directory: Path | None = None):
    """Load a generated library after checking it against the manifest.

    Everything is checked before the object is mapped (the entry's fields,
    hashes and versions, each file's SHA-256, the object's ELF structure,
    exported functions and embedded hashes), then its hash getters are
    called. A refusal changes no file.

    Parameters
    ----------
    prefix : str
        The library's symbol prefix (its manifest key).
    kind : str
        "arm", "linalg", "cycle" or "qp".
    parameters : dict
        What it is specialised on, as recorded in the manifest.
    directory : path, optional
        The generated-code directory (default: `default_directory`).

    Returns
    -------
    (GuardedLibrary, dict)
        The library (a `ctypes.CDLL` raising `MissingSymbolError` for a
        symbol it lacks) and its manifest entry.

    Raises
    ------
    NotBuiltError
        If there is no manifest or no entry for ``prefix``.
    DamagedManifestError
        If the manifest is unreadable as one (invalid JSON, another schema).
    UnusableFileError
        If a file is not a regular, readable file.
    GeneratedCodeError
        If the entry lacks a field or has one of the wrong type, a source or
        the library is missing, any recorded hash or version differs from
        what is asked for now, or the object is not this library (foreign,
        truncated, another machine's, lacking a function).
    """
    directory = Path(directory) if directory is not None else default_directory()
    hint = _hint(kind, parameters)
    path = directory / "manifest.json"
    if not os.path.lexists(path):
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
    problem = _entry_problem(prefix, entry)
    if problem is not None:
        raise GeneratedCodeError(f"the entry {prefix} in {path} is damaged ({problem}): {hint}")
    if entry["description_hash"] != expected or entry["parameters"] != parameters:
        raise GeneratedCodeError(
            f"{prefix} in {directory} was generated from another description or parameters: {hint}"
        )
    if entry["casadi_version"] != ca.__version__:
        raise GeneratedCodeError(
            f"{prefix} was generated with CasADi {entry['casadi_version']}, this is {ca.__version__}: {hint}"
        )
    for name, digest in entry["sources"].items():
        data = read_file(directory / name, "generated source", hint)
        if data is None or _sha256_bytes(data) != digest:
            raise GeneratedCodeError(
                f"generated source {directory / name} is missing or edited since the build: {hint}"
            )
    library = directory / entry["library"]
    data = read_file(library, "shared object", hint)
    if data is None:
        raise GeneratedCodeError(f"shared object {library} is missing (it is built, never committed): {hint}")
    if _sha256_bytes(data) != entry["library_sha256"]:
        raise GeneratedCodeError(f"shared object {library} does not match the manifest (rebuilt by hand?): {hint}")
    foreign = (
        f"so it is not the library {prefix} its manifest entry describes (foreign, damaged, or its SHA-256 "
        f"rewritten): delete it and {hint}"
    )
    try:
        exported = check_shared_object(data, (f"{prefix}_description_hash", f"{prefix}_spec_hash"))
    except SharedObjectError as exc:
        raise GeneratedCodeError(f"shared object {library} {exc}, {foreign}") from None
    specs = spec_hash(entry["functions"])
    shapes_edited = f"the function shapes in {path} were edited since {library} was built: {hint}"
    if expected.encode() not in data:
        raise GeneratedCodeError(f"{library} embeds another description hash: {hint}")
    if specs.encode() not in data:
        raise GeneratedCodeError(shapes_edited)
    missing = sorted(required_symbols(prefix, entry) - exported)
    if missing:
        raise GeneratedCodeError(f"shared object {library} does not export {missing[0]}, {foreign}")
    if read_file(library, "shared object", hint) != data:
        raise GeneratedCodeError(f"shared object {library} changed while it was being checked: load it again")
    try:
        lib = GuardedLibrary(
            str(library), lambda name: MissingSymbolError(f"{library} has no symbol {name}: delete it and {hint}")
        )
    except OSError as exc:
        raise GeneratedCodeError(f"shared object {library} cannot be loaded ({exc}): delete it and {hint}") from None
    if _getter(lib, f"{prefix}_description_hash") != expected:
        raise GeneratedCodeError(f"{library} embeds another description hash: {hint}")
    if _getter(lib, f"{prefix}_spec_hash") != specs:
        raise GeneratedCodeError(shapes_edited)
    return lib, entry
