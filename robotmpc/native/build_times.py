"""How long a build takes, and what it is called: the first-use build's
estimates and its log lines' names (`robotmpc.native.locate` says them).

`estimate_build_seconds` prefers the median of this machine's earlier
builds of the same kind and size (the ``build_seconds`` each build records
in its manifest entry, `record_build_seconds`), read from the build's
directory and the other per-user cache directories; else the measured
`BUILD_SECONDS_TABLE`, scaled by how this machine's recorded builds compare
with it; else the table as it is. `library_name` words a library for a user;
`recording_builds` lets a caller time its own work apart from any build.
"""

from __future__ import annotations

import contextlib
import json
import math
import statistics
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

# What a build of each kind of library took [s], by its size (the arm's
# number of states: the paper arm 4, the UR5 12, the Panda 14; for a QP
# library its number of interpolation parameters, 1 for LM, 2 for LMT):
# describe, generate and compile, each builder timed alone with
# time.perf_counter into an empty directory, one after the other, on the
# 2-core AMD EPYC this repository is developed on (gcc 12.2 -O2, CasADi
# 3.8.2, other jobs sharing the cores; 17 December 2026). Between two sizes
# a power law; the linear algebra of 4 states is the slow one (it solves its
# Stein equations directly, `robotmpc.model.linalg_algorithms.direct_stein`).
# The estimates prefer this machine's own recorded builds
# (`estimate_build_seconds`).
BUILD_SECONDS_TABLE: dict[str, dict[int, float]] = {
    "arm": {4: 4.2},
    "robot": {4: 4.1, 12: 7.6, 14: 15.5},
    "linalg": {4: 43.2, 12: 9.7, 14: 9.0},
    "cycle": {4: 13.8, 12: 24.9, 14: 36.0},
    "qp": {1: 3.5, 2: 3.9},
}
# How many other per-user cache directories (other robotmpc versions) to read
# recorded build times from, newest first.
_OTHER_CACHES = 8


def library_size(kind: str, parameters: dict) -> int | None:
    """The size a build's time is tabled by: the arm's number of states for
    an arm, robot, linear-algebra or cycle library, the number of
    interpolation parameters for a QP library; None if it cannot be told.

    Parameters
    ----------
    kind : str
        The manifest's kind.
    parameters : dict
        The library's parameters, as recorded in the manifest.
    """
    try:
        if kind == "arm":
            return 4
        if kind == "robot":
            return 2 * len(parameters["joints"])
        if kind == "linalg":
            return int(parameters["nx"])
        if kind == "cycle":
            arm = parameters["arm"]
            return 2 * len(arm["joints"]) if "joints" in arm else 4
        if kind == "qp":
            return int(parameters["n_params"])
    except (KeyError, TypeError, ValueError):
        pass
    return None


def _tabled(kind: str, size: int) -> float | None:
    """`BUILD_SECONDS_TABLE`'s time for ``kind`` at ``size``: the entry, or a
    power law through the two nearest entries (log-log), or None."""
    table = BUILD_SECONDS_TABLE.get(kind)
    if not table or size is None or size <= 0:
        return None
    if size in table:
        return table[size]
    points = sorted(table.items(), key=lambda p: (abs(math.log(p[0] / size)), p[0]))[:2]
    if len(points) < 2:
        return None  # one measured size: no honest way to scale it
    (s0, t0), (s1, t1) = sorted(points)
    k = math.log(t1 / t0) / math.log(s1 / s0)
    return t0 * (size / s0) ** k


def _recorded_builds(directory: Path) -> list[tuple[str, int, float]]:
    """(kind, size, seconds) of every build recorded (``build_seconds``) in
    the manifest of ``directory`` and of the other per-user cache
    directories (other robotmpc versions on this machine). Unreadable
    manifests are passed over: this only informs an estimate."""
    import platformdirs

    manifests = [Path(directory) / "manifest.json"]
    try:
        others = [p for p in Path(platformdirs.user_cache_dir("robotmpc")).glob("*/manifest.json")]
        others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        others = []
    manifests += [p for p in others[:_OTHER_CACHES] if p.parent != Path(directory)]
    out = []
    for path in manifests:
        try:
            libraries = json.loads(path.read_text(encoding="utf-8")).get("libraries", {})
            entries = list(libraries.values())
        except (OSError, ValueError, AttributeError):
            continue
        for e in entries:
            seconds = e.get("build_seconds") if isinstance(e, dict) else None
            if not isinstance(seconds, int | float) or not math.isfinite(seconds) or seconds <= 0:
                continue
            size = library_size(e.get("kind"), e.get("parameters"))
            if size is not None:
                out.append((e["kind"], size, float(seconds)))
    return out


@dataclass(frozen=True)
class Estimate:
    """How long a build should take, and what says so.

    Attributes
    ----------
    seconds : float
    source : str
        ``"earlier builds here"`` (the median of this machine's recorded
        builds of this kind and size), ``"the measured table scaled to this
        machine's builds"`` (`BUILD_SECONDS_TABLE` times the median ratio of
        this machine's recorded builds to the table's) or ``"the measured
        table"``.
    """

    seconds: float
    source: str

    def __str__(self) -> str:
        n = max(1, round(float(f"{self.seconds:.2g}")))  # two significant digits: no false precision
        return f"about {n} s, going by {self.source}"


