"""The MuJoCo plant of any serial arm, compiled by MuJoCo from the robot's own URDF.

Oracles: the compiled model (`Arm.forward_dynamics`, `Arm.plant_step`) for
the nominal plant, which MuJoCo reads from the same file on its own; the
in-process CasADi functions of a changed `Robot` (fingers locked elsewhere,
a payload lumped into the tip body) where no compiled arm exists; and
pinocchio (its own URDF parser and ABA) with a point mass added to the tip
joint's inertia for the payload.

Tolerances (measured on this machine, MuJoCo 4.1.0, the seeds below):
- accelerations: max |qacc - fd| / max(1, |fd|_inf) over 200 points is
  5e-15 (paper), 3e-14 (Panda), 8e-15 (UR5); with viscous friction 1e-14 -
  2e-14; with a payload, against pinocchio and against the lumped tip body,
  4e-15 - 3e-14; fingers locked open, 2e-14. `ACC_TOL` = 1e-8 (the brief's)
  leaves six orders; anything physical (a wrong frame, inertia, locked
  position, payload place) shows at 1e-4 or more (opening the fingers, the
  smallest change here, moves every point by >= 2e-4).
- one period against `Arm.plant_step`: max-norm 9e-15 (paper), 2.5e-13
  (Panda), 5e-14 (UR5): the same RK4 with the same step over the same rigid
  body, so only the rounding of the accelerations differs. `PERIOD_TOL` =
  1e-11 is 40x the largest, and still tells the step apart: MuJoCo at 8
  substeps differs from the 16-substep map by up to 1.6e-6 (Panda), 7e-8
  (UR5), 1.6e-8 (paper).
- Coulomb friction, joints moving >= 2 ms from reversing: 7e-15 at 76 of 100
  points (the soft frictionloss saturates at -c sign(dq)); allowed 1e-6.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pin = pytest.importorskip("pinocchio")

from robotmpc import ArmParams, robots  # noqa: E402
from robotmpc.model.robot_functions import dynamics_functions  # noqa: E402
from robotmpc.model.urdf import read_urdf  # noqa: E402
from robotmpc.sim.plants import ModelPlant, PlantSpec, lumped_tip_payload, make_plant  # noqa: E402
from robotmpc.sim.plants.mujoco import MujocoError  # noqa: E402
from robotmpc.sim.plants.mujoco_urdf import MujocoURDFPlant  # noqa: E402
from robotmpc.sim.plants.urdf_prep import _matrix_rpy, _rpy_matrix  # noqa: E402

NAMES = ("paper", "panda", "ur5")
POINTS = 200
ACC_TOL = 1e-8
PERIOD_TOL = 1e-11
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
URDF = {hashlib.sha256(robots.path(n).read_bytes()).hexdigest(): robots.path(n) for n in NAMES}


@pytest.fixture(scope="module")
def arms():
    """The bundled robots' compiled models (built on first use)."""
    return {name: robots.load(name) for name in NAMES}


def _mj(**kwargs) -> PlantSpec:
    return PlantSpec(engine="mujoco", **kwargs)


def _plant(arm, spec=None, robot=None, **kwargs) -> MujocoURDFPlant:
    """The MuJoCo plant of ``robot`` (default ``arm.robot``), from the bundled file it was read from."""
    robot = robot or arm.robot
    return MujocoURDFPlant(spec or _mj(), robot, URDF[arm.robot.source_sha256], **kwargs)


def _points(robot, seed: int, n: int = POINTS):
    """Seeded (x, u): positions inside the joint limits (+-pi when unlimited), rates up to
    min(velocity limit, 3), efforts up to half the effort limits."""
    rng = np.random.default_rng(seed)
    lower, upper = robot.position_limits
    lower = np.where(np.isfinite(lower), lower, -np.pi)
    upper = np.where(np.isfinite(upper), upper, np.pi)
    for _ in range(n):
        x = np.empty(robot.nx)
        x[0::2] = rng.uniform(lower, upper)
        x[1::2] = rng.uniform(-1.0, 1.0, robot.nq) * np.minimum(robot.velocity_limits, 3.0)
        yield x, rng.uniform(-0.5, 0.5, robot.nq) * robot.effort_limits


def _rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def _casadi_fd(robot, prefix: str):
    f, _ = dynamics_functions(robot, prefix)
    return lambda x, u: np.asarray(f(x, u), dtype=float).ravel()


# ------------------------------------------------------------ the nominal plant


@pytest.mark.parametrize("name", NAMES)
def test_mujocos_accelerations_are_the_compiled_forward_dynamics(arms, name):
    arm = arms[name]
    plant = _plant(arm)
    worst = max(
        _rel(plant.accelerations(x, u), arm.forward_dynamics(x, u)[1::2]) for x, u in _points(arm.robot, seed=11)
    )
    assert worst <= ACC_TOL


