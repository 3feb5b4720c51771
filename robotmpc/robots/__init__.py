"""The bundled robots: a URDF each, read and compiled like any user's.

================  =====  ====================================================
name              DoF    what
================  =====  ====================================================
``paper``         2      the paper's arm (PUMA 560 links 2 and 3, uniform rods)
``panda``         7      Franka Emika Panda, fingers locked at 0
``ur5``           6      Universal Robots UR5
================  =====  ====================================================

The Panda's and the UR5's files come from example-robot-data with their
meshes left out (``scripts/bundle_robots.py``; licences in
``robots/LICENSES.md``). ``load(name)`` returns the compiled `Arm`, built on
first use; ``describe(name)`` only reads the file. A user's own robot takes
the same path: ``Arm.from_urdf(path, joints)``.

May import: `robotmpc.native`, `robotmpc.model`, `robotmpc.runtime`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..model.contract import InputError
from ..model.robot import Robot
from ..model.urdf import read_urdf
from ..native.arm import Arm

DATA = Path(__file__).resolve().parent / "data"


@dataclass(frozen=True)
class Bundled:
    """One bundled robot: its file, its chain and what it is.

    Parameters
    ----------
    file : str
        The URDF's name in ``robots/data``.
    summary : str
        One line on what it is.
    joints : tuple of str, optional
        The chain, base to tip (None: every movable joint).
    locked : dict of str to float
        Positions of the joints left out of the chain [rad or m].
    substeps : int
        RK4 substeps of the controller's model over the default period: the
        fewest within `robotmpc.model.discretisation.DISCRETISATION_TOL`
        (`fewest_substeps`; tests/test_discretisation.py checks each against
        pinocchio and scipy).
    """

    file: str
    summary: str
    joints: tuple[str, ...] | None = None
    locked: dict = field(default_factory=dict)
    substeps: int = 8


BUNDLED = {
    "paper": Bundled("paper.urdf", "the paper's two-link arm (PUMA 560 links 2 and 3)", substeps=8),
    "panda": Bundled(
        "panda.urdf",
        "Franka Emika Panda (example-robot-data), fingers locked at 0",
        joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
        locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
        substeps=2,
    ),
    "ur5": Bundled("ur5.urdf", "Universal Robots UR5 (example-robot-data)", substeps=2),
}


def names() -> tuple[str, ...]:
    """The bundled robots' names."""
    return tuple(BUNDLED)


def _entry(name: str) -> Bundled:
    if not isinstance(name, str) or name not in BUNDLED:
        raise InputError("robot", f"{name!r} is not a bundled robot; bundled: {', '.join(BUNDLED)}")
    return BUNDLED[name]


def path(name: str) -> Path:
    """The bundled URDF of robot ``name``.

    Parameters
    ----------
    name : str
        One of `names`.

    Returns
    -------
    pathlib.Path
    """
    return DATA / _entry(name).file


def describe(name: str, **discretisation) -> Robot:
    """The `Robot` of bundled robot ``name``, read from its URDF (nothing built).

    Parameters
    ----------
    name : str
        One of `names`.
    **discretisation
        ``dt``, ``substeps``, ``plant_substeps`` or ``gravity``, as
        `robotmpc.model.urdf.read_urdf` takes them; ``substeps`` defaults to
        the robot's own (`Bundled.substeps`, chosen at the default period).

    Returns
    -------
    Robot
    """
    entry = _entry(name)
    discretisation.setdefault("substeps", entry.substeps)
    return read_urdf(DATA / entry.file, entry.joints, locked=dict(entry.locked), **discretisation)


def load(name: str, *, build: str = "auto", directory=None, **discretisation) -> Arm:
    """The compiled model of bundled robot ``name`` (built on first use).

    Parameters
    ----------
    name : str
        One of `names`.
    build : {"auto", "never"}
        As for `robotmpc.Arm`.
    directory : path, optional
        Generated-code directory, as for `robotmpc.Arm`.
    **discretisation
        As for `describe`.

    Returns
    -------
    Arm
    """
    return Arm(describe(name, **discretisation), directory=directory, build=build)


def catalogue() -> list[dict]:
    """Per bundled robot: name, DoF, URDF path, joint names and effort limits.

    Returns
    -------
    list of dict
        Keys ``name``, ``dof``, ``urdf``, ``joints``, ``effort_limits``
        [N m], ``summary``.
    """
    out = []
    for name, entry in BUNDLED.items():
        robot = describe(name)
        out.append(
            {
                "name": name,
                "dof": robot.nq,
                "urdf": str(DATA / entry.file),
                "joints": list(robot.joint_names),
                "effort_limits": robot.effort_limits.tolist(),
                "summary": entry.summary,
            }
        )
    return out