def estimate_build_seconds(kind: str, size: int | None, directory: str | Path) -> Estimate | None:
    """How long building a library of ``kind`` and ``size`` takes on this machine.

    In order: the median of the times recorded in the manifests of earlier
    builds on this machine (``build_seconds``, written after each build by
    `load_or_build` and `robotmpc.native.catalogue.build_all`; read from
    ``directory`` and the other per-user cache directories) of the same kind
    and size; else the measured table `BUILD_SECONDS_TABLE` (interpolated on
    a log-log scale between sizes) scaled by how much slower or faster this
    machine's recorded builds of other libraries were than the table; else
    the table as it is.

    Parameters
    ----------
    kind : str
        The manifest's kind ("arm", "robot", "linalg", "cycle", "qp").
    size : int or None
        As `library_size`.
    directory : path
        The generated-code directory the build goes into.

    Returns
    -------
    Estimate or None
        None when neither records nor the table know this kind and size.
    """
    if size is None:
        return None
    records = _recorded_builds(Path(directory))
    same = [t for k, n, t in records if k == kind and n == size]
    if same:
        return Estimate(statistics.median(same), "earlier builds here")
    tabled = _tabled(kind, size)
    if tabled is None:
        return None
    ratios = [t / ref for k, n, t in records if (ref := _tabled(k, n))]
    if ratios:
        return Estimate(tabled * statistics.median(ratios), "the measured table scaled to this machine's builds")
    return Estimate(tabled, "the measured table")


def record_build_seconds(directory: str | Path, prefix: str, seconds: float) -> None:
    """Write how long the build of ``prefix`` took into its manifest entry
    (``build_seconds``), for `estimate_build_seconds`. Call it under the
    build lock, right after the build; the guard does not read the field.

    Parameters
    ----------
    directory : path
        The generated-code directory.
    prefix : str
        The library's manifest key.
    seconds : float
        The build's wall time [s].
    """
    from .manifest import read_manifest, write_manifest

    manifest = read_manifest(Path(directory))
    entry = manifest["libraries"].get(prefix)
    if isinstance(entry, dict):
        entry["build_seconds"] = round(float(seconds), 2)
        write_manifest(Path(directory), manifest)


_BUNDLED_NAMES = {"paper": "the URDF paper arm", "panda": "the Panda", "ur5": "the UR5"}


def _owner(arm: dict) -> str:
    """Whose library, in words: "the paper arm", "the Panda", "robot 'x'"."""
    from ..model.params import ArmParams

    if "joints" in arm:
        name = arm.get("name")
        return _BUNDLED_NAMES.get(name, f"robot {name!r}")
    return "the paper arm" if arm == ArmParams().to_dict() else "two links, your parameters"


def _owned(owner: str, thing: str) -> str:
    return f"the {thing} of {owner}" if owner.startswith("robot ") else f"{owner}'s {thing}"


def library_name(kind: str, parameters: dict, what: str) -> str:
    """What a build makes, in a user's words, for the log lines: the
    caller's ``what`` with whose library it is and its layout added
    ("the arm's model (the paper arm)", "the Panda's model (7 joints)",
    "the paper arm's control cycle in C (N = 50, saturate policy)").

    Parameters
    ----------
    kind : str
    parameters : dict
        As recorded in the manifest.
    what : str
        The caller's words (kept whole when nothing is known to add).
    """
    try:
        if kind == "arm":
            return f"{what} ({_owner(parameters)})"
        if kind == "robot":
            return f"{_owned(_owner(parameters), 'model')} ({len(parameters['joints'])} joints)"
        if kind == "cycle":
            lay = parameters["layout"]
            policy = lay["policy"] + (f", {lay['rollout_scope']} scope" if lay.get("rollout_scope") else "")
            owner = _owner(parameters["arm"])
            if not owner.startswith(("the ", "robot ")):
                owner = "the two-link arm"
            return f"{_owned(owner, 'control cycle in C')} (N = {lay['horizon']}, {policy} policy)"
    except (KeyError, TypeError):
        pass
    return what


@dataclass(frozen=True)
class Build:
    """One library built on first use: what (`library_name`), where, in how long [s]."""

    what: str
    directory: Path
    seconds: float


_recorders: list[list[Build]] = []
_recorders_lock = threading.Lock()


@contextlib.contextmanager
def recording_builds() -> Iterator[list[Build]]:
    """``with recording_builds() as builds:``: every first-use build
    `load_or_build` runs in this process meanwhile is appended to ``builds``
    (a `Build`), so a caller can report its compile time apart from the
    time of its own work (``robotmpc simulate``)."""
    builds: list[Build] = []
    with _recorders_lock:
        _recorders.append(builds)
    try:
        yield builds
    finally:
        with _recorders_lock:
            _recorders.remove(builds)