@pytest.mark.parametrize("name", NAMES)
def test_one_period_is_the_compiled_plant_step(arms, name):
    arm = arms[name]
    plant = _plant(arm)
    assert plant.substeps == arm.robot.plant_substeps and plant.timestep == arm.robot.dt / plant.substeps
    worst = max(np.max(np.abs(plant.step(x, u) - arm.plant_step(x, u))) for x, u in _points(arm.robot, seed=12))
    assert worst <= PERIOD_TOL
    # the tolerance tells the step apart: half as many substeps is far outside it
    coarse = _plant(arm, substeps=arm.robot.plant_substeps // 2)
    worst = max(np.max(np.abs(coarse.step(x, u) - arm.plant_step(x, u))) for x, u in _points(arm.robot, seed=12))
    assert worst > 100 * PERIOD_TOL


def test_make_plant_builds_the_urdf_plant_and_the_model_engine_reuses_the_arm(arms):
    arm = arms["panda"]
    plant = make_plant(_mj(), arm.robot, urdf=robots.path("panda"))
    assert isinstance(plant, MujocoURDFPlant) and plant.n == 7
    d = plant.to_dict()
    assert d["engine"] == "mujoco" and d["robot"] == "panda" and d["substeps"] == 16 and "dof" not in d["spec"]
    model = make_plant(PlantSpec(), arm.robot, arm=arm)
    assert isinstance(model, ModelPlant) and model.arm is arm
    x, u = next(_points(arm.robot, seed=13))
    np.testing.assert_array_equal(model.step(x, u), arm.plant_step(x, u))
    np.testing.assert_allclose(plant.step(x, u), model.step(x, u), rtol=0, atol=PERIOD_TOL)


def test_the_model_has_the_chain_only_unlimited_and_without_contacts(arms):
    plant = _plant(arms["panda"])
    m = plant.model
    assert [m.joint(i).name for i in range(m.njnt)] == list(arms["panda"].robot.joint_names)
    assert not m.jnt_limited.any() and not m.jnt_actfrclimited.any() and not m.actuator_ctrllimited.any()
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_array_equal(m.opt.gravity, arms["panda"].robot.gravity)
    np.testing.assert_array_equal(m.dof_damping, 0.0)  # the URDF's 0.003 is not the nominal plant's
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 1.0)
    assert m.ngeom == 0  # visuals and collisions removed


# ------------------------------------------------------------ the payload


def _pin_model(robot, urdf, payload_kg: float = 0.0, offset: float = 0.0):
    """pinocchio's model of ``urdf``, the robot's locked joints locked, a point mass on the tip joint."""
    model = pin.buildModelFromUrdf(str(urdf))
    locked = dict(robot.locked)
    if locked:
        reference = pin.neutral(model)
        for name, value in locked.items():
            reference[model.joints[model.getJointId(name)].idx_q] = value
        model = pin.buildReducedModel(model, [model.getJointId(n) for n in locked], reference)
    assert tuple(list(model.names)[1:]) == robot.joint_names
    if payload_kg:
        tip = model.getJointId(robot.joint_names[-1])
        model.inertias[tip] = model.inertias[tip] + pin.Inertia(
            payload_kg, np.array([0.0, 0.0, offset]), np.zeros((3, 3))
        )
    return model


def _pin_q(model, q):
    out = np.zeros(model.nq)
    for i, joint in enumerate(list(model.joints)[1:]):
        if joint.nq == 2:  # continuous: (cos, sin)
            out[joint.idx_q : joint.idx_q + 2] = np.cos(q[i]), np.sin(q[i])
        else:
            out[joint.idx_q] = q[i]
    return out


@pytest.mark.parametrize("name, payload_kg, offset", [("paper", 1.0, 0.43), ("panda", 2.0, 0.107), ("ur5", 3.0, 0.1)])
def test_a_payload_is_a_point_mass_at_the_tip_as_pinocchio_computes_it(arms, name, payload_kg, offset):
    arm = arms[name]
    robot = arm.robot
    plant = _plant(arm, _mj(payload_kg=payload_kg, payload_offset=offset))
    model = _pin_model(robot, robots.path(name), payload_kg, offset)
    data = model.createData()
    worst = change = 0.0
    for x, u in _points(robot, seed=21, n=50):
        ref = pin.aba(model, data, _pin_q(model, x[0::2]), x[1::2], u)
        worst = max(worst, _rel(plant.accelerations(x, u), ref))
        change = max(change, _rel(ref, arm.forward_dynamics(x, u)[1::2]))
    assert worst <= ACC_TOL
    assert change > 1e-2  # the payload matters: the test would see it missing


