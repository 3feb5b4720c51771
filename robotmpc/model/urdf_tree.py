"""The kinematic tree of a parsed URDF and the serial chain chosen in it.

`Tree` checks that the file's links and joints form one tree under one root
(no link defined twice, no link with two parents, no joint naming a missing
link, nothing unconnected, no floating or planar joint), then chooses the
chain (every movable joint when they lie on one path, else the ones named,
base to tip; no mimic joint in it; at most `MAX_CHAIN_JOINTS`) and the
positions the other movable joints are locked at (each inside its limits).
Each fault is one `URDFError` naming the file and the element. Its work is
linear in the number of links, so a file of thousands is refused quickly.
"""

from __future__ import annotations

import math

from .robot import PRISMATIC, REVOLUTE

MOVABLE = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC}
UNSUPPORTED = ("floating", "planar")
# The most joints a chain may have. Real arms have at most about 10 (a 7-joint
# arm on a torso lift and a base slide); 32 admits hyper-redundant research arms.
# The generated model's C grows fast with the chain (BUILD_SECONDS_TABLE's power
# law, robotmpc.native.build_times: ~30 s at 8 joints, ~5 h at 32, ~5 days at 64,
# 1e15 s at 10,000), so a longer chain is refused before anything is built.
MAX_CHAIN_JOINTS = 32


class URDFError(ValueError):
    """A URDF that cannot describe a fixed-base serial arm; the message names the file,
    the element and the fault."""


class Tree:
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
        # Each link's depth (the joints from the root to it) lets choose_chain
        # find the deepest joint without walking every path.
        self.depth: dict[str, int] = {self.root: 0}
        stack = [self.root]
        while stack:
            link = stack.pop()
            for j in self.children[link]:
                child = self.joints[j].child
                self.depth[child] = self.depth[link] + 1
                stack.append(child)
        seen = set(self.depth)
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
            deepest = max(chosen, key=lambda j: self.depth[self.joints[j].child])
            on_path = set(self.path_to_root(deepest))
            off = [j for j in chosen if j not in on_path]
            if off:
                raise URDFError(
                    f"{where}: the tree branches, so the chain's tip must be chosen: joint {off[0]!r} is not "
                    f"on the path to {deepest!r}; pass joints=[...] (the chain, base to tip)"
                )
            chosen_set = set(chosen)
            order = [j for j in self.path_to_root(deepest) if j in chosen_set]
            _check_length(order, where, "the file's movable joints, all on one path,")
        else:
            if isinstance(joints, str):
                raise URDFError(f"{where}: joints must be a sequence of joint names, got the string {joints!r}")
            order = [str(j) for j in joints]
            if not order:
                raise URDFError(f"{where}: joints is empty: name at least one joint")
            _check_length(order, where, "joints")
            if len(set(order)) != len(order):
                raise URDFError(f"{where}: joints names a joint twice: {order}")
            for name in order:
                if name not in self.joints:
                    known = ", ".join(self.movable())
                    raise URDFError(f"{where}: joint {name!r} is not in the file (movable joints: {known})")
                if self.joints[name].type not in MOVABLE:
                    raise URDFError(f"{where}: joint {name!r} is {self.joints[name].type}, not a movable joint")
            deepest = max(order, key=lambda j: self.depth[self.joints[j].child])
            path = self.path_to_root(deepest)
            on_path = set(path)
            for name in order:
                if name not in on_path:
                    raise URDFError(
                        f"{where}: joint {name!r} is not on the path from the root to {deepest!r}: "
                        "the joints must form one serial chain"
                    )
            named = set(order)
            expected = [j for j in path if j in named]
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
        """The position of every movable joint not in ``chain``: its entry of
        ``locked``, which must lie within its limits, else 0 or the nearest
        limit when 0 lies outside them."""
        where = self.where
        in_chain = set(chain)
        others = [j for j in self.movable() if j not in in_chain]
        for name, value in locked.items():
            if name in in_chain:
                raise URDFError(f"{where}: joint {name!r} is in the chain and cannot also be locked")
            if name not in self.joints or self.joints[name].type not in MOVABLE:
                raise URDFError(f"{where}: locked joint {name!r} is not a movable joint of the file")
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise URDFError(f"{where}: locked position of {name!r} must be a finite number, got {value!r}")
        out = {}
        for name in others:
            lower, upper = position_limits(self.joints[name])
            if lower > upper:
                raise URDFError(
                    f"{where}: joint {name!r} (locked) has lower limit {lower} above its upper limit {upper}"
                )
            if name in locked:
                value = float(locked[name])
                if not lower <= value <= upper:
                    raise URDFError(
                        f"{where}: locked position {value:.12g} of joint {name!r} is outside its limits "
                        f"[{lower:.12g}, {upper:.12g}]: lock it within them"
                    )
                out[name] = value
            else:
                out[name] = float(min(max(0.0, lower), upper))
        return out


def _check_length(order: list[str], where: str, what: str) -> None:
    if len(order) > MAX_CHAIN_JOINTS:
        raise URDFError(
            f"{where}: {what} make a chain of {len(order)} joints, more than MAX_CHAIN_JOINTS = "
            f"{MAX_CHAIN_JOINTS} (robotmpc.model.urdf_tree: the C model's build takes hours at 32 and grows "
            "fast beyond): "
            "name a shorter chain with joints=[...], base to tip"
        )


def position_limits(joint) -> tuple[float, float]:
    if joint.type == "continuous" or joint.limit is None:
        return -math.inf, math.inf
    lower = joint.limit.lower if joint.limit.lower is not None else -math.inf
    upper = joint.limit.upper if joint.limit.upper is not None else math.inf
    return float(lower), float(upper)
