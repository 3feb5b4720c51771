"""Constant model data of a serial arm read from a description (a URDF).

A `Robot` is what the symbolic model (`robotmpc.model.rigid_body`) needs and
nothing else: per moving joint, where its frame sits in the previous body's
frame at zero, its axis, the rigid body it moves (the child link with every
link fixed or locked to it, merged into one inertia), its limits and its
friction; gravity; and the discretisation of the controller's model. It is
plain data, frozen, kept apart from any per-call workspace (pinocchio's
Model/Data split), and `Robot.to_dict` lists every number the generated C is
specialised on, so its hash names one build.

Conventions: the state is ``x = [q1, dq1, ..., qn, dqn]`` (joint position and
rate interleaved, as the paper's eq. 2 orders them for two links), the input
``u = [u1, ..., un]`` the joint efforts [N m for revolute joints, N for
prismatic ones]. Frames follow the URDF: a joint's frame is its child link's
frame, ``T_parent_child(q) = T_origin * motion(axis, q)``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

REVOLUTE = "revolute"
PRISMATIC = "prismatic"


@dataclass(frozen=True)
class Body:
    """The rigid body one joint moves, in that joint's frame.

    Parameters
    ----------
    mass : float
        [kg], positive.
    com : tuple of 3 float
        Centre of mass in the joint frame [m].
    inertia : tuple of 6 float
        ``(ixx, ixy, ixz, iyy, iyz, izz)`` about the centre of mass, joint
        frame axes [kg m^2].
    """

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]

    def inertia_matrix(self) -> np.ndarray:
        """The (3, 3) rotational inertia about the centre of mass [kg m^2]."""
        return inertia_matrix(self.inertia)


@dataclass(frozen=True)
class Joint:
    """One moving joint of the chain.

    Parameters
    ----------
    name : str
        The joint's name in the description.
    kind : {"revolute", "prismatic"}
        A URDF ``continuous`` joint is revolute without position limits.
    rotation : tuple of 9 float
        Row-major (3, 3) rotation of the joint frame at zero, in the previous
        body's frame (the base's for the first joint).
    translation : tuple of 3 float
        Origin of the joint frame in the previous body's frame [m].
    axis : tuple of 3 float
        Unit axis of the joint in its own frame.
    body : Body
        What the joint moves.
    effort : float
        Effort limit: the torque (force) limit of the actuator [N m or N].
    lower, upper : float
        Position limits [rad or m]; infinite when the description has none.
    velocity : float
        Velocity limit [rad/s or m/s]; infinite when the description has none.
    damping, friction : float
        Viscous [N m s/rad] and Coulomb [N m] friction of the joint; the
        controller's model leaves them out, a plant may apply them.
    """

    name: str
    kind: str
    rotation: tuple[float, ...]
    translation: tuple[float, float, float]
    axis: tuple[float, float, float]
    body: Body
    effort: float
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    damping: float = 0.0
    friction: float = 0.0

    def rotation_matrix(self) -> np.ndarray:
        """The (3, 3) rotation of the joint frame at zero in its parent's frame."""
        return np.asarray(self.rotation, dtype=float).reshape(3, 3)


class LockedJoint(NamedTuple):
    """One movable joint of the description left out of the chain, and where it is locked.

    Parameters
    ----------
    name : str
        The joint's name in the description.
    position : float
        Where it is locked [rad or m].
    given : bool
        True if the caller gave the position (``locked=``), False if it is the
        default: 0, or the nearest limit when 0 lies outside them.
    """

    name: str
    position: float
    given: bool