@pytest.mark.parametrize("name", NAMES)
def test_the_model_engine_lumps_the_same_payload_into_the_tip_body(arms, name):
    arm = arms[name]
    spec = PlantSpec(payload_kg=1.5, payload_offset=-0.05)
    lumped = ModelPlant.params_for(spec, arm.robot)
    assert lumped == lumped_tip_payload(arm.robot, 1.5, -0.05) and lumped.digest() != arm.robot.digest()
    assert lumped.joints[:-1] == arm.robot.joints[:-1]
    fd = _casadi_fd(lumped, f"lumped_{name}")
    plant = _plant(arm, _mj(payload_kg=1.5, payload_offset=-0.05))
    worst = max(_rel(plant.accelerations(x, u), fd(x, u)[1::2]) for x, u in _points(arm.robot, seed=22, n=50))
    assert worst <= ACC_TOL


def test_the_model_engine_builds_and_steps_a_robot_with_a_payload(arms, tmp_path):
    """The paper robot (2 joints: a few seconds to build): the lumped arm's period is MuJoCo's."""
    robot = arms["paper"].robot
    model = make_plant(PlantSpec(payload_kg=1.0, payload_offset=0.43), robot, arm=arms["paper"], directory=tmp_path)
    assert model.arm is not arms["paper"] and model.params.joints[-1].body.mass == pytest.approx(5.5)
    plant = _plant(arms["paper"], _mj(payload_kg=1.0, payload_offset=0.43))
    worst = max(np.max(np.abs(plant.step(x, u) - model.step(x, u))) for x, u in _points(robot, seed=23, n=50))
    assert worst <= PERIOD_TOL


# ------------------------------------------------------------ locked joints


def test_panda_fingers_locked_open_change_mujocos_model_as_they_change_ours(arms):
    closed = arms["panda"].robot
    joints = closed.joint_names
    opened = read_urdf(robots.path("panda"), joints, locked=dict.fromkeys(FINGERS, 0.04))
    assert dict(opened.locked) == dict.fromkeys(FINGERS, 0.04) and opened.source_sha256 == closed.source_sha256
    ours_open = _casadi_fd(opened, "panda_open")
    mj_open, mj_closed = _plant(arms["panda"], robot=opened), _plant(arms["panda"])
    worst, smallest = 0.0, 1.0
    for x, u in _points(closed, seed=31, n=POINTS):
        a_open, a_closed = mj_open.accelerations(x, u), mj_closed.accelerations(x, u)
        ref_open, ref_closed = ours_open(x, u)[1::2], arms["panda"].forward_dynamics(x, u)[1::2]
        worst = max(worst, _rel(a_open, ref_open))
        delta = ref_open - ref_closed
        # MuJoCo's change is ours, to 1e-6 of the change itself
        assert np.max(np.abs((a_open - a_closed) - delta)) <= 1e-6 * np.max(np.abs(delta))
        smallest = min(smallest, _rel(ref_open, ref_closed))
    assert worst <= ACC_TOL
    assert smallest > 1e-7  # opening the fingers moves every sampled point measurably
    # and the finger bodies are welded to the hand, not joints
    assert mj_open.model.njnt == 7 and mj_open.model.neq == 0


def test_a_locked_joints_origin_survives_the_rpy_round_trip():
    rng = np.random.default_rng(41)
    angles = [rng.uniform(-np.pi, np.pi, 3) for _ in range(500)]
    angles += [np.array([r, s * np.pi / 2, y]) for r, y in rng.uniform(-np.pi, np.pi, (20, 2)) for s in (-1, 1)]
    for rpy in angles:
        r = _rpy_matrix(*rpy)
        assert np.max(np.abs(_rpy_matrix(*_matrix_rpy(r)) - r)) <= 1e-12


# ------------------------------------------------------------ friction


@pytest.mark.parametrize("name", NAMES)
def test_viscous_friction_per_joint_is_minus_b_dq(arms, name):
    arm = arms[name]
    n = arm.robot.nq
    b = tuple(np.round(np.linspace(0.5, 2.0, n), 3))
    plant = _plant(arm, _mj(dof=n, viscous=b))
    np.testing.assert_array_equal(plant.model.dof_damping, b)
    worst = max(
        _rel(plant.accelerations(x, u), arm.forward_dynamics(x, u - np.array(b) * x[1::2])[1::2])
        for x, u in _points(arm.robot, seed=51)
    )
    assert worst <= ACC_TOL


