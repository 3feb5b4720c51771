"""A robot's URDF prepared for MuJoCo's compiler (the ``mujoco`` engine of a `Robot`).

`urdf_xml` edits the robot's own file with lxml before MuJoCo compiles it
(`robotmpc.sim.plants.mujoco_urdf`): it drops what the dynamics do not read
(visuals, collisions, transmissions, the ``<gazebo>`` and ``<mujoco>``
extensions), turns every locked joint into a fixed one with its locked motion
folded into its origin, and gives MuJoCo the rigid bodies robotmpc's model has
(`merge_welded`, below).

Welded links: one rigid body per moving joint
---------------------------------------------
A link hangs off its parent by a fixed joint (or a locked one, fixed by then)
is *welded* to it: it moves with the nearest link above it whose joint moves
(a chain joint's child link), or not at all when that is the root. MuJoCo
checks every link's own ``<inertial>`` before it fuses welded bodies
(``fusestatic``), and files carry inertias no rigid body has on links that
are frames, sensors or antennas: a point mass (Talos's
``wrist_left_ft_link``: 0.1 kg, zero inertia; SO-101's
``gripper_frame_link``: 1e-9 kg), or an inertia matrix that is not positive
semi-definite (Tiago's ``base_antenna_left_link``, fixed to the base). So,
before MuJoCo sees the file, `merge_welded`:

* moves every welded link's inertial into the link it is welded to (mass,
  centre of mass and inertia expressed in that link's frame, summed by the
  parallel-axis theorem, `robotmpc.model.robot.merge_bodies`): each chain
  joint's child link then carries the one rigid body robotmpc's model gives
  that joint (`robotmpc.model.urdf`, which merges the same links) and
  pinocchio computes (its URDF reader merges fixed links too). Exact:
  welded bodies are one rigid body, whatever their parts' inertias;
* drops the inertial of every link welded to the root: it never moves, so
  nothing in the arm's dynamics reads it (robotmpc's model does not read it
  either; Tiago's antenna is one);
* then, and only where MuJoCo's compiler would still refuse the merged body,
  lifts its principal inertias (a <= b <= c) to ``c' = max(c, t)``,
  ``b' = max(b, t)``, ``a' = max(a, t, c' - b' + t)`` with t = `_TINY_INERTIA`
  (1e-12 kg m^2), along their own principal axes: MuJoCo wants positive
  principal inertias satisfying ``a + b >= c``. A rod (the paper URDF's links
  have no inertia along themselves) gets t along its axis, a point mass t
  about every axis. Each principal value moves by at most t (plus the
  triangle's own rounding), so an acceleration changes by at most ~t over the
  smallest inertia a joint sees, relatively: 1e-8 for the SO-101's wrist
  (~1e-4 kg m^2), less for every other arm here; of the eight
  example-robot-data arms tested (``tests/test_erd_arms.py``) none needs a
  lift after merging, and MuJoCo's accelerations equal pinocchio's ABA on
  the file with the same joints locked to ~1e-14 relative.

A massless merged body (mass 0) is left without an inertial (a frame);
robotmpc's reader refuses such a body on the chain before MuJoCo is asked.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from ...model.robot import Robot, merge_bodies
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


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_INERTIA_INDEX = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _inertial(link) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(mass [kg], centre of mass (3,) [m], inertia about it (3, 3) [kg m^2]) in the link's frame,
    or None for a link without ``<inertial>``. Missing values are URDF's defaults (zeros)."""
    inertial = link.find("inertial")
    if inertial is None:
        return None
    mass_el = inertial.find("mass")
    mass = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
    t = _origin_matrix(inertial.find("origin"))
    el = inertial.find("inertia")
    v = {k: float(el.get(k, "0")) if el is not None else 0.0 for k in _INERTIA_KEYS}
    m = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])
    r = t[:3, :3]
    return mass, t[:3, 3].copy(), r @ m @ r.T


def lift_for_mujoco(inertia: np.ndarray) -> np.ndarray:
    """The smallest change of a rigid body's inertia MuJoCo's compiler accepts (module docstring).

    Parameters
    ----------
    inertia : ndarray, shape (3, 3)
        About the centre of mass [kg m^2], symmetric positive semi-definite.

    Returns
    -------
    ndarray, shape (3, 3)
        ``inertia`` itself when its principal values (a <= b <= c) already
        have ``a >= t`` and ``a + b >= c + t`` (t = `_TINY_INERTIA`); else
        with them lifted to ``c' = max(c, t)``, ``b' = max(b, t)``,
        ``a' = max(a, t, c' - b' + t)`` along their principal axes.
    """
    values, vectors = np.linalg.eigh(inertia)
    a, b, c = (float(v) for v in values)
    c2 = max(c, _TINY_INERTIA)
    b2 = max(b, _TINY_INERTIA)
    a2 = max(a, _TINY_INERTIA, c2 - b2 + _TINY_INERTIA)
    if (a2, b2, c2) == (a, b, c):
        return inertia
    return inertia + vectors @ np.diag([a2 - a, b2 - b, c2 - c]) @ vectors.T


def merge_welded(root) -> None:
    """Merge every welded link's inertial into the link it moves with (see module docstring).

    Parameters
    ----------
    root : lxml element
        The ``<robot>``, edited in place: locked joints already fixed.
    """
    from lxml import etree

    links = {link.get("name"): link for link in root.findall("link")}
    parent = {}  # child link -> (parent link, fixed joint's origin or None for a movable joint)
    for joint in root.findall("joint"):
        fixed = joint.get("type") == "fixed"
        parent[joint.find("child").get("link")] = (
            joint.find("parent").get("link"),
            _origin_matrix(joint.find("origin")) if fixed else None,
        )
    parts: dict[str, list] = {}
    for name, link in links.items():
        part = _inertial(link)
        if part is None:
            continue
        link.remove(link.find("inertial"))
        # Up the fixed joints to the link this one is welded to, composing the origins.
        t, owner = np.eye(4), name
        while owner in parent and parent[owner][1] is not None:
            owner, origin = parent[owner][0], parent[owner][1]
            t = origin @ t
        if owner not in parent:  # welded to the root: it never moves
            continue
        mass, com, inertia = part
        r = t[:3, :3]
        parts.setdefault(owner, []).append((mass, r @ com + t[:3, 3], r @ inertia @ r.T))
    for owner, owned in parts.items():
        mass, com, inertia = merge_bodies(owned)
        if mass <= 0.0:
            continue  # a massless frame
        inertia = lift_for_mujoco(inertia)
        el = etree.SubElement(links[owner], "inertial")
        etree.SubElement(el, "origin", xyz=" ".join(_f(v) for v in com), rpy="0 0 0")
        etree.SubElement(el, "mass", value=_f(mass))
        etree.SubElement(el, "inertia", {k: _f(inertia[i, j]) for k, (i, j) in zip(_INERTIA_KEYS, _INERTIA_INDEX)})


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
    merge_welded(root)
    return etree.tostring(root, encoding="unicode")
