"""Joint friction in both plants, against oracles that share none of their code.

- pinocchio's ABA on the URDF with the friction torques added, integrated by
  scipy's Radau (rtol = atol = 1e-12), is the reference period;
- an exhaustive active-set enumeration (every one of the 3^n sets, each
  checked against the KKT conditions) is the reference box-constrained QP;
- the URDF's own ``<dynamics damping friction>`` attributes, read here with
  the standard library's XML parser, are the reference friction values.

The arm is the xArm7 of example-robot-data: its own damping (10 ... 2 N m
s/rad) on a wrist of 1.4e-4 kg m^2 made both plants blow up in the first
period at the 16 substeps a frictionless plant takes. Measured worst errors
at these seeds: one period at the file's damping (75 substeps) 5.4e-7 on both
engines against Radau; sliding with Coulomb friction 7.4e-11 on both; the two
engines with light damping 1e-15 apart; the QP 1e-15 from the enumeration.
"""

from __future__ import annotations

import itertools
import sysconfig
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from robotmpc.model.contract import InputError
from robotmpc.model.params import ArmParams
from robotmpc.sim.plants import PlantSpec, make_plant
from robotmpc.sim.plants.friction import FrictionRK4, box_qp

pin = pytest.importorskip("pinocchio")
pytest.importorskip("mujoco")
solve_ivp = pytest.importorskip("scipy.integrate").solve_ivp

from robotmpc.native.arm import Arm  # noqa: E402
from robotmpc.sim.plants.mujoco_urdf import MujocoURDFPlant  # noqa: E402

ERD = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
XARM = ERD / "xarm_description" / "urdf" / "xarm7.urdf"
pytestmark = pytest.mark.skipif(not XARM.is_file(), reason="example-robot-data is not installed")
SEED = 20261225
ENGINES = ("model", "mujoco")


@pytest.fixture(scope="module")
def xarm():
    arm = Arm.from_urdf(XARM)
    model = pin.buildModelFromUrdf(str(XARM))
    assert tuple(model.names)[1:] == arm.robot.joint_names
    return arm, model, model.createData()


def _file_dynamics(path: Path, joints) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's ``<dynamics damping friction>`` as the file writes it (0 where absent)."""
    by_name = {j.get("name"): j for j in ET.parse(path).getroot().findall("joint")}  # not a transmission's
    damping, friction = [], []
    for name in joints:
        dyn = by_name[name].find("dynamics")
        damping.append(float(dyn.get("damping", 0.0)) if dyn is not None else 0.0)
        friction.append(float(dyn.get("friction", 0.0)) if dyn is not None else 0.0)
    return np.array(damping), np.array(friction)


def _state(q, dq) -> np.ndarray:
    x = np.empty(2 * len(q))
    x[0::2], x[1::2] = q, dq
    return x


def _reference_period(model, data, q, dq, u, viscous, coulomb, dt) -> np.ndarray:
    """One period of pinocchio's dynamics with ``-B dq - c sign(dq)`` (Radau, 1e-12)."""
    n = len(q)

    def rate(_t, s):
        v = s[n:]
        return np.concatenate([v, pin.aba(model, data, s[:n], v, u - viscous * v - coulomb * np.sign(v))])

    end = solve_ivp(rate, (0.0, dt), np.concatenate([q, dq]), method="Radau", rtol=1e-12, atol=1e-12).y[:, -1]
    return _state(end[:n], end[n:])


def _plants(arm, spec_kwargs):
    return {
        e: make_plant(PlantSpec(engine=e, dof=arm.nq, **spec_kwargs), arm.robot, arm=arm, urdf=XARM) for e in ENGINES
    }


def test_friction_urdf_takes_each_joints_damping_and_friction_from_the_file_on_both_plants(xarm):
    arm, _, _ = xarm
    damping, friction = _file_dynamics(XARM, arm.robot.joint_names)
    assert damping.tolist() == [10.0, 10.0, 5.0, 5.0, 5.0, 2.0, 2.0] and friction.tolist() == [1.0] * 7
    for engine, plant in _plants(arm, {"friction": "urdf"}).items():
        np.testing.assert_array_equal(plant.viscous, damping, err_msg=engine)
        np.testing.assert_array_equal(plant.coulomb, friction, err_msg=engine)
        record = plant.to_dict()["friction"]  # a run record says what the plant had
        assert record["source"] == "urdf" and record["viscous"] == damping.tolist(), engine
        assert record["coulomb"] == friction.tolist(), engine
    # By default the plant is the controller's friction-free model, whatever the file says.
    for engine, plant in _plants(arm, {}).items():
        assert not plant.viscous.any() and not plant.coulomb.any(), engine


