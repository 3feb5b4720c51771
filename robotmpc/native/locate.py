"""Where the generated code lives, and its build on first use.

Resolution order of the generated-code directory (`generated_directory`):

1. the ``directory=`` argument;
2. ``$ROBOTMPC_GENERATED_DIR``;
3. the checkout's ``generated/`` when robotmpc runs from a source tree
   (a ``pyproject.toml`` and ``scripts/generate.py`` beside the package);
4. the per-user cache, ``platformdirs.user_cache_dir("robotmpc")/<key>``,
   one subdirectory per description (`cache_key`: the describing modules,
   the CasADi and OSQP versions), so two robotmpc versions never share a
   build.

`load_or_build` is the loader every compiled object goes through: it loads
the library through the manifest's guard (`robotmpc.native.manifest.load_library`)
and, when there is no valid build and ``build="auto"`` (the default), builds
it -- the same describe -> generate -> build -> manifest path as
``robotmpc codegen`` -- under a file lock in that directory, so that two
processes starting at once build once and neither reads a half-written
object, and logs a line before it starts, with what it builds and an
estimate of how long that takes (`estimate_build_seconds`), and one after,
with the time it took, which it records in the library's manifest entry
(``build_seconds``) for the estimates of later builds. A stale
or foreign object is never used: under ``"auto"`` it is rebuilt (logged),
under ``"never"`` (for real-time deployments that must not compile at start)
it is refused with the guard's error; a library that is not built at all is
refused naming it (whose, for which controller) and the ``robotmpc codegen``
command that builds it (`never_built_message`, `codegen_command`). A failed
build names the compiler.

Damage, under ``"auto"``: a missing, truncated, empty, edited, foreign or
another machine's object, a missing or edited source, an entry lacking a
field is rebuilt; a damaged manifest (invalid JSON, another schema) is set
aside as ``manifest.json.damaged`` and rebuilt; a directory or an unreadable
file where a file of the build belongs (`robotmpc.native.manifest.UnusableFileError`)
is refused, since no build could replace it. A build also removes the
leftovers of builds killed in that directory (`remove_leftovers`).
"""

from __future__ import annotations

import logging
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path

# Re-exported: the resolution order lives in `robotmpc.native.paths`.
from .paths import REPO_ROOT, cache_directory, cache_key, checkout_root, default_directory, generated_directory  # noqa: F401

BUILD_POLICIES = ("auto", "never")
# A build's temporary files older than this are leftovers of a killed build.
LEFTOVER_AGE_S = 3600.0
_log = logging.getLogger("robotmpc")


def check_build_policy(build: str) -> str:
    """``build`` if it is one of `BUILD_POLICIES`, else a ValueError.

    Parameters
    ----------
    build : str
        ``"auto"`` or ``"never"``.
    """
    if build not in BUILD_POLICIES:
        raise ValueError(f"build must be one of {BUILD_POLICIES}, got {build!r}")
    return build


# The estimates and names of builds live in `robotmpc.native.build_times`; re-exported.
from .build_times import (  # noqa: E402, F401
    BUILD_SECONDS_TABLE,
    Build,
    Estimate,
    _recorders,
    _recorders_lock,
    estimate_build_seconds,
    library_name,
    library_size,
    record_build_seconds,
    recording_builds,
)


def _compiler_check(cc: str) -> None:
    if shutil.which(cc) is None:
        raise BuildError(
            f"building the generated C needs a C compiler: looked for {cc!r} on PATH and found none "
            f"(install gcc, or set $CC to one), or use a directory that holds a build "
            f"($ROBOTMPC_GENERATED_DIR)"
        )


class BuildError(RuntimeError):
    """A first-use build that could not run (no compiler, a failed compile)."""


