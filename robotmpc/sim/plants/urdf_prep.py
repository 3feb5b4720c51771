"""A robot's URDF prepared for MuJoCo's compiler (the ``mujoco`` engine of a `Robot`).

`urdf_xml` edits the robot's own file with lxml before MuJoCo compiles it
(`robotmpc.sim.plants.mujoco_urdf`): it drops what the dynamics do not read
(visuals, collisions, transmissions, the ``<gazebo>`` and ``<mujoco>``
extensions), turns every locked joint into a fixed one with its locked motion
folded into its origin, and lifts principal inertias below MuJoCo's minimum
along their own axis only.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from ...model.robot import Robot
from ...model.urdf import MOVABLE, joint_motion
from .mujoco import _TINY_INERTIA, MujocoError

# The largest error of a locked joint's origin written back as xyz/rpy.
_RPY_TOL = 1e-12
_REMOVED = ("visual", "collision", "transmission", "gazebo", "mujoco")
_JOINT_CHILDREN = ("axis", "limit", "dynamics", "mimic", "calibration", "safety_controller")


def _f(v: float) -> str:
    return repr(float(v))


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _matrix_rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw of a rotation matrix, the best of the regular and the gimbal-lock solutions."""
    candidates = [
        (math.atan2(r[2, 1], r[2, 2]), math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0])), math.atan2(r[1, 0], r[0, 0]))
    ]
    if abs(r[2, 0]) > 0.5:  # near pitch = +-pi/2: yaw 0, roll from the first row
        s = -math.copysign(1.0, r[2, 0])
        candidates.append((math.atan2(s * r[0, 1], s * r[0, 2]), s * math.pi / 2, 0.0))
    return min(candidates, key=lambda c: float(np.max(np.abs(_rpy_matrix(*c) - r))))


def _origin_matrix(origin) -> np.ndarray:
    t = np.eye(4)
    if origin is None:
        return t
    xyz = [float(v) for v in (origin.get("xyz") or "0 0 0").split()]
    rpy = [float(v) for v in (origin.get("rpy") or "0 0 0").split()]
    t[:3, :3] = _rpy_matrix(*rpy)
    t[:3, 3] = xyz
    return t


def _lock(joint, value: float, where: str) -> None:
    """Turn a movable URDF ``<joint>`` element into a fixed one at ``value``."""
    from lxml import etree

    kind = joint.get("type")
    if kind not in ("revolute", "continuous", "prismatic"):
        raise MujocoError(f"{where}: locked joint {joint.get('name')!r} is {kind}, not movable")
    axis_el = joint.find("axis")
    axis = np.array([float(v) for v in axis_el.get("xyz").split()] if axis_el is not None else [1.0, 0.0, 0.0])
    axis = axis / np.linalg.norm(axis)
    origin = joint.find("origin")
    t = _origin_matrix(origin) @ joint_motion(MOVABLE[kind], axis, value)
    rpy = _matrix_rpy(t[:3, :3])
    error = float(np.max(np.abs(_rpy_matrix(*rpy) - t[:3, :3])))
    if error > _RPY_TOL:  # pragma: no cover - the two solutions cover every rotation
        raise MujocoError(f"{where}: locked joint {joint.get('name')!r}: its origin as rpy is off by {error:.1e}")
    if origin is None:
        origin = etree.SubElement(joint, "origin")
    origin.set("xyz", " ".join(_f(v) for v in t[:3, 3]))
    origin.set("rpy", " ".join(_f(v) for v in rpy))
    joint.set("type", "fixed")
    for tag in _JOINT_CHILDREN:
        for child in joint.findall(tag):
            joint.remove(child)


def _fix_inertial(link) -> None:
    """Drop a massless ``<inertial>``; lift principal inertias below `_TINY_INERTIA`."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    mass = inertial.find("mass")
    if mass is not None and float(mass.get("value", "0")) == 0.0:
        link.remove(inertial)
        return
    el = inertial.find("inertia")
    if el is None:
        return
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    v = {k: float(el.get(k, "0")) for k in keys}
    m = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])
    values, vectors = np.linalg.eigh(m)
    lift = _TINY_INERTIA - float(values[0])
    if lift > 0.0:  # along the smallest principal axis only (a rod's own axis)
        m = m + lift * np.outer(vectors[:, 0], vectors[:, 0])
        for k, (i, j) in zip(keys, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
            el.set(k, _f(m[i, j]))


def urdf_xml(robot: Robot, urdf) -> str:
    """The URDF of ``robot`` edited for MuJoCo (see module docstring), as a string.

    Parameters
    ----------
    robot : Robot
        Read from ``urdf`` (`robotmpc.model.urdf.read_urdf`).
    urdf : path
        The file.

    Raises
    ------
    MujocoError
        If the file cannot be read or is not the one ``robot`` was read from
        (SHA-256), or a locked joint is not a movable joint of it.
    """
    from lxml import etree

    path = Path(urdf)
    where = str(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MujocoError(f"{where}: cannot read the URDF ({exc.strerror or exc})") from None
    digest = hashlib.sha256(data).hexdigest()
    if robot.source_sha256 and digest != robot.source_sha256:
        raise MujocoError(
            f"{where} is not the file robot {robot.name!r} was read from (SHA-256 {digest[:12]}..., "
            f"the robot's {robot.source_sha256[:12]}...): pass the URDF it was read from"
        )
    root = etree.fromstring(data)
    for tag in _REMOVED:
        for el in list(root.iter(tag)):
            el.getparent().remove(el)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name, value in robot.locked:
        if name not in joints:
            raise MujocoError(f"{where}: locked joint {name!r} is not in the file")
        _lock(joints[name], float(value), where)
    for link in root.findall("link"):
        _fix_inertial(link)
    return etree.tostring(root, encoding="unicode")