def test_the_files_damping_is_stable_on_both_plants_and_matches_a_stiff_solver(xarm):
    """The substeps follow the damping (75, not 16) and a period is accurate on both engines."""
    arm, model, data = xarm
    damping, _ = _file_dynamics(XARM, arm.robot.joint_names)
    plants = _plants(arm, {"viscous": tuple(damping)})
    rng = np.random.default_rng(SEED)
    lower, upper = arm.robot.position_limits
    worst = dict.fromkeys(ENGINES, 0.0)
    for _ in range(8):
        q, dq = rng.uniform(lower, upper), rng.uniform(-1.0, 1.0, arm.nq)
        u = rng.uniform(-0.3, 0.3, arm.nq) * arm.robot.effort_limits
        ref = _reference_period(model, data, q, dq, u, damping, np.zeros(arm.nq), arm.dt)
        for engine, plant in plants.items():
            worst[engine] = max(worst[engine], np.abs(plant.step(_state(q, dq), u) - ref).max())
    assert all(plant.substeps > arm.robot.plant_substeps for plant in plants.values())
    assert max(worst.values()) < 1e-5, worst


def test_at_the_frictionless_substeps_the_files_damping_blows_up_both_engines(xarm):
    """Why the substeps follow the damping: at 16, explicit RK4 is unstable on the wrist."""
    from robotmpc.sim.plants.mujoco import MujocoError

    arm, model, data = xarm
    damping, _ = _file_dynamics(XARM, arm.robot.joint_names)
    rng = np.random.default_rng(SEED + 1)
    q, dq = rng.uniform(*arm.robot.position_limits), rng.uniform(-1.0, 1.0, arm.nq)
    u = pin.rnea(model, data, q, np.zeros(arm.nq), np.zeros(arm.nq))
    ref = _reference_period(model, data, q, dq, u, damping, np.zeros(arm.nq), arm.dt)
    fixed = MujocoURDFPlant(
        PlantSpec(engine="mujoco", dof=arm.nq, viscous=tuple(damping)), arm.robot, XARM, substeps=16
    )
    with pytest.raises(MujocoError, match="unstable"):
        fixed.step(_state(q, dq), u)
    model_16 = FrictionRK4(arm, damping, np.zeros(arm.nq), 16)
    try:
        assert np.abs(model_16.step(_state(q, dq), u) - ref).max() > 1.0
    except InputError as exc:  # the compiled dynamics refuse the runaway state: blown up too
        assert "outside its bound" in str(exc)


def test_with_viscous_friction_alone_the_two_engines_agree(xarm):
    arm, model, data = xarm
    plants = _plants(arm, {"viscous": (0.5, 0.5, 0.3, 0.3, 0.2, 0.1, 0.1)})
    rng = np.random.default_rng(SEED + 2)
    for _ in range(5):
        q, dq = rng.uniform(*arm.robot.position_limits), rng.uniform(-1.0, 1.0, arm.nq)
        u = pin.rnea(model, data, q, dq, rng.uniform(-5.0, 5.0, arm.nq))  # accelerations of a few rad/s^2
        x = _state(q, dq)
        np.testing.assert_allclose(plants["model"].step(x, u), plants["mujoco"].step(x, u), rtol=0, atol=1e-12)