def load_or_build(
    prefix: str,
    kind: str,
    parameters: dict,
    directory: str | Path | None,
    build: str,
    builder: Callable[[Path, str], object] | None,
    what: str,
):
    """Load a generated library, building it first when allowed.

    Parameters
    ----------
    prefix, kind, parameters
        As `robotmpc.native.manifest.load_library`.
    directory : path or None
        Resolved by `generated_directory`.
    build : {"auto", "never"}
    builder : callable or None
        ``builder(directory, cc)`` builds the library (None: this library is
        never built on first use, e.g. a controller layout ``robotmpc
        codegen`` does not build; the guard's error is raised as it is).
    what : str
        What is built, for the log lines (`library_name` adds whose it is).

    Returns
    -------
    (ctypes.CDLL, dict)
        The library and its manifest entry.
    """
    from filelock import FileLock

    from .manifest import GeneratedCodeError, NotBuiltError, UnusableFileError, load_library

    check_build_policy(build)
    d, origin = generated_directory(directory)
    try:
        return load_library(prefix, kind, parameters, d)
    except UnusableFileError:
        raise  # no build could replace it: a person must
    except NotBuiltError as exc:
        if builder is None:  # no command builds it either: the guard's words
            raise
        if build == "never":  # say which library, and the command that builds it
            raise NotBuiltError(never_built_message(prefix, kind, parameters, what, d, directory)) from None
        first = exc
    except GeneratedCodeError as exc:
        if build == "never" or builder is None:
            raise
        first = exc
    d.mkdir(parents=True, exist_ok=True)
    with FileLock(str(d / ".robotmpc-build.lock")):
        try:
            return load_library(prefix, kind, parameters, d)  # another process built it while we waited
        except UnusableFileError:
            raise
        except GeneratedCodeError:
            pass
        cc = os.environ.get("CC", "gcc")
        _compiler_check(cc)
        _prepare(d)
        name = library_name(kind, parameters, what)
        estimate = estimate_build_seconds(kind, library_size(kind, parameters), d)
        _log.warning("robotmpc: building %s into %s (%s)%s", name, d, origin, f": {estimate}" if estimate else "")
        t0 = time.perf_counter()
        try:
            builder(d, cc)
        except (OSError, RuntimeError) as exc:
            raise BuildError(f"building {name} into {d} with {cc!r} failed: {exc}") from exc
        seconds = time.perf_counter() - t0
        record_build_seconds(d, prefix, seconds)
        reason = (
            "no build was there" if type(first).__name__ == "NotBuiltError" else f"the build there was refused: {first}"
        )
        _log.warning("robotmpc: built %s into %s (%s) in %.1f s (first use: %s)", name, d, origin, seconds, reason)
        with _recorders_lock:
            for builds in _recorders:
                builds.append(Build(name, d, seconds))
    return load_library(prefix, kind, parameters, d)


# The discretisation a `robotmpc codegen --robot` command states when it is not
# the default, and the default gravity (no option sets another).
_DISCRETISATION = {"dt": ("--dt", 0.01), "substeps": ("--substeps", 8), "plant_substeps": ("--plant-substeps", 16)}
_GRAVITY = [0.0, 0.0, -9.81]
# The bundled robots' files (robotmpc.robots, a layer above: read, not imported).
_BUNDLED_DATA = Path(__file__).resolve().parents[1] / "robots" / "data"


def _robot_options(arm: dict) -> str | None:
    """``--robot ...`` of the `robotmpc codegen` command that builds robot
    ``arm``'s libraries (its `Robot.to_dict`), or None if none can."""
    import hashlib

    if list(arm.get("gravity", _GRAVITY)) != _GRAVITY:
        return None
    name = str(arm.get("name", ""))
    bundled = _BUNDLED_DATA / f"{name}.urdf"
    try:
        is_bundled = bundled.is_file() and hashlib.sha256(bundled.read_bytes()).hexdigest() == arm["source_sha256"]
    except (OSError, KeyError):
        is_bundled = False
    if is_bundled:  # the bundled file (robotmpc.robots.load(name) asks for its own chain)
        words = [f"--robot {name}"]
    else:  # the Robot does not keep its file's path: the user knows it
        words = [f"--robot <URDF of robot {name!r}>", "--joints " + ",".join(j["name"] for j in arm["joints"])]
        if arm.get("locked"):
            words.append("--locked " + ",".join(f"{joint}={float(v)!r}" for joint, v in arm["locked"]))
    for key, (flag, default) in _DISCRETISATION.items():
        if key in arm and arm[key] != default:
            words.append(f"{flag} {arm[key]!r}")
    return " ".join(words)


def codegen_command(kind: str, parameters: dict, directory: Path | None = None) -> str | None:
    """The ``robotmpc codegen`` command that builds the library of ``kind``
    and ``parameters`` (as the manifest records them), or None when no
    command does (the paper arm with parameters of one's own, a gravity of
    one's own: a load with ``build="auto"`` builds those).

    Parameters
    ----------
    kind : str
        The manifest's kind ("arm", "robot", "linalg", "cycle").
    parameters : dict
        The library's parameters.
    directory : Path, optional
        The generated-code directory the caller asked for (None: the
        default, which the command resolves alike).

    Returns
    -------
    str or None
        E.g. ``"robotmpc codegen --robot panda --policies soft"``.
    """
    from ..model.params import ArmParams

    where = f" --dir {directory}" if directory is not None else ""
    try:
        if kind == "linalg":
            if (parameters["nx"], parameters["nu"]) == (4, 2):
                return f"robotmpc codegen{where}"
            n = parameters["nu"]
            return f"robotmpc codegen --robot ROBOT{where} (ROBOT: any robot of {n} joints, bundled or a URDF)"
        arm = parameters["arm"] if kind == "cycle" else parameters
        if "joints" not in arm:  # the paper arm's hand-written model: robotmpc codegen builds the paper's
            return f"robotmpc codegen{where}" if arm == ArmParams().to_dict() else None
        options = _robot_options(arm)
        if options is None:
            return None
        if kind == "cycle":
            lay = parameters["layout"]
            policy = lay["policy"] + ("-constrained" if lay.get("rollout_scope") == "constrained" else "")
            options += "" if policy == "saturate" else f" --policies {policy}"
        return f"robotmpc codegen {options}{where}"
    except (KeyError, TypeError):
        return None


