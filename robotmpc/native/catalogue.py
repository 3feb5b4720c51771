"""Every library robotmpc builds, built at once (`robotmpc codegen`, `make codegen`).

The generators each list what they build (``BUILDERS``); this module sits
above them and `robotmpc.native.locate`, which loads and builds one library
on first use and imports no generator.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from ..model.robot import Robot
from ..problem.config import ControllerConfig
from . import cycle_codegen, model_codegen, qp_codegen
from .locate import _compiler_check, _prepare, estimate_build_seconds, generated_directory, record_build_seconds


def _kind_and_size(label: str) -> tuple[str, int | None]:
    """The manifest kind and size (`robotmpc.native.locate.library_size`) of
    the library a label of `build_all` names, for its time's estimate."""
    if label.startswith("QP"):
        return "qp", 2 if "LMT" in label else 1
    if label.startswith("control cycle"):
        return "cycle", 4  # the paper arm's; a robot's cycle is labelled with its robot (below)
    if label.startswith("controller linear algebra"):
        return "linalg", 4
    if label.startswith("arm"):
        return "arm", 4
    return "", None


def build_all(
    directory: str | Path | None = None,
    cc: str = "gcc",
    report: Callable[[str], None] | None = None,
    robots: Iterable[Robot] = (),
    robot_cycles: Iterable[Robot] = (),
    announce: Callable[[str], None] | None = None,
) -> Path:
    """Describe, generate and build every library ``robotmpc codegen`` (``make
    codegen``) builds into ``directory`` (resolved as `generated_directory`),
    under the same lock as first-use builds; returns the directory.

    Parameters
    ----------
    directory : path, optional
        Where to build (resolved as `generated_directory`).
    cc : str
        The C compiler.
    report : callable, optional
        Called with one line per library built, after it is built (with
        the time it took; the time is also recorded in its manifest entry,
        ``build_seconds``, for the estimates of later builds).
    robots : iterable of Robot
        Robots whose models to build too (`robotmpc codegen` passes the
        bundled ones, `robotmpc.robots`).
    robot_cycles : iterable of Robot
        Robots whose controllers' linear algebra and C cycle (in the paper's
        layout: horizon 50, saturate policy, no state bounds) to build too.
    announce : callable, optional
        Called with one line per library before its build starts: what it
        is, and how long it should take
        (`robotmpc.native.locate.estimate_build_seconds`).
    """
    from filelock import FileLock

    d, _ = generated_directory(directory)
    d.mkdir(parents=True, exist_ok=True)
    _compiler_check(cc)
    with FileLock(str(d / ".robotmpc-build.lock")):
        _prepare(d)
        builders = {**model_codegen.BUILDERS, **qp_codegen.BUILDERS, **cycle_codegen.BUILDERS}
        sizes = {label: _kind_and_size(label) for label in builders}
        for robot in robots:
            label = f"robot {robot.name!r} ({robot.nq} joints)"
            builders[label], sizes[label] = functools.partial(model_codegen.build_arm, robot), ("robot", robot.nx)
        for robot in robot_cycles:
            label = f"controller linear algebra ({robot.nx} states)"
            builders[label] = functools.partial(model_codegen.build_linalg, nx=robot.nx, nu=robot.nu)
            sizes[label] = ("linalg", robot.nx)
            config = ControllerConfig.for_robot(robot)
            label = f"control cycle in C ({robot.name!r}, paper layout)"
            builders[label] = functools.partial(cycle_codegen.build_cycle, robot, config)
            sizes[label] = ("cycle", robot.nx)
        for i, (label, build) in enumerate(builders.items(), 1):
            if announce is not None:
                estimate = estimate_build_seconds(*sizes[label], d)
                announce(f"[{i}/{len(builders)}] building {label}" + (f": {estimate}" if estimate else ""))
            t0 = time.perf_counter()
            entry = build(directory=d, cc=cc)
            seconds = time.perf_counter() - t0
            record_build_seconds(d, entry["library"][len("lib") : -len(".so")], seconds)
            if report is not None:
                report(f"{label}: {entry['library']} ({len(entry['functions'])} functions) in {seconds:.1f} s")
    return d