def test_a_sliding_joint_feels_ideal_coulomb_friction_on_both_plants(xarm):
    """Every joint sliding for the whole period: the friction is exactly ``-c sign(dq)``."""
    arm, model, data = xarm
    coulomb = np.full(arm.nq, 0.01)
    plants = _plants(arm, {"coulomb": tuple(coulomb)})
    rng = np.random.default_rng(SEED + 3)
    lower, upper = arm.robot.position_limits
    for _ in range(4):
        q = rng.uniform(lower + 0.3, upper - 0.3)
        dq = rng.choice([-1.0, 1.0], arm.nq) * rng.uniform(1.5, 2.5, arm.nq)
        u = pin.rnea(model, data, q, dq, np.zeros(arm.nq))  # what moves it is mostly the friction
        ref = _reference_period(model, data, q, dq, u, np.zeros(arm.nq), coulomb, arm.dt)
        assert (np.sign(ref[1::2]) == np.sign(dq)).all()  # no joint stopped: ideal Coulomb is defined
        for engine, plant in plants.items():
            np.testing.assert_allclose(plant.step(_state(q, dq), u), ref, rtol=0, atol=1e-8, err_msg=engine)


def test_static_friction_holds_a_joint_at_rest(xarm):
    """From rest, gravity compensated and 0.9 of each joint's friction more: the model engine
    stays at rest to rounding; MuJoCo's soft constraint lets it creep, far less than without."""
    arm, model, data = xarm
    _, friction = _file_dynamics(XARM, arm.robot.joint_names)
    held = _plants(arm, {"coulomb": tuple(friction)})
    free = _plants(arm, {})
    rng = np.random.default_rng(SEED + 4)
    for _ in range(3):
        q = rng.uniform(*arm.robot.position_limits)
        x = _state(q, np.zeros(arm.nq))
        u = pin.rnea(model, data, q, np.zeros(arm.nq), np.zeros(arm.nq)) + 0.9 * friction * rng.choice([-1, 1], arm.nq)
        y = x
        for _ in range(10):
            y = held["model"].step(y, u)
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-12)
        creep = np.abs(held["mujoco"].step(x, u)[1::2])
        moved = np.abs(free["mujoco"].step(x, u)[1::2])
        assert creep.max() < 0.1 and creep.max() < 0.01 * moved.max(), (creep, moved)
        # Past the friction the arm moves: 1.1 of it on every joint is not held.
        push = u + 0.2 * friction * np.sign(u - pin.rnea(model, data, q, np.zeros(arm.nq), np.zeros(arm.nq)))
        assert np.abs(held["model"].step(x, push)[1::2]).max() > 1e-3


def _kkt_minimiser(a, g, c):
    """``argmin_{|f| <= c} f'af/2 + g'f`` by trying every active set against the KKT conditions."""
    n = len(g)
    best = None
    for sides in itertools.product((-1, 0, 1), repeat=n):
        side = np.array(sides)
        free = side == 0
        f = np.where(free, 0.0, side * c)
        if free.any():
            f[free] = np.linalg.solve(a[np.ix_(free, free)], -(g[free] + a[np.ix_(free, ~free)] @ f[~free]))
        if np.any(np.abs(f) > c * (1 + 1e-12) + 1e-15):
            continue
        lam = -(a @ f + g)
        if np.all(lam[side == 1] >= -1e-12) and np.all(lam[side == -1] <= 1e-12):
            value = f @ a @ f / 2 + g @ f
            if best is None or value < best[0]:
                best = (value, f)
    return best[1]


def test_the_box_qp_is_the_exact_minimiser():
    rng = np.random.default_rng(SEED + 5)
    for _ in range(300):
        n = int(rng.integers(1, 6))
        root = rng.normal(size=(n, n))
        a = root @ root.T + 0.1 * np.eye(n)  # not an M-matrix in general
        g = rng.normal(size=n) * 3.0
        c = rng.uniform(0.0, 2.0, n)
        c[rng.random(n) < 0.15] = 0.0
        f, active = box_qp(a, g, c)
        np.testing.assert_allclose(f, _kkt_minimiser(a, g, c), rtol=0, atol=1e-12)
        again, _ = box_qp(a, g, c, start=active)  # a warm start from the answer's own set
        np.testing.assert_allclose(again, f, rtol=0, atol=1e-14)


@pytest.mark.parametrize("engine", ENGINES)
def test_friction_urdf_on_the_paper_arms_parameters_is_refused(engine):
    with pytest.raises(ValueError, match="ArmParams has none"):
        make_plant(PlantSpec(engine=engine, friction="urdf"), ArmParams())
