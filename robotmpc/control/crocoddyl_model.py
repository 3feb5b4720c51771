"""The Crocoddyl peer's model: pinocchio's model of the robot's URDF and the
check that Crocoddyl's dynamics on it are robotmpc's.

`pinocchio_model` builds pinocchio's reduced model of the URDF, with the
joints outside the chain locked where the `Robot` locks them and the robot's
gravity. `check_dynamics` compares Crocoddyl's accelerations with pinocchio's
``aba`` and those with robotmpc's compiled forward dynamics. A pinocchio
other than the one Crocoddyl was built against makes Crocoddyl's silently
wrong (crocoddyl 3.2.1 with libpinocchio 4.1.0: by about 20 rad/s^2), so
`robotmpc.control.crocoddyl_peer.CrocoddylMPC` runs the check before anything
is timed and refuses to run when it fails.
"""

from __future__ import annotations

import numpy as np

from ..model.robot import Robot

CHECK_TOL = 1e-8  # relative, on the accelerations [rad/s^2]
CHECK_SAMPLES = 10
INSTALL_HINT = "pip install crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0"
PINOCCHIO_HINT = (
    "the pinocchio installed is likely not the one Crocoddyl was built against "
    "(crocoddyl 3.2.1 needs `pip install pin==4.0.0 libpinocchio==4.0.0`)"
)


def _import_crocoddyl():
    """(crocoddyl, pinocchio), or ImportError naming the install command."""
    try:
        import crocoddyl
        import pinocchio
    except ImportError as exc:
        raise ImportError(
            f"the Crocoddyl peer needs crocoddyl and pinocchio, which are not installed ({exc}); "
            f"install them (in a virtual environment of their own) with `{INSTALL_HINT}`"
        ) from None
    return crocoddyl, pinocchio


def pinocchio_model(pin, robot: Robot, urdf):
    """pinocchio's model of ``urdf`` reduced to ``robot``'s chain.

    Parameters
    ----------
    pin : module
        pinocchio.
    robot : Robot
        The chain (``joint_names``), the other joints' positions
        (``locked``, [rad or m]) and gravity [m/s^2].
    urdf : path
        The URDF ``robot`` was read from.

    Returns
    -------
    pinocchio.Model
        nq = nv = ``robot.nq``, joints in ``robot.joint_names`` order.

    Raises
    ------
    ValueError
        If the reduced model's joints are not the robot's chain, or one has
        more than one coordinate (a continuous joint).
    """
    model = pin.buildModelFromUrdf(str(urdf))
    names = list(model.names)[1:]
    lock_ids = [model.getJointId(n) for n in names if n not in robot.joint_names]
    if lock_ids:
        reference = pin.neutral(model)
        for name, value in dict(robot.locked).items():
            joint = model.joints[model.getJointId(name)]
            reference[joint.idx_q] = value
        model = pin.buildReducedModel(model, lock_ids, reference)
    if tuple(list(model.names)[1:]) != tuple(robot.joint_names):
        raise ValueError(
            f"pinocchio's model of {urdf} has joints {list(model.names)[1:]}, the robot {list(robot.joint_names)}"
        )
    if model.nq != model.nv or model.nv != robot.nq:
        raise ValueError("Crocoddyl peer: continuous joints (two coordinates in pinocchio) are not supported")
    model.gravity.linear = np.asarray(robot.gravity, dtype=float)
    return model


def check_dynamics(differential, pin_model, arm, *, samples: int = CHECK_SAMPLES, seed: int = 0) -> dict:
    """Compare Crocoddyl's accelerations with pinocchio's ``aba`` and robotmpc's.

    At ``samples`` seeded states (positions inside the joint limits, rates
    up to 1 rad/s) and torques inside the effort limits, Crocoddyl's
    free-dynamics model ``differential`` (its ``xout``) is compared with
    ``pin.aba`` on ``pin_model`` and with ``arm.forward_dynamics``.

    Parameters
    ----------
    differential : crocoddyl.DifferentialActionModelFreeFwdDynamics
    pin_model : pinocchio.Model
        nq = nv = n.
    arm : Arm
        robotmpc's compiled model; ``arm.params`` a `Robot` with n joints.
    samples : int
    seed : int

    Returns
    -------
    dict
        ``crocoddyl_vs_aba`` and ``aba_vs_robotmpc``: the largest
        ``|a - a_ref| / max(1, |a_ref|)`` over the samples.

    Raises
    ------
    RuntimeError
        If either exceeds `CHECK_TOL`, naming the likely cause.
    """
    import pinocchio as pin

    robot = arm.params
    n = robot.nq
    rng = np.random.default_rng(seed)
    lo, hi = robot.position_limits
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    pdata = pin_model.createData()
    cdata = differential.createData()
    worst = {"crocoddyl_vs_aba": 0.0, "aba_vs_robotmpc": 0.0}
    for _ in range(samples):
        q = rng.uniform(lo, hi)
        v = rng.uniform(-1.0, 1.0, n)
        u = rng.uniform(-1.0, 1.0, n) * robot.effort_limits
        differential.calc(cdata, np.concatenate([q, v]), u)
        a_croc = np.array(cdata.xout, dtype=float)
        a_pin = np.array(pin.aba(pin_model, pdata, q, v, u), dtype=float)
        a_ours = arm.forward_dynamics(np.column_stack([q, v]).ravel(), u)[1::2]
        for key, a, ref in (("crocoddyl_vs_aba", a_croc, a_pin), ("aba_vs_robotmpc", a_pin, a_ours)):
            err = float(np.max(np.abs(a - ref)) / max(1.0, float(np.max(np.abs(ref)))))
            worst[key] = max(worst[key], err if np.isfinite(err) else np.inf)
    if worst["crocoddyl_vs_aba"] > CHECK_TOL:
        raise RuntimeError(
            f"Crocoddyl's accelerations differ from pinocchio's aba by {worst['crocoddyl_vs_aba']:.3g} "
            f"(relative, > {CHECK_TOL:g}): {PINOCCHIO_HINT}"
        )
    if worst["aba_vs_robotmpc"] > CHECK_TOL:
        raise RuntimeError(
            f"pinocchio's aba on the URDF differs from robotmpc's compiled model by {worst['aba_vs_robotmpc']:.3g} "
            f"(relative, > {CHECK_TOL:g}): the URDF, the locked joints or gravity are not the robot's"
        )
    return worst
