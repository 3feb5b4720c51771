"""The robot a command runs: ``--robot`` (a bundled name or a URDF path) with
``--joints`` and ``--locked``, read as a scenario file's ``[robot]`` table is.

``robotmpc codegen --robot`` and ``robotmpc bench --robot`` take a bundled
robot (``robotmpc robots`` lists them) or a URDF file of your own, with the
chain (``--joints``) and the positions of the other movable joints
(``--locked``), the keys a scenario file's ``[robot]`` table has (``name``,
or ``urdf`` with ``joints`` and ``locked``). `robot_table` checks the options
and gives that table; `describe_robot` reads the robot from it with the
calls a scenario file's ``[robot]`` is read with (`robotmpc.robots.describe`,
`robotmpc.model.urdf.read_urdf`, which `robotmpc.Arm.from_urdf` calls too),
nothing built; `bench_scenarios` writes the two runs the benchmark flies on
a robot without bundled scenario files. `parse_joints` and `parse_locked`
read the two options' text; `CYCLE_POLICIES` names the C cycle layouts
``robotmpc codegen --policies`` builds.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..model.robot import PRISMATIC, REVOLUTE, Robot
from .scenarios import Scenario, scenario_from_dict

# The benchmark's runs on a URDF of one's own, timed as the bundled robots'
# files (panda-lmt-late.toml, panda-lmt-torque.toml): a 3 s reach from
# 0.5 s, a 0.2 s disturbance at 3.2 s near its end, 6 s runs.
REACH = 0.5  # [rad or m]: at most this far per joint, and at most a quarter of its range
KICK = {REVOLUTE: 0.1, PRISMATIC: 0.02}  # [rad/s or m/s per period] on each joint's rate
# The torque push on each joint: this fraction of its effort limit, or what accelerates
# its own inertia (M's diagonal at the reach's end) by PUSH_ACCELERATION, if less (the
# bundled Panda push's 20 to 150 rad/s^2; a light wrist would be thrown off its range).
PUSH = 0.5
PUSH_ACCELERATION = 50.0  # [rad/s^2 or m/s^2]
# ``robotmpc codegen --policies``: the C cycle layouts a first use builds (N = 50, no state
# bounds), by infeasibility policy, as `robotmpc.problem.config.ControllerConfig` fields.
CYCLE_POLICIES = {
    "saturate": {"policy": "saturate"},
    "soft": {"policy": "soft"},
    "rollout": {"policy": "rollout", "rollout_scope": "infeasible"},
    "rollout-constrained": {"policy": "rollout", "rollout_scope": "constrained"},
}


def parse_joints(text: str) -> tuple[str, ...]:
    """``--joints``: comma-separated joint names, base to tip.

    Parameters
    ----------
    text : str
        E.g. ``"shoulder,slide,wrist"``.

    Returns
    -------
    tuple of str
    """
    names = tuple(v.strip() for v in text.split(","))
    if not text.strip() or not all(names):
        raise argparse.ArgumentTypeError(f"expected comma-separated joint names, base to tip, got {text!r}")
    return names


def parse_locked(text: str) -> dict[str, float]:
    """``--locked``: comma-separated ``joint=position`` pairs [rad or m].

    Parameters
    ----------
    text : str
        E.g. ``"grip=0.01,finger=0"``.

    Returns
    -------
    dict of str to float
    """
    out = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        try:
            position = float(value)
        except ValueError:
            position = None
        if not sep or not name.strip() or position is None or not np.isfinite(position):
            raise argparse.ArgumentTypeError(f"expected comma-separated JOINT=POSITION pairs, got {text!r}")
        out[name.strip()] = position
    return out


def robot_table(robot: str, joints=None, locked: dict | None = None) -> dict:
    """The ``[robot]`` table of the options ``--robot``, ``--joints``, ``--locked``.

    Parameters
    ----------
    robot : str
        A bundled robot's name, or a URDF file's path.
    joints : sequence of str, optional
        The chain, base to tip (a URDF only; default: every movable joint).
    locked : dict of str to float, optional
        Positions of the other movable joints [rad or m] (a URDF only).

    Returns
    -------
    dict
        ``{"name": robot}``, or ``{"urdf": <absolute path>}`` with
        ``joints`` and ``locked`` when given.

    Raises
    ------
    ValueError
        If ``robot`` is neither a bundled name nor a file, or ``joints`` or
        ``locked`` come with a bundled name.
    """
    from ..robots import BUNDLED

    if robot in BUNDLED:
        if joints is not None or locked:
            raise ValueError(
                f"--joints and --locked go with a URDF path, not with the bundled robot {robot!r} (its chain is fixed)"
            )
        return {"name": robot}
    path = Path(robot)
    if not path.is_file():
        problem = "is a directory" if path.is_dir() else "no such file"
        raise ValueError(f"--robot {robot!r}: {problem}; give a bundled robot ({', '.join(BUNDLED)}) or a URDF file")
    table = {"urdf": str(path.resolve())}
    if joints is not None:
        table["joints"] = list(joints)
    if locked:
        table["locked"] = dict(locked)
    return table


def describe_robot(table: dict, **discretisation) -> Robot:
    """The `Robot` of a ``[robot]`` table (`robot_table`), nothing built.

    Parameters
    ----------
    table : dict
        ``name`` (a bundled robot), or ``urdf`` with optional ``joints`` and ``locked``.
    **discretisation
        ``dt``, ``substeps``, ``plant_substeps``, as `robotmpc.model.urdf.read_urdf` takes them.

    Returns
    -------
    Robot

    Raises
    ------
    robotmpc.model.urdf.URDFError
        If the file does not describe a fixed-base serial arm (a ValueError).
    """
    from ..model.urdf import read_urdf
    from ..robots import describe

    if "name" in table:
        return describe(table["name"], **discretisation)
    return read_urdf(table["urdf"], table.get("joints"), locked=table.get("locked"), **discretisation)


def bench_scenarios(table: dict) -> list[Scenario]:
    """The benchmark's two LMT runs on a robot without scenario files: a late
    velocity kick and a late torque push, timed as the bundled robots' are.

    The plan is a 3 s reach from 0.5 s: from 0 (or the nearest limit) each
    joint moves `REACH` (at most a quarter of its range) up, or down where
    that leaves its range. The kick adds `KICK` to every joint's rate each
    period from 3.2 s to 3.4 s; the push `PUSH` times each effort limit, or
    `PUSH_ACCELERATION` times the joint's inertia at the reach's end if less.

    Parameters
    ----------
    table : dict
        A ``[robot]`` table (`robot_table`).

    Returns
    -------
    list of Scenario
        ``<robot>-lmt-late`` and ``<robot>-lmt-torque``, read by
        `robotmpc.experiments.scenarios.scenario_from_dict` as a scenario file is.
    """
    import casadi as ca

    from ..model.rigid_body import mass_matrix

    # A URDF's model takes the fewest substeps within the discretisation tolerance (read_urdf's "auto").
    robot = describe_robot(table, substeps="auto") if "urdf" in table else describe_robot(table)
    lower, upper = robot.position_limits
    start = np.clip(0.0, lower, upper)
    reach = np.minimum(REACH, 0.25 * (upper - lower))
    end = np.where(start + reach <= upper, start + reach, start - reach)
    kick = [KICK[j.kind] for j in robot.joints]
    inertia = np.diag(np.array(ca.evalf(mass_matrix(robot, ca.DM(end)))))
    push = np.minimum(PUSH * robot.effort_limits, PUSH_ACCELERATION * inertia)
    common = {
        "robot": {**table, "substeps": robot.substeps} if "urdf" in table else table,
        "trajectory": {
            "kind": "quintic",
            "q_start": start.tolist(),
            "q_end": end.tolist(),
            "t_start": 0.5,
            "duration": 3.0,
        },
        "controller": {"horizon": 50, "ml_factor": 1000.0, "policy": "saturate", "deadline_us": 10000.0},
        "stability": {"settle_time": 2.0, "settle_bound": 0.02, "diverge_bound": 1.0},
    }
    runs = {
        "late": ("a late velocity kick on every joint", "state", [v for k in kick for v in (0.0, k)]),
        "torque": ("a late torque push on every joint", "torque", push.tolist()),
    }
    out = []
    for kind, (what, channel, amplitude) in runs.items():
        data = {
            "scenario": {
                "name": f"{robot.name}-lmt-{kind}",
                "description": f"{robot.name} under {what}, LMT (made for robotmpc bench)",
                "controller": "lmt",
                "duration": 6.0,
            },
            "disturbance": {"channel": channel, "t_on": 3.2, "t_off": 3.4, "amplitude": amplitude},
            **common,
        }
        out.append(scenario_from_dict(data, "<robotmpc bench --robot>"))
    return out
