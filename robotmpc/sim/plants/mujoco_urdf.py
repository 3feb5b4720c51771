"""The ``mujoco`` engine for any serial arm: MuJoCo compiles the robot's own URDF.

`urdf_mjcf_spec` turns the URDF a `Robot` was read from into a MuJoCo model
and `MujocoURDFPlant` steps it; MuJoCo is imported here and in
`robotmpc.sim.plants.mujoco` only (``pip install robotmpc[mujoco]``).

The model
---------
The file is the one the `Robot` was read from (its SHA-256 must equal
``Robot.source_sha256``), compiled by MuJoCo's own URDF importer
(`mujoco.MjSpec.from_string`): MuJoCo parses the origins, axes and
inertials itself, so the plant is an independent reading of the file. Before
compiling, the XML is edited with lxml:

* every ``<visual>`` and ``<collision>`` is removed (meshes are not needed
  and may be missing), as are ``<transmission>``, ``<gazebo>`` and
  ``<mujoco>`` extension elements: the model is what URDF itself says;
* each of the robot's locked joints (``Robot.locked``) becomes a ``fixed``
  joint whose ``<origin>`` includes its locked motion (``T_origin *
  motion(axis, q_locked)``, written back as xyz/rpy; the rpy round trip is
  checked to 1e-12), its axis, limits, dynamics and mimic removed;
* every link welded to another (by a fixed joint, or a locked one) has its
  inertial merged into the link it moves with, and links welded to the root
  lose theirs: MuJoCo then gets one rigid body per chain joint, the one
  robotmpc's model and pinocchio compute, and never sees a frame link's
  point mass or a non-physical inertia off the chain (Talos's left arm,
  SO-101 and Tiago's arm were refused before). Only a merged body MuJoCo
  would still refuse has a principal inertia lifted, by at most
  `_TINY_INERTIA` (1e-12 kg m^2; the paper URDF's rods have none along
  themselves): `robotmpc.sim.plants.urdf_prep` says how and how much.

Then, on MuJoCo's spec: gravity ``Robot.gravity``, RK4 with timestep
``dt / substeps``, contacts disabled; joints unlimited (no limit constraint,
no actuator force limit: the closed loop clips and counts), no armature,
stiffness or spring; ``damping`` = ``viscous`` and ``frictionloss`` =
``coulomb`` of the `PlantSpec`, or with ``friction = "urdf"`` the file's own
``<dynamics damping friction>`` per chain joint (by default they are *not*
used: the nominal plant is the controller's friction-free model), with the
soft-constraint settings of `robotmpc.sim.plants.mujoco` (see its docstring:
``FRICTION_SOLREF``, ``FRICTION_SOLIMP``); one ``<motor>`` per chain joint,
gear 1, no control range. MuJoCo fuses bodies welded together (its URDF
default, fusestatic), which leaves the dynamics unchanged. With viscous
friction the period takes the substeps RK4 needs to stay stable
(`robotmpc.sim.plants.friction.stable_substeps`: the xArm7's own damping
blew up in the first period at 16; it takes 75).

The compiled model must have exactly the chain's joints, in the order of
``Robot.joint_names`` and of their kinds (hinge for revolute, slide for
prismatic), one position and one rate each, and no equality constraint;
otherwise it is refused (`MujocoError`). The state maps as
``qpos = x[0::2]``, ``qvel = x[1::2]`` (robotmpc's interleaved order).

Payload
-------
``payload_kg`` is a point mass (zero inertia of its own) on its own body
welded to the tip link (``Robot.tip``, the last chain joint's child link,
whose frame is that joint's frame; MuJoCo fuses the two) at
``(0, 0, payload_offset)`` in the tip frame: the offset is
along the tip frame's z axis from its origin (for the Panda's
``panda_link7`` that origin is the wrist centre on joint 7's axis, +z
pointing out of the flange; for the UR5's ``wrist_3_link``, the wrist-3
frame of the URDF). The ``model`` engine lumps the same point into the tip
body (`robotmpc.sim.plants.base.lumped_tip_payload`), so both engines carry
the same rigid body.

Accuracy and cost of the default substeps (chosen: ``Robot.plant_substeps``)
----------------------------------------------------------------------------
One period (T = 10 ms) of MuJoCo's RK4 with ``substeps`` steps, against a
tight adaptive solution (scipy ``solve_ivp`` DOP853, rtol = atol = 1e-12, on
the compiled ``Arm.forward_dynamics``) at 200 seeded points inside the joint
limits (rates up to min(velocity limit, 3) rad/s, torques up to half the
effort limits): max and median over the points of the max-norm state error;
and the median wall time of one `MujocoURDFPlant.step` (MuJoCo 4.1.0, CPython
3.11, two shared cores; ``robotmpc.sim.plants.measure.measure_urdf(
robotmpc.robots.load(name), robotmpc.robots.path(name))``):

======  ========  =========  ============  ===============
robot   substeps  max error  median error  cost per period
======  ========  =========  ============  ===============
paper   8         1.1e-08    2.5e-11          75 us
paper   16        7.1e-10    1.6e-12         126 us
paper   32        4.4e-11    9.7e-14         475 us
panda   8         2.8e-06    1.1e-08         208 us
panda   12        5.6e-07    2.2e-09         294 us
panda   16        1.8e-07    7.1e-10         381 us
panda   32        1.1e-08    4.5e-11         442 us
ur5     8         6.8e-08    5.5e-10         122 us
ur5     12        1.4e-08    1.1e-10         157 us
ur5     16        4.3e-09    3.5e-11         210 us
ur5     32        2.7e-10    2.2e-12         411 us
======  ========  =========  ============  ===============

(The cost is noisy: another process shared the two cores.) The error falls
as substeps^-4 (classical RK4); the Panda's light wrist makes it the stiffest
of the three (its 8-substep error, the controller's own model ``Arm.step``,
is 2.8e-6). ``Arm.plant_step`` has exactly the 16-substep errors above.

The default is the robot's ``plant_substeps`` (16 for every bundled robot):
the same scheme and step as the ``model`` engine's ``Arm.plant_step``, so the
nominal MuJoCo plant equals the model plant to rounding (one period, 200
seeded points: paper 8e-15, UR5 5e-14, Panda 2e-13 in the max norm) and a difference
between the engines in a run is the mismatch the scenario describes, not the
integrator; and it keeps the plant 16x more accurate than the controller's
own 8-substep model. ``MujocoURDFPlant(..., substeps=k)`` changes it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...model.robot import PRISMATIC, REVOLUTE, Robot
from .base import PlantSpec
from .body import plant_robot
from .friction import plant_body, plant_friction, stable_substeps
from .mujoco import (
    FRICTION_SOLIMP,
    FRICTION_SOLREF,
    INTEGRATOR,
    MujocoEngine,
    MujocoError,
    _one_line,
    mujoco,
)
from .urdf_prep import urdf_xml

# The payload's body name: not a URDF link name anyone uses.
PAYLOAD_BODY = "robotmpc_payload"


def urdf_mjcf_spec(spec: PlantSpec, robot: Robot, urdf, timestep: float, friction=None):
    """MuJoCo's spec (`mujoco.MjSpec`) of the plant ``spec`` makes of ``robot``.

    Parameters
    ----------
    spec : PlantSpec
        ``payload_kg`` at ``payload_offset``; the joint friction.
    robot : Robot
        The controller's (nominal) arm.
    urdf : path
        The URDF ``robot`` was read from.
    timestep : float
        MuJoCo's integration step [s].
    friction : (ndarray (n,), ndarray (n,)), optional
        Viscous [N m s/rad] and Coulomb [N m] friction per chain joint;
        default `plant_friction` of ``spec`` (its fields, or the URDF's).

    Returns
    -------
    mujoco.MjSpec
        Not yet compiled.

    Raises
    ------
    ValueError
        The file is not the robot's (`MujocoError`), MuJoCo cannot parse it,
        or ``spec`` does not fit the robot.
    """
    robot = plant_robot(spec, robot)
    viscous, coulomb = plant_friction(spec, robot) if friction is None else friction
    if not (timestep > 0.0 and np.isfinite(timestep)):
        raise ValueError(f"timestep must be positive and finite, got {timestep!r}")
    xml = urdf_xml(robot, urdf)
    try:
        mj = mujoco.MjSpec.from_string(xml)
    except ValueError as exc:
        raise MujocoError(f"MuJoCo cannot read the URDF of robot {robot.name!r} ({urdf}): {_one_line(exc)}") from None
    mj.option.timestep = float(timestep)
    mj.option.gravity = [float(g) for g in robot.gravity]
    mj.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{INTEGRATOR}")
    mj.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    mj.compiler.fusestatic = True
    unlimited = mujoco.mjtLimited.mjLIMITED_FALSE
    by_name = {j.name: j for j in mj.joints}
    for i, name in enumerate(robot.joint_names):
        joint = by_name.get(name)
        if joint is None:
            raise MujocoError(f"MuJoCo's model of {urdf} has no joint {name!r} (robot {robot.name!r}'s chain)")
        joint.limited = unlimited
        joint.actfrclimited = unlimited
        joint.armature = 0.0
        joint.stiffness = [0.0, 0.0, 0.0]
        joint.damping = [float(viscous[i]), 0.0, 0.0]  # linear coefficient first
        joint.frictionloss = float(coulomb[i])
        joint.solref_friction = list(FRICTION_SOLREF)
        joint.solimp_friction = list(FRICTION_SOLIMP)
        motor = mj.add_actuator(name=f"u_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        motor.set_to_motor()
        motor.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        motor.ctrllimited = unlimited
        motor.forcelimited = unlimited
    if spec.payload_kg > 0.0:
        tip = mj.body(robot.tip)
        if tip is None:
            raise MujocoError(f"MuJoCo's model of {urdf} has no body {robot.tip!r} (robot {robot.name!r}'s tip)")
        tip.add_body(
            name=PAYLOAD_BODY,
            pos=[0.0, 0.0, float(spec.payload_offset)],
            # the inertial frame at the body's origin, said explicitly: left unset
            # (NaN), MuJoCo 4.1 puts it at ``pos`` again, or loses it when fusing
            ipos=[0.0, 0.0, 0.0],
            iquat=[1.0, 0.0, 0.0, 0.0],
            mass=float(spec.payload_kg),
            inertia=[0.0, 0.0, 0.0],  # a point mass: welded, it is fused into the tip body
            explicitinertial=True,
        )
    return mj


def _kind(model, i: int) -> str | None:
    t = int(model.jnt_type[i])
    if t == int(mujoco.mjtJoint.mjJNT_HINGE):
        return REVOLUTE
    if t == int(mujoco.mjtJoint.mjJNT_SLIDE):
        return PRISMATIC
    return None


def check_model(model, robot: Robot, urdf) -> None:
    """Refuse a compiled model whose joints are not ``robot``'s chain in its order.

    Raises
    ------
    MujocoError
        Naming the first difference.
    """
    names = tuple(model.joint(i).name for i in range(model.njnt))
    if names != robot.joint_names:
        raise MujocoError(
            f"MuJoCo's model of {urdf} has joints {list(names)}, robot {robot.name!r} has {list(robot.joint_names)}: "
            "the plant needs the chain's joints, in its order, and no other"
        )
    for i, joint in enumerate(robot.joints):
        if _kind(model, i) != joint.kind or model.jnt_qposadr[i] != i or model.jnt_dofadr[i] != i:
            raise MujocoError(f"MuJoCo's joint {joint.name!r} is not one {joint.kind} coordinate at index {i}")
    if model.nq != robot.nq or model.nv != robot.nq or model.nu != robot.nq or model.neq:
        raise MujocoError(
            f"MuJoCo's model of {urdf} has nq = {model.nq}, nv = {model.nv}, nu = {model.nu}, "
            f"{model.neq} equality constraints; robot {robot.name!r} needs {robot.nq}, {robot.nq}, {robot.nq}, 0"
        )


class MujocoURDFPlant(MujocoEngine):
    """Any serial arm's plant simulated by MuJoCo from its URDF (see module docstring).

    Parameters
    ----------
    spec : PlantSpec
        ``engine = "mujoco"``; payload, per-joint friction (``dof`` = n),
        noise and delay. Mass scales are refused.
    robot : Robot
        The controller's (nominal) arm; ``robot.dt`` is the period T.
    urdf : path
        The URDF ``robot`` was read from (checked by SHA-256).
    substeps : int, optional
        MuJoCo RK4 steps per period (default ``robot.plant_substeps``, or
        more with viscous friction: `stable_substeps`).

    Raises
    ------
    ValueError
        A bad ``spec`` for this robot (wrong-length friction, mass scales),
        or `MujocoError`: the wrong file, or a model MuJoCo cannot compile or
        whose joints are not the chain's.

    Notes
    -----
    State ``x = [q1, dq1, ..., qn, dqn]`` (rad, rad/s; m, m/s), input
    ``u = [u1, ..., un]`` (N m; N), as for `robotmpc.native.arm.Arm`.
    """

    def __init__(self, spec: PlantSpec, robot: Robot, urdf, substeps: int | None = None):
        if spec.engine != "mujoco":
            raise ValueError(
                f'plant.engine is {spec.engine!r}: MujocoURDFPlant simulates engine = "mujoco" '
                "(use robotmpc.sim.plants.make_plant)"
            )
        if not isinstance(robot, Robot):
            raise TypeError(f"robot must be a Robot, got {type(robot).__name__}")
        friction = plant_friction(spec, plant_robot(spec, robot))
        if substeps is None:
            substeps = stable_substeps(plant_body(spec, robot), friction[0], robot.plant_substeps, robot.dt)
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        self.robot = robot
        self.urdf = Path(urdf)
        self.substeps = substeps
        self.timestep = robot.dt / substeps
        self.mjspec = urdf_mjcf_spec(spec, robot, self.urdf, self.timestep, friction)
        try:
            self.model = self.mjspec.compile()
        except ValueError as exc:
            raise MujocoError(
                f"MuJoCo cannot compile robot {robot.name!r}'s plant ({self.urdf}): {_one_line(exc)}"
            ) from None
        check_model(self.model, robot, self.urdf)
        self.data = mujoco.MjData(self.model)
        self._constrained = bool(friction[1].any())
        super().__init__(spec, robot.dt, n=robot.nq, what=f"robot {robot.name!r}", friction=friction)

    def to_dict(self) -> dict:
        return {
            "engine": "mujoco",
            "spec": self.spec.to_dict(),
            "robot": self.robot.name,
            "robot_digest": self.robot.digest(),
            "urdf": str(self.urdf),
            "urdf_sha256": self.robot.source_sha256,
            **self._engine_record(),
        }
