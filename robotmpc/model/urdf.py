"""A `Robot` from a URDF file: the serial chain, its bodies, limits and friction.

The file is parsed by yourdfpy (a maintained URDF parser: XML, origins' rpy,
defaults), after lxml has checked it is well-formed XML. This module then does
what a parser does not: it finds the chain from the base to the tip, locks
every other movable joint at a position, merges each chain joint's child link
with all links fixed or locked to it into one rigid body in that joint's
frame, and checks that what the dynamics need is there and physical. Each
problem is one `URDFError` naming the file, the link or joint, and what is
wrong; nothing is returned from a file that fails.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from .robot import PRISMATIC, REVOLUTE, Body, Joint, Robot, inertia_six, merge_bodies

MOVABLE = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC}
UNSUPPORTED = ("floating", "planar")
# Relative tolerance of the inertia checks (symmetric positive semi-definite, triangle inequality).
INERTIA_TOL = 1e-9


class URDFError(ValueError):
    """A URDF that cannot describe a fixed-base serial arm; the message names the file,
    the element and the fault."""


def read_urdf(
    path,
    joints=None,
    *,
    locked: dict[str, float] | None = None,
    gravity=(0.0, 0.0, -9.81),
    dt: float = 0.01,
    substeps: int = 8,
    plant_substeps: int = 16,
) -> Robot:
    """Read a fixed-base serial arm from a URDF.

    Parameters
    ----------
    path : path
        The URDF file.
    joints : sequence of str, optional
        The chain's joints, base to tip. By default every movable joint, which
        must then lie on one path from the root (a branching tree needs them
        named: the Panda's fingers branch off its hand).
    locked : dict of str to float, optional
        Positions [rad or m] to lock the other movable joints at; a joint not
        named is locked at 0, or at its nearest limit when 0 lies outside them.
    gravity : sequence of 3 float
        Gravity in the base frame [m/s^2]; URDF does not carry it.
    dt : float
        Sampling period of the controller's model [s].
    substeps, plant_substeps : int
        RK4 substeps over `dt` of the controller's model and of the plant map.

    Returns
    -------
    Robot

    Raises
    ------
    URDFError
        If the file is missing or malformed, or it has a floating or planar
        joint, a mimic joint in the chain, a chain joint without an effort
        limit, a moving link without an inertial, a negative mass, a moving
        body of zero mass, an inertia that is not positive semi-definite, a
        joint name not in the file, or a tree whose chain cannot be chosen.
    """
    path = Path(path)
    where = str(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise URDFError(f"{where}: cannot read the file ({exc.strerror or exc})") from None
    model = _parse(data, where)
    tree = _Tree(model.robot, where)
    chain = tree.choose_chain(joints)
    locked_at = tree.lock_positions(chain, locked or {})
    robot_joints = _assemble(tree, chain, locked_at)
    gravity = tuple(float(g) for g in gravity)
    if len(gravity) != 3 or not all(math.isfinite(g) for g in gravity):
        raise URDFError(f"{where}: gravity must be 3 finite numbers, got {gravity!r}")
    return Robot(
        name=str(model.robot.name or path.stem),
        joints=tuple(robot_joints),
        gravity=gravity,
        locked=tuple(sorted(locked_at.items())),
        source_sha256=hashlib.sha256(data).hexdigest(),
        base=tree.root,
        tip=tree.joints[chain[-1]].child,
        dt=dt,
        substeps=substeps,
        plant_substeps=plant_substeps,
    )


def _parse(data: bytes, where: str):
    import yourdfpy
    from lxml import etree

    try:
        root = etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        raise URDFError(f"{where}: not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise URDFError(f"{where}: the root element is <{root.tag}>, not <robot>")
    return yourdfpy.URDF.load(
        where,
        build_scene_graph=False,
        build_collision_scene_graph=False,
        load_meshes=False,
        load_collision_meshes=False,
    )


class _Tree:
    """The kinematic tree of a parsed URDF, checked to be one."""

    def __init__(self, robot, where: str):
        self.where = where
        self.links = {}
        for link in robot.links:
            if link.name in self.links:
                raise URDFError(f"{where}: link {link.name!r} is defined twice")
            self.links[link.name] = link
        self.joints = {}
        self.parent_joint = {}
        for joint in robot.joints:
            if joint.name in self.joints:
                raise URDFError(f"{where}: joint {joint.name!r} is defined twice")
            for end in (joint.parent, joint.child):
                if end not in self.links:
                    raise URDFError(f"{where}: joint {joint.name!r} names link {end!r}, which is not in the file")
            if joint.child in self.parent_joint:
                raise URDFError(
                    f"{where}: link {joint.child!r} is the child of two joints "
                    f"({self.parent_joint[joint.child]!r} and {joint.name!r}): not a tree"
                )
            if joint.type in UNSUPPORTED:
                raise URDFError(
                    f"{where}: joint {joint.name!r} is {joint.type}: only fixed-base arms of revolute, "
                    "continuous and prismatic joints are supported"
                )
            if joint.type not in MOVABLE and joint.type != "fixed":
                raise URDFError(f"{where}: joint {joint.name!r} has unknown type {joint.type!r}")
            self.joints[joint.name] = joint
            self.parent_joint[joint.child] = joint.name
        roots = [name for name in self.links if name not in self.parent_joint]
        if len(roots) != 1:
            raise URDFError(f"{where}: expected one root link, found {len(roots)} ({', '.join(roots) or 'a cycle'})")
        self.root = roots[0]
        self.children: dict[str, list[str]] = {name: [] for name in self.links}
        for joint in self.joints.values():
            self.children[joint.parent].append(joint.name)
        # Every link reachable from the root: a joint loop would leave some out.
        seen, stack = set(), [self.root]
        while stack:
            link = stack.pop()
            seen.add(link)
            stack.extend(self.joints[j].child for j in self.children[link])
        if len(seen) != len(self.links):
            missing = sorted(set(self.links) - seen)
            raise URDFError(f"{where}: links {missing} are not connected to the root {self.root!r}")

    def path_to_root(self, joint_name: str) -> list[str]:
        """Joint names from the root down to ``joint_name``, inclusive."""
        out = [joint_name]
        while self.joints[out[-1]].parent in self.parent_joint:
            out.append(self.parent_joint[self.joints[out[-1]].parent])
        return out[::-1]

    def movable(self) -> list[str]:
        return [name for name, j in self.joints.items() if j.type in MOVABLE]

    def choose_chain(self, joints) -> list[str]:
        where = self.where
        if joints is None:
            chosen = self.movable()
            if not chosen:
                raise URDFError(f"{where}: no movable joint: nothing to control")
            deepest = max(chosen, key=lambda j: len(self.path_to_root(j)))
            on_path = set(self.path_to_root(deepest))
            off = [j for j in chosen if j not in on_path]
            if off:
                raise URDFError(
                    f"{where}: the tree branches, so the chain's tip must be chosen: joint {off[0]!r} is not "
                    f"on the path to {deepest!r}; pass joints=[...] (the chain, base to tip)"
                )
            order = [j for j in self.path_to_root(deepest) if j in set(chosen)]
        else:
            if isinstance(joints, str):
                raise URDFError(f"{where}: joints must be a sequence of joint names, got the string {joints!r}")
            order = [str(j) for j in joints]
            if not order:
                raise URDFError(f"{where}: joints is empty: name at least one joint")
            if len(set(order)) != len(order):
                raise URDFError(f"{where}: joints names a joint twice: {order}")
            for name in order:
                if name not in self.joints:
                    known = ", ".join(self.movable())
                    raise URDFError(f"{where}: joint {name!r} is not in the file (movable joints: {known})")
                if self.joints[name].type not in MOVABLE:
                    raise URDFError(f"{where}: joint {name!r} is {self.joints[name].type}, not a movable joint")
            deepest = max(order, key=lambda j: len(self.path_to_root(j)))
            path = self.path_to_root(deepest)
            for name in order:
                if name not in path:
                    raise URDFError(
                        f"{where}: joint {name!r} is not on the path from the root to {deepest!r}: "
                        "the joints must form one serial chain"
                    )
            expected = [j for j in path if j in set(order)]
            if expected != order:
                raise URDFError(f"{where}: joints must run from the base to the tip: {expected}, got {order}")
        for name in order:
            if self.joints[name].mimic is not None:
                raise URDFError(
                    f"{where}: joint {name!r} mimics {self.joints[name].mimic.joint!r}: coupled joints "
                    "cannot be in the chain (lock it, or leave it out of joints)"
                )
        return order

    def lock_positions(self, chain: list[str], locked: dict) -> dict[str, float]:
        where = self.where
        others = [j for j in self.movable() if j not in chain]
        for name, value in locked.items():
            if name in chain:
                raise URDFError(f"{where}: joint {name!r} is in the chain and cannot also be locked")
            if name not in self.joints or self.joints[name].type not in MOVABLE:
                raise URDFError(f"{where}: locked joint {name!r} is not a movable joint of the file")
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise URDFError(f"{where}: locked position of {name!r} must be a finite number, got {value!r}")
        out = {}
        for name in others:
            lower, upper = _position_limits(self.joints[name])
            out[name] = float(locked.get(name, min(max(0.0, lower), upper)))
        return out


def _position_limits(joint) -> tuple[float, float]:
    if joint.type == "continuous" or joint.limit is None:
        return -math.inf, math.inf
    lower = joint.limit.lower if joint.limit.lower is not None else -math.inf
    upper = joint.limit.upper if joint.limit.upper is not None else math.inf
    return float(lower), float(upper)


def _origin(joint) -> np.ndarray:
    return np.asarray(joint.origin, dtype=float) if joint.origin is not None else np.eye(4)


def _unit_axis(joint, where: str) -> np.ndarray:
    axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
    norm = float(np.linalg.norm(axis))
    if axis.shape != (3,) or not math.isfinite(norm) or norm == 0.0:
        raise URDFError(f"{where}: joint {joint.name!r} has a zero or malformed axis {axis.tolist()}")
    return axis / norm


def _motion(kind: str, axis: np.ndarray, value: float) -> np.ndarray:
    """Homogeneous transform of a joint at position ``value``."""
    t = np.eye(4)
    if kind == REVOLUTE:
        k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
        t[:3, :3] = np.eye(3) + math.sin(value) * k + (1.0 - math.cos(value)) * (k @ k)
    else:
        t[:3, 3] = value * axis
    return t


def _link_inertial(link, where: str, required: bool):
    """(mass, com, inertia about com) in the link frame, or None for a massless frame."""
    inertial = link.inertial
    if inertial is None:
        if required:
            raise URDFError(f"{where}: link {link.name!r} is moved by a joint but has no <inertial>")
        return None
    mass = inertial.mass
    if mass is None or not math.isfinite(float(mass)):
        raise URDFError(f"{where}: link {link.name!r} has an <inertial> without a finite <mass>")
    mass = float(mass)
    if mass < 0.0:
        raise URDFError(f"{where}: link {link.name!r} has a negative mass ({mass} kg)")
    t = np.asarray(inertial.origin, dtype=float) if inertial.origin is not None else np.eye(4)
    inertia = np.zeros((3, 3)) if inertial.inertia is None else np.asarray(inertial.inertia, dtype=float)
    if not np.all(np.isfinite(inertia)):
        raise URDFError(f"{where}: link {link.name!r} has a non-finite inertia")
    _check_inertia(inertia, f"{where}: link {link.name!r}")
    rotation = t[:3, :3]
    return mass, t[:3, 3].copy(), rotation @ inertia @ rotation.T


def _check_inertia(inertia: np.ndarray, what: str) -> None:
    scale = max(float(np.max(np.abs(inertia))), 1e-300)
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] < -INERTIA_TOL * scale:
        raise URDFError(
            f"{what}: the inertia is not positive semi-definite (eigenvalues {', '.join(f'{e:.6g}' for e in eig)})"
        )
    for i in range(3):
        if eig[i] > eig[(i + 1) % 3] + eig[(i + 2) % 3] + INERTIA_TOL * scale:
            raise URDFError(
                f"{what}: the principal inertias {', '.join(f'{e:.6g}' for e in eig)} violate the triangle "
                "inequality (no rigid body has them)"
            )


def _assemble(tree: _Tree, chain: list[str], locked_at: dict[str, float]) -> list[Joint]:
    where = tree.where
    in_chain = set(chain)
    # Walk the tree from the root; each link gets the chain joint that moves it
    # (None on the base side) and its transform in that joint's frame.
    owner: dict[str, str | None] = {tree.root: None}
    placed: dict[str, np.ndarray] = {tree.root: np.eye(4)}
    placement: dict[str, np.ndarray] = {}  # chain joint -> its frame at zero in the previous owner's frame
    stack = [tree.root]
    while stack:
        link = stack.pop()
        for jname in tree.children[link]:
            joint = tree.joints[jname]
            child = joint.child
            to_joint = placed[link] @ _origin(joint)
            if jname in in_chain:
                placement[jname] = to_joint
                owner[child] = jname
                placed[child] = np.eye(4)
            else:
                motion = np.eye(4)
                if joint.type in MOVABLE:
                    kind = MOVABLE[joint.type]
                    motion = _motion(kind, _unit_axis(joint, where), locked_at[jname])
                owner[child] = owner[link]
                placed[child] = to_joint @ motion
            stack.append(child)
    for i, jname in enumerate(chain):
        expected = chain[i - 1] if i else None
        if owner[tree.joints[jname].parent] != expected:
            raise URDFError(f"{where}: joint {jname!r} does not follow {expected!r} in the chain")
    parts: dict[str, list] = {j: [] for j in chain}
    for link_name, link in tree.links.items():
        j = owner[link_name]
        if j is None:
            continue
        inertial = _link_inertial(link, where, required=(tree.joints[j].child == link_name))
        if inertial is None:
            continue
        mass, com, inertia = inertial
        t = placed[link_name]
        r = t[:3, :3]
        parts[j].append((mass, t[:3, :3] @ com + t[:3, 3], r @ inertia @ r.T))
    out = []
    for jname in chain:
        joint = tree.joints[jname]
        mass, com, inertia = merge_bodies(parts[jname])
        if mass <= 0.0:
            raise URDFError(
                f"{where}: joint {jname!r} moves link {joint.child!r} and what is fixed to it, of zero mass: "
                "the arm's inertia would be singular"
            )
        effort = None if joint.limit is None else joint.limit.effort
        if effort is None:
            raise URDFError(f"{where}: joint {jname!r} has no effort limit (<limit effort=...>): the torque limit")
        effort = float(effort)
        if not math.isfinite(effort) or effort <= 0.0:
            raise URDFError(f"{where}: joint {jname!r} has effort limit {effort}: it must be positive and finite")
        lower, upper = _position_limits(joint)
        if lower > upper:
            raise URDFError(f"{where}: joint {jname!r} has lower limit {lower} above its upper limit {upper}")
        velocity = joint.limit.velocity if joint.limit is not None else None
        velocity = math.inf if velocity is None or float(velocity) <= 0.0 else float(velocity)
        damping, friction = _friction(joint, where)
        t = placement[jname]
        out.append(
            Joint(
                name=jname,
                kind=MOVABLE[joint.type],
                rotation=tuple(float(v) for v in t[:3, :3].ravel()),
                translation=tuple(float(v) for v in t[:3, 3]),
                axis=tuple(float(v) for v in _unit_axis(joint, where)),
                body=Body(mass=float(mass), com=tuple(float(v) for v in com), inertia=inertia_six(inertia)),
                effort=effort,
                lower=lower,
                upper=upper,
                velocity=velocity,
                damping=damping,
                friction=friction,
            )
        )
    return out


def _friction(joint, where: str) -> tuple[float, float]:
    if joint.dynamics is None:
        return 0.0, 0.0
    values = []
    for name in ("damping", "friction"):
        raw = getattr(joint.dynamics, name)
        try:
            value = 0.0 if raw is None else float(raw)
        except (TypeError, ValueError):
            raise URDFError(f"{where}: joint {joint.name!r} has {name}={raw!r}, not a number") from None
        if not math.isfinite(value) or value < 0.0:
            raise URDFError(f"{where}: joint {joint.name!r} has {name}={value}: it must be non-negative")
        values.append(value)
    return values[0], values[1]