def never_built_message(
    prefix: str, kind: str, parameters: dict, what: str, resolved: Path, directory: Path | None
) -> str:
    """What ``build="never"`` says of a library that is not built: which
    library (whose, for which controller), and the command that builds it.

    Parameters
    ----------
    prefix, kind, parameters, what
        As `load_or_build` takes them.
    resolved : Path
        The generated-code directory looked in.
    directory : Path or None
        The one the caller asked for (None: the default).

    Returns
    -------
    str
    """
    import re

    name = library_name(kind, parameters, what)
    asked = re.match(r"the control cycle in C \((lq|lm|lmt|mpc),", what)  # robotmpc.control.cycle_c's words
    if asked:
        name += f" for {asked.group(1).upper()}"
    if not os.path.lexists(Path(resolved) / "manifest.json"):
        head = f"no generated code in {resolved} (manifest.json missing): {name} is not built"
    else:
        head = f"no generated {kind} library {prefix} for these parameters in {resolved}: {name} is not built"
    command = codegen_command(kind, parameters, directory)
    if command is None:
        return f'{head}; no robotmpc codegen command builds it: load it once with build="auto"'
    return f"{head}; build it with: {command}"


def set_aside_damaged(directory: Path) -> Path | None:
    """Rename a damaged manifest.json to manifest.json.damaged (replacing an
    older one) so that a build can write a new one; the libraries it listed
    are then unlisted and rebuilt when asked for. Call it under the build lock.

    Parameters
    ----------
    directory : Path
        The generated-code directory.

    Returns
    -------
    Path or None
        Where it went, or None when the manifest is readable (or absent).
    """
    from .manifest import DamagedManifestError, read_manifest

    try:
        read_manifest(directory)
    except DamagedManifestError:
        aside = Path(directory) / "manifest.json.damaged"
        os.replace(Path(directory) / "manifest.json", aside)
        return aside
    return None


def remove_leftovers(directory: Path, age_s: float = LEFTOVER_AGE_S) -> list[Path]:
    """Remove what builds killed in ``directory`` left behind: the compile's
    temporary directories (``tmp*`` holding only objects and a half-linked
    library, `robotmpc.native.model_codegen.compile_library`) and the manifest's temporary
    files (``.manifest.*``), untouched for ``age_s`` seconds (so a build still
    running, even one not under the lock, keeps its own). Call it under the
    build lock. Nothing else is touched; they are never loaded either way.

    Parameters
    ----------
    directory : Path
        The generated-code directory.
    age_s : float
        How long a leftover must have been untouched [s].

    Returns
    -------
    list of Path
        What was removed.
    """
    removed = []
    cutoff = time.time() - age_s
    for path in sorted(Path(directory).glob("tmp*")) + sorted(Path(directory).glob(".manifest.*")):
        try:
            if path.is_symlink() or path.lstat().st_mtime > cutoff:
                continue
            if path.is_dir():
                inside = list(path.iterdir())
                if not all(p.is_file() and not p.is_symlink() and p.suffix in (".o", ".so") for p in inside):
                    continue
                if any(p.lstat().st_mtime > cutoff for p in inside):
                    continue
                for p in inside:
                    p.unlink()
                path.rmdir()
            elif path.name.startswith(".manifest.") and path.is_file():
                path.unlink()
            else:
                continue
        except OSError:
            continue  # removed meanwhile, or not ours to remove
        removed.append(path)
    return removed


def _prepare(d: Path) -> None:
    """Under the build lock, before a build: a damaged manifest set aside, a
    killed build's leftovers removed, each logged."""
    aside = set_aside_damaged(d)
    if aside is not None:
        _log.warning("robotmpc: set the damaged manifest of %s aside as %s; rebuilding what is asked for", d, aside)
    removed = remove_leftovers(d)
    if removed:
        _log.warning("robotmpc: removed %d leftovers of killed builds from %s", len(removed), d)
