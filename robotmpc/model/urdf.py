"""A `Robot` from a URDF file: the serial chain, its bodies, limits and friction.

The file is parsed by yourdfpy (a maintained URDF parser: XML, origins' rpy,
defaults), after `robotmpc.model.urdf_checks` has read it within bounds and
checked it is a URDF and every number in it. This module then does
what a parser does not: it finds the chain from the base to the tip, locks
every other movable joint at a position, merges each chain joint's child link
with all links fixed or locked to it into one rigid body in that joint's
frame, and checks that what the dynamics need is there and physical. Each
problem is one `URDFError` naming the file, the link or joint, and what is
wrong; nothing is returned from a file that fails.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import logging
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .robot import PRISMATIC, REVOLUTE, Body, Joint, Robot, inertia_six, merge_bodies
from .urdf_checks import check_gravity, check_numbers, parse_checked, read_bounded
from .urdf_tree import MOVABLE, Tree, URDFError, position_limits

_log = logging.getLogger("robotmpc")

# Relative tolerance of the inertia checks (symmetric positive semi-definite, triangle inequality).
INERTIA_TOL = 1e-9


def read_urdf(
    path,
    joints=None,
    *,
    locked: dict[str, float] | None = None,
    gravity=(0.0, 0.0, -9.81),
    dt: float = 0.01,
    substeps: int | str = 8,
    plant_substeps: int = 16,
) -> Robot:
    """Read a fixed-base serial arm from a URDF.

    Nothing is read from a path that cannot be a URDF, nothing parsed that
    fails the checks of `robotmpc.model.urdf_checks`, and nothing returned
    (so nothing built) from a file or a chain that fails any check below.

    Parameters
    ----------
    path : path
        The URDF file: a regular file of at most
        `robotmpc.model.urdf_checks.MAX_FILE_BYTES` (16 MiB); a xacro file
        must be expanded first (``xacro arm.urdf.xacro > arm.urdf``).
    joints : sequence of str, optional
        The chain's joints, base to tip, at most
        `robotmpc.model.urdf_tree.MAX_CHAIN_JOINTS` (32). By default every
        movable joint, which must then lie on one path from the root (a
        branching tree needs them named: the Panda's fingers branch off its
        hand).
    locked : dict of str to float, optional
        Positions [rad or m] to lock the other movable joints at, each within
        its joint's limits. A movable joint left out of both `joints` and
        `locked` is locked at 0, or at its nearest limit when 0 lies outside
        them, with a warning on the ``robotmpc`` logger naming each;
        `Robot.locked_joints` says which were and at what.
    gravity : sequence of 3 float
        Gravity in the base frame [m/s^2]; URDF does not carry it. Each
        finite, at most `robotmpc.model.urdf_checks.MAX_GRAVITY` in size.
    dt : float
        Sampling period of the controller's model [s].
    substeps : int or "auto"
        RK4 substeps over `dt` of the controller's model; ``"auto"``: the
        fewest whose (A, B) stay within
        `robotmpc.model.discretisation.DISCRETISATION_TOL` of a 64-substep
        reference over the robot's box (`fewest_within`, a second or two),
        or the largest candidate if none is (the build then warns).
    plant_substeps : int
        RK4 substeps over `dt` of the plant map.

    Returns
    -------
    Robot

    Raises
    ------
    URDFError
        If `gravity` is not 3 finite numbers or `locked` not a dict; if the
        path is missing, not a regular file (a directory, a FIFO, a device) or
        larger than the cap; if the file is not well-formed XML, is a xacro
        file or an SRDF, declares entities, or a link or joint has no name;
        if a number in it is not finite or out of its physical range (an
        origin's offset beyond `robotmpc.model.urdf_checks.MAX_OFFSET`, a
        negative mass or one beyond `MAX_MASS`, an inertia beyond
        `MAX_INERTIA`); if it has a floating or planar joint, a mimic joint in
        the chain, a chain longer than the cap, a chain joint without an
        effort limit, with a velocity limit not positive or with equal or
        crossed position limits, a locked position outside its joint's
        limits, a moving link without an inertial, a moving body of zero
        mass, an inertia that is not positive semi-definite, a joint name not
        in the file, or a tree whose chain cannot be chosen.
    """
    path = Path(path)
    where = str(path)
    gravity = check_gravity(gravity, where)
    if locked is not None and not isinstance(locked, Mapping):
        raise URDFError(f"{where}: locked must be a dict of joint name to position, got {locked!r}")
    data = read_bounded(path, where)
    root = parse_checked(data, path, where)
    check_numbers(root, where)
    model = _parse(data, where)
    tree = Tree(model.robot, where)
    chain = tree.choose_chain(joints)
    locked_at = tree.lock_positions(chain, dict(locked or {}))
    robot_joints = _assemble(tree, chain, locked_at)
    defaulted = sorted(name for name in locked_at if name not in (locked or {}))
    if defaulted:  # said once per read, not per cycle: nothing here runs in a control loop
        _log.warning(
            "robotmpc: %s: %s not in joints and not given in locked: locked at %s (pass locked={...} to choose)",
            where,
            ", ".join(defaulted),
            ", ".join(f"{name} = {locked_at[name]:g}" for name in defaulted),
        )
    robot = Robot(
        name=str(model.robot.name or path.stem),
        joints=tuple(robot_joints),
        gravity=gravity,
        locked=tuple(sorted(locked_at.items())),
        locked_by_default=tuple(defaulted),
        source_sha256=hashlib.sha256(data).hexdigest(),
        base=tree.root,
        tip=tree.joints[chain[-1]].child,
        dt=dt,
        substeps=8 if substeps == "auto" else substeps,
        plant_substeps=plant_substeps,
    )
    if substeps != "auto":
        return robot
    from .discretisation import CANDIDATES, fewest_within

    fewest, _ = fewest_within(robot)
    return dataclasses.replace(robot, substeps=CANDIDATES[-1] if fewest is None else fewest)


def _parse(data: bytes, where: str):
    """yourdfpy's model of ``data``, the bytes checked (`robotmpc.model.urdf_checks`): parsed from
    them, not from the path again, so what is checked, hashed and modelled is one file."""
    import yourdfpy

    try:
        return yourdfpy.URDF.load(
            io.BytesIO(data),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except (ValueError, KeyError, TypeError, AttributeError, IndexError) as exc:
        # What the checks before it do not read (a visual's geometry, a calibration).
        raise URDFError(f"{where}: yourdfpy cannot parse the file ({type(exc).__name__}: {exc})") from None


def _origin(joint) -> np.ndarray:
    return np.asarray(joint.origin, dtype=float) if joint.origin is not None else np.eye(4)


def _unit_axis(joint, where: str) -> np.ndarray:
    axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
    norm = float(np.linalg.norm(axis))
    if axis.shape != (3,) or not math.isfinite(norm) or norm == 0.0:
        raise URDFError(f"{where}: joint {joint.name!r} has a zero or malformed axis {axis.tolist()}")
    return axis / norm


def joint_motion(kind: str, axis: np.ndarray, value: float) -> np.ndarray:
    """Homogeneous transform (4, 4) of a joint of ``kind`` (revolute, prismatic) about or along the
    unit ``axis`` at position ``value`` [rad or m] (Rodrigues' formula, or a slide)."""
    t = np.eye(4)
    if kind == REVOLUTE:
        k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
        t[:3, :3] = np.eye(3) + math.sin(value) * k + (1.0 - math.cos(value)) * (k @ k)
    elif kind == PRISMATIC:
        t[:3, 3] = value * axis
    else:
        raise ValueError(f"joint kind must be {REVOLUTE!r} or {PRISMATIC!r}, got {kind!r}")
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


def _assemble(tree: Tree, chain: list[str], locked_at: dict[str, float]) -> list[Joint]:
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
                    motion = joint_motion(kind, _unit_axis(joint, where), locked_at[jname])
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
        lower, upper = position_limits(joint)
        if lower > upper:
            raise URDFError(f"{where}: joint {jname!r} has lower limit {lower} above its upper limit {upper}")
        if lower == upper:
            raise URDFError(
                f"{where}: joint {jname!r} has lower limit = upper limit = {lower}: it cannot move; leave it "
                "out of joints=[...] (it is then locked there)"
            )
        velocity = joint.limit.velocity if joint.limit is not None else None
        velocity = math.inf if velocity is None else float(velocity)
        if velocity <= 0.0:
            raise URDFError(
                f"{where}: joint {jname!r} has velocity limit {velocity}: it must be positive (leave the "
                "attribute out for no limit)"
            )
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
