"""Every library robotmpc builds, built at once (`robotmpc codegen`, `make codegen`).

The generators each list what they build (``BUILDERS``); this module sits
above them and `robotmpc.build.locate`, which loads and builds one library
on first use and imports no generator.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from ..model.robot import Robot
from ..problem.config import ControllerConfig
from . import codegen, cycle_codegen, qp_codegen
from .locate import _compiler_check, _prepare, generated_directory


def build_all(
    directory: str | Path | None = None,
    cc: str = "gcc",
    report: Callable[[str], None] | None = None,
    robots: Iterable[Robot] = (),
    robot_cycles: Iterable[Robot] = (),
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
        Called with one line per library built.
    robots : iterable of Robot
        Robots whose models to build too (`robotmpc codegen` passes the
        bundled ones, `robotmpc.robots`).
    robot_cycles : iterable of Robot
        Robots whose controllers' linear algebra and C cycle (in the paper's
        layout: horizon 50, saturate policy, no state bounds) to build too.
    """
    from filelock import FileLock

    d, _ = generated_directory(directory)
    d.mkdir(parents=True, exist_ok=True)
    _compiler_check(cc)
    with FileLock(str(d / ".robotmpc-build.lock")):
        _prepare(d)
        builders = {**codegen.BUILDERS, **qp_codegen.BUILDERS, **cycle_codegen.BUILDERS}
        for robot in robots:
            builders[f"robot {robot.name!r} ({robot.nq} joints)"] = functools.partial(codegen.build_arm, robot)
        for robot in robot_cycles:
            builders[f"controller linear algebra ({robot.nx} states)"] = functools.partial(
                codegen.build_linalg, nx=robot.nx, nu=robot.nu
            )
            config = ControllerConfig.for_robot(robot)
            builders[f"control cycle in C ({robot.name!r}, paper layout)"] = functools.partial(
                cycle_codegen.build_cycle, robot, config
            )
        for label, build in builders.items():
            t0 = time.perf_counter()
            entry = build(directory=d, cc=cc)
            if report is not None:
                report(
                    f"{label}: {entry['library']} ({len(entry['functions'])} functions) in "
                    f"{time.perf_counter() - t0:.1f} s"
                )
    return d