def test_coulomb_friction_per_joint_opposes_a_fast_motion(arms):
    """Moving fast (the joint does not reverse within MuJoCo's 1 ms friction time
    constant), MuJoCo's soft frictionloss saturates at the ideal -c sign(dq)."""
    arm = arms["ur5"]
    c = (3.0, 2.0, 1.5, 1.0, 0.5, 0.25)
    plant = _plant(arm, _mj(dof=6, coulomb=c))
    checked = 0
    for x, u in _points(arm.robot, seed=52, n=100):
        x[1::2] = np.sign(x[1::2]) * np.maximum(np.abs(x[1::2]), 1.0)
        ref = arm.forward_dynamics(x, u - np.array(c) * np.sign(x[1::2]))[1::2]
        if np.all(np.abs(x[1::2]) > 2e-3 * np.abs(ref)):  # > 2 ms from reversing
            assert _rel(plant.accelerations(x, u), ref) <= 1e-6
            checked += 1
    assert checked >= 50


def test_measurement_noise_has_one_entry_per_state(arms):
    std = tuple([0.0, 1e-3] * 7)
    plant = _plant(arms["panda"], _mj(dof=7, noise_std=std, noise_seed=3))
    x = np.zeros(14)
    y = np.array([plant.measure(x) for _ in range(2000)])
    np.testing.assert_array_equal(y[:, 0::2], 0.0)
    np.testing.assert_allclose(y[:, 1::2].std(axis=0), 1e-3, rtol=0.1)


# ------------------------------------------------------------ refusals


def _one_line_error(exc_info, *fragments):
    text = str(exc_info.value)
    assert "\n" not in text
    for f in fragments:
        assert f in text, text


@pytest.mark.parametrize(
    "kwargs, fragments",
    [
        ({"dof": 7, "viscous": (0.1,) * 6}, ["plant.viscous must be a list of 7 numbers"]),
        ({"dof": 7, "noise_std": (0.1,) * 7}, ["plant.noise_std must be a list of 14 numbers"]),
        ({"viscous": (0.1,) * 7}, ["plant.viscous must be a list of 2 numbers", "set plant.dof"]),
        ({"dof": 0}, ["plant.dof must be an integer >= 1"]),
        ({"dof": True}, ["plant.dof must be an integer >= 1"]),
    ],
)
def test_a_wrong_length_per_joint_field_is_one_clear_error(kwargs, fragments):
    with pytest.raises(ValueError) as exc:
        _mj(**kwargs)
    _one_line_error(exc, *fragments)


@pytest.mark.parametrize(
    "spec, fragments",
    [
        (_mj(viscous=(0.1, 0.1)), ["plant.viscous has 2 entries", "robot 'panda' has 7 joints", "plant.dof = 7"]),
        (_mj(dof=6, viscous=(0.1,) * 6), ["plant.dof = 6 but robot 'panda' has 7 joints"]),
        (_mj(m2_scale=1.2), ["plant.m1_scale and plant.m2_scale", "robot 'panda'"]),
    ],
)
def test_a_spec_that_does_not_fit_the_robot_is_one_clear_error(arms, spec, fragments):
    with pytest.raises(ValueError) as exc:
        make_plant(spec, arms["panda"].robot, urdf=robots.path("panda"))
    _one_line_error(exc, *fragments)


def test_the_model_engine_refuses_a_wrong_spec_before_building(arms, tmp_path):
    with pytest.raises(ValueError) as exc:
        make_plant(PlantSpec(m1_scale=0.5), arms["panda"].robot, directory=tmp_path)
    _one_line_error(exc, "plant.m1_scale")
    with pytest.raises(ValueError) as exc:
        make_plant(PlantSpec(dof=6), arms["panda"].robot, directory=tmp_path)
    _one_line_error(exc, "plant.dof = 6")
    assert not any(tmp_path.iterdir())


def test_the_urdf_must_be_given_and_be_the_robots_file(arms):
    panda = arms["panda"].robot
    with pytest.raises(ValueError) as exc:
        make_plant(_mj(), panda)
    _one_line_error(exc, "pass urdf=")
    with pytest.raises(MujocoError) as exc:
        make_plant(_mj(), panda, urdf=robots.path("ur5"))
    _one_line_error(exc, "is not the file robot 'panda' was read from")
    with pytest.raises(ValueError) as exc:
        make_plant(_mj(), ArmParams(), urdf="x.urdf")
    _one_line_error(exc, "urdf is for a Robot")


def test_a_robot_whose_joint_order_is_not_mujocos_is_refused(arms):
    ur5 = arms["ur5"].robot
    shuffled = dataclasses.replace(ur5, joints=ur5.joints[::-1])
    with pytest.raises(MujocoError) as exc:
        MujocoURDFPlant(_mj(), shuffled, robots.path("ur5"))
    _one_line_error(exc, "has joints", "in its order")