@dataclass(frozen=True)
class Robot:
    """A fixed-base serial arm: the chain, gravity and the discretisation.

    Parameters
    ----------
    name : str
        The robot's name (the URDF's ``<robot name>``).
    joints : tuple of Joint
        The moving joints from the base to the tip, in that order.
    gravity : tuple of 3 float
        Gravity acceleration in the base frame [m/s^2].
    locked : tuple of (str, float)
        The description's other movable joints and the positions they are
        locked at (their bodies are merged into the chain's).
    locked_by_default : tuple of str
        Those of `locked` whose position nobody gave: each is at 0, or at its
        nearest limit when 0 lies outside them (`locked_joints` lists every
        locked joint with its position and which it was). Not part of
        `to_dict`: the model is the same whichever way a position was chosen.
    source_sha256 : str
        SHA-256 of the description's bytes: an edited file is a new robot.
    base, tip : str
        The base link and the tip link of the chain.
    dt : float
        Sampling period of the controller's discrete model [s].
    substeps : int
        RK4 substeps over `dt` of the controller's model.
    plant_substeps : int
        RK4 substeps over `dt` of the finer map used as the simulated plant.

    Raises
    ------
    ValueError
        If the chain is empty, a joint's kind is unknown, `dt` or a substep
        count is not positive, or `locked_by_default` names a joint not in
        `locked`.
    """

    name: str
    joints: tuple[Joint, ...]
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    locked: tuple[tuple[str, float], ...] = ()
    source_sha256: str = ""
    base: str = ""
    tip: str = ""
    dt: float = 0.01
    substeps: int = 8
    plant_substeps: int = 16
    locked_by_default: tuple[str, ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        if not self.joints:
            raise ValueError(f"robot {self.name!r}: the chain has no moving joint")
        for j in self.joints:
            if j.kind not in (REVOLUTE, PRISMATIC):
                raise ValueError(f"robot {self.name!r}: joint {j.name!r} has unknown kind {j.kind!r}")
        if not (isinstance(self.dt, float | int) and math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be positive and finite, got {self.dt!r}")
        for name in ("substeps", "plant_substeps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        object.__setattr__(self, "dt", float(self.dt))
        unknown = set(self.locked_by_default) - {name for name, _ in self.locked}
        if unknown:
            raise ValueError(f"robot {self.name!r}: locked_by_default names joints not locked: {sorted(unknown)}")

    @property
    def nq(self) -> int:
        """Number of moving joints."""
        return len(self.joints)

    @property
    def nx(self) -> int:
        """State size, ``2 * nq``."""
        return 2 * len(self.joints)

    @property
    def nu(self) -> int:
        """Input size, ``nq``."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The chain's joint names, base to tip."""
        return tuple(j.name for j in self.joints)

    @property
    def effort_limits(self) -> np.ndarray:
        """Per joint effort limit, shape (nq,) [N m or N]."""
        return np.array([j.effort for j in self.joints])

    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper position limits, each shape (nq,) [rad or m]."""
        return np.array([j.lower for j in self.joints]), np.array([j.upper for j in self.joints])

    @property
    def velocity_limits(self) -> np.ndarray:
        """Per joint velocity limit, shape (nq,) [rad/s or m/s]."""
        return np.array([j.velocity for j in self.joints])

    @property
    def locked_joints(self) -> tuple[LockedJoint, ...]:
        """Every locked joint, its position and whether it was given or the default."""
        default = set(self.locked_by_default)
        return tuple(LockedJoint(name, float(value), name not in default) for name, value in self.locked)

    def to_dict(self) -> dict:
        """Every number the model is built from, as a JSON-ready dict.

        Infinite limits are written as the strings ``"inf"``/``"-inf"`` so the
        result is strict JSON. `locked_by_default` is left out: it says how
        the locked positions were chosen, not what they are.
        """
        out = dataclasses.asdict(self)
        del out["locked_by_default"]
        return _jsonable(out)

    def digest(self) -> str:
        """SHA-256 of `to_dict` (canonical JSON, full float repr)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


def inertia_matrix(six) -> np.ndarray:
    """(3, 3) symmetric matrix from ``(ixx, ixy, ixz, iyy, iyz, izz)``."""
    ixx, ixy, ixz, iyy, iyz, izz = (float(v) for v in six)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def inertia_six(matrix: np.ndarray) -> tuple[float, ...]:
    """``(ixx, ixy, ixz, iyy, iyz, izz)`` of a (3, 3) inertia matrix."""
    m = np.asarray(matrix, dtype=float)
    return tuple(float(v) for v in (m[0, 0], m[0, 1], m[0, 2], m[1, 1], m[1, 2], m[2, 2]))


def merge_bodies(parts) -> tuple[float, np.ndarray, np.ndarray]:
    """One rigid body from several, all expressed in one frame.

    Parameters
    ----------
    parts : iterable of (float, ndarray (3,), ndarray (3, 3))
        Mass [kg], centre of mass [m] and inertia about that centre
        [kg m^2] of each part.

    Returns
    -------
    mass : float
    com : ndarray, shape (3,)
        Zero when the total mass is zero.
    inertia : ndarray, shape (3, 3)
        About the merged centre of mass (parallel-axis theorem).
    """
    parts = list(parts)
    mass = sum(m for m, _, _ in parts)
    if mass <= 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, i_c in parts:
        d = c - com
        inertia += i_c + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return mass, com, inertia
