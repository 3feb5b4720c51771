"""The latency bench's Crocoddyl rows (`robotmpc.bench.latency` runs them).

``crocoddyl-50`` and ``crocoddyl-20``: `robotmpc.control.crocoddyl_peer.CrocoddylMPC`,
Crocoddyl's box-FDDP nonlinear MPC with N = 50 and N = 20 nodes of one period,
one iteration per cycle, warm-started by shifting, one thread, on the robot's
URDF with the scenario's plan, disturbance, Q, R and torque limits. They run on
a URDF robot only (``--robot``: the paper's `ArmParams` arm has no pinocchio
model), are flown whole like the other controllers, and their J is robotmpc's
own J of the closed-loop trace. They are left out, with one line on stderr, when
Crocoddyl does not import: it lives in a virtual environment of its own (its pip
dependencies pin an older example-robot-data than robotmpc's test extras).
"""

from __future__ import annotations

import functools

CROCODDYL = {"crocoddyl-50": 50, "crocoddyl-20": 20}  # bench row -> horizon N [periods]
CROCODDYL_MISSING = (
    "it is not installed (in a virtual environment of its own: "
    "pip install crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0)"
)


@functools.cache
def crocoddyl_installed() -> bool:
    """Whether Crocoddyl and pinocchio import (once per process)."""
    try:
        import crocoddyl  # noqa: F401
        import pinocchio  # noqa: F401
    except (ImportError, OSError):  # missing, or a binary that does not load
        return False
    return True


def crocoddyl_controller(name: str, scenario, arm):
    """The Crocoddyl peer of bench row ``name`` for ``scenario`` (its dynamics checked first).

    Parameters
    ----------
    name : str
        A key of `CROCODDYL`.
    scenario : Scenario
        Of a URDF robot: its ``controller_config`` and ``urdf``.
    arm : Arm
        The scenario's compiled arm.

    Returns
    -------
    CrocoddylMPC
    """
    from ..control.crocoddyl_peer import CrocoddylMPC

    return CrocoddylMPC(scenario.controller_config, arm=arm, horizon=CROCODDYL[name], urdf=scenario.urdf)


def choose(ctrls: tuple, robot, explicit: bool, error) -> tuple[tuple, str | None]:
    """``ctrls`` with the Crocoddyl rows kept only where they can run, and the line saying they were skipped.

    Parameters
    ----------
    ctrls : tuple of str
        The bench's controllers, chosen (``explicit``) or by default.
    robot : str or None
        ``--robot``.
    explicit : bool
        Whether ``--controllers`` named them.
    error : callable
        The parser's ``error`` (exits 2), for a Crocoddyl row asked for where it
        cannot run.

    Returns
    -------
    ctrls : tuple of str
        Without the rows for the paper's arm (by default; named, they are an
        error). By default ``ctrls`` comes from
        `robotmpc.bench.latency.available`, which leaves the rows out when
        Crocoddyl is missing.
    skipped : str or None
        The one line for stderr when a robot is given by default and Crocoddyl
        is missing (the caller prints it once the robot is known to load).
    """
    asked = [c for c in ctrls if c in CROCODDYL]
    if explicit:
        if asked and robot is None:
            error(f"{', '.join(asked)}: Crocoddyl runs on a URDF robot only; add --robot (panda, ur5 or a URDF)")
        if asked and not crocoddyl_installed():
            error(f"crocoddyl: {CROCODDYL_MISSING}")
        return ctrls, None
    if robot is None:
        return tuple(c for c in ctrls if c not in CROCODDYL), None
    if not crocoddyl_installed():  # `latency.available` has left the rows out
        return ctrls, f"robotmpc bench: crocoddyl skipped: {CROCODDYL_MISSING}"
    return ctrls, None


def j_ratios(controllers: dict) -> dict:
    """``J_lmt_over_J_crocoddyl_<N>`` (and per scenario) of a bench record's ``controllers``."""
    out = {}
    lmt = controllers.get("lmt")
    if lmt is None or lmt["J"] is None:
        return out
    for peer in CROCODDYL:
        P = controllers.get(peer)
        if P is None or P["J"] is None:
            continue
        key = peer.replace("-", "_")
        out[f"J_lmt_over_J_{key}"] = lmt["J"] / P["J"]
        out[f"J_lmt_over_J_{key}_by_scenario"] = {
            s: lmt["J_by_scenario"][s] / P["J_by_scenario"][s] for s in P["J_by_scenario"] if s in lmt["J_by_scenario"]
        }
    return out
