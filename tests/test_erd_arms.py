"""Every fixed-base arm of example-robot-data, on both plants (issue 32).

The arms are tests/test_urdf_real_arms.py's `ERD_ARMS` (Kinova, xArm7, Z1,
SO-101, FingerEdu, Talos's left arm, Tiago's torso and arm with its head and
wheels locked); the Panda and the UR5 are tests/test_robots.py's and
tests/test_plant_mujoco_urdf.py's. The double pendulum is refused for the
reason its file states (effort limit 0). For each arm:

- robotmpc's compiled model (`Arm.from_urdf`): M (`lagrange`), RNEA
  (`inverse_dynamics`) and forward dynamics against pinocchio (its own URDF
  parser, CRBA, RNEA and ABA, the other joints locked at ``Robot.locked``) at
  50 seeded points inside the joint limits (test_robots' `_samples`: full
  effort torques), to test_robots' TOL = 1e-10 relative;
- the MuJoCo plant (`make_plant`, engine "mujoco": MuJoCo compiles the
  arm's own file, welded links' inertials merged by
  robotmpc.sim.plants.urdf_prep): it compiles (before the merge, SO-101 and
  Talos's left arm were refused for a frame link's point mass, "inertia must
  have positive eigenvalues", and Tiago for its antenna's inertia, "must
  satisfy A + B >= C"), each chain joint's body has pinocchio's mass, and
  MuJoCo's own ``mj_forward`` accelerations equal pinocchio's ABA at the same
  points, to `ACC_TOL` relative;
- one period of the MuJoCo plant equals one of the model plant's
  `Arm.plant_step` (the same RK4, the same substeps), to `PERIOD_TOL`;
- it flies: the late-kick LMT run `robotmpc bench --robot` makes for it
  (`bench_scenarios`: a 3 s reach of at most a quarter of each joint's range,
  a velocity kick at 3.2 s, 6 s, C cycle), once on each engine: both end
  "stable", with the same J and trajectory to `RUN_TOL`.

Measured on this machine (MuJoCo 4.2.0, pinocchio 4.1.0, the seeds below),
as max |ours - reference| / max(1, |reference|_inf):

- compiled model against pinocchio: M, RNEA 3e-15, ABA 1.1e-14 (Tiago);
- MuJoCo against ABA: 4e-14 on six arms, 5.8e-12 on Tiago, whose wrist
  (4e-6 kg m^2, M's condition number ~5e6) reaches 1e6 rad/s^2 at full
  effort: rounding. `ACC_TOL` = 1e-9 leaves 170x. What it catches: the old
  urdf_prep's inertia lift moved FingerEdu's accelerations by 3.7e-9;
  dropping the welded links' inertials instead of merging them moves SO-101's
  (a 1e-9 kg frame link) by 1.5e-8 and the others by 0.5 to 4.5 (the xArm7 has
  no welded mass: nothing to drop);
- one period: 1.9e-13 (Tiago), 3e-14 or less elsewhere; `PERIOD_TOL` =
  1e-11, and the controller's own 8-substep `Arm.step` differs from it by
  1.6e-10 (FingerEdu) to 6e-9, so the test tells the integrator apart (it
  checks that too);
- runs: J within 1e-13 relative, states within 1e-12, torques within 1e-10
  (Tiago's, up to 181 N); `RUN_TOL` = 1e-9.

Cost: first-time builds of the seven models, C cycles and linear algebra are
~2 minutes on two cores; with them built the file takes seconds.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
mujoco = pytest.importorskip("mujoco")

from test_robots import _close, _interleave, _pin_model, _pin_q, _samples  # noqa: E402
from test_urdf_bounds import ERD  # noqa: E402
from test_urdf_real_arms import ERD_ARMS  # noqa: E402

from robotmpc.experiments.robot_option import bench_scenarios, robot_table  # noqa: E402
from robotmpc.experiments.runs import run_scenario  # noqa: E402
from robotmpc.model.urdf import URDFError, read_urdf  # noqa: E402
from robotmpc.native.arm import Arm  # noqa: E402
from robotmpc.sim.plants import PlantSpec, make_plant  # noqa: E402

pytestmark = pytest.mark.skipif(not ERD.is_dir(), reason="example-robot-data is not installed")

POINTS = 50
ACC_TOL = 1e-9
PERIOD_TOL = 1e-11
RUN_TOL = 1e-9
IDS = [file.split("/")[-1].removesuffix(".urdf") for file, *_ in ERD_ARMS]


@dataclasses.dataclass
class ErdArm:
    path: object
    joints: list | None  # as ERD_ARMS gives them (None: every movable joint)
    arm: Arm
    pin_model: object

    @property
    def robot(self):
        return self.arm.robot


@pytest.fixture(scope="module", params=ERD_ARMS, ids=IDS)
def erd(request) -> ErdArm:
    """One arm's compiled model (built on first use) and pinocchio's model of the same chain."""
    file, joints, dof, _ = request.param
    path = ERD / file
    arm = Arm.from_urdf(path, joints)
    robot = arm.robot
    assert robot.nq == dof
    return ErdArm(path, joints, arm, _pin_model(path, robot.joint_names, dict(robot.locked)))


def _mujoco_plant(erd: ErdArm):
    return make_plant(PlantSpec(engine="mujoco"), erd.robot, urdf=erd.path)


def _worst(ours, ref) -> float:
    """max |ours - ref| relative to max(1, |ref|_inf)."""
    ref = np.asarray(ref)
    return float(np.max(np.abs(np.asarray(ours) - ref))) / max(1.0, float(np.max(np.abs(ref))))


def test_the_compiled_model_matches_pinocchio(erd):
    arm, robot, model = erd.arm, erd.robot, erd.pin_model
    data = model.createData()
    name = robot.name
    for k, (q, dq, ddq, u) in enumerate(_samples(robot, seed=31, n=POINTS)):
        pq = _pin_q(model, q)
        mass = pin.crba(model, data, pq)
        _close(arm.lagrange(q, dq)[0], np.triu(mass) + np.triu(mass, 1).T, f"{name} M at sample {k}")
        _close(arm.inverse_dynamics(q, dq, ddq), pin.rnea(model, data, pq, dq, ddq), f"{name} RNEA at sample {k}")
        xdot = arm.forward_dynamics(_interleave(q, dq), u)
        _close(xdot[0::2], dq, f"{name} dq at sample {k}")
        _close(xdot[1::2], pin.aba(model, data, pq, dq, u), f"{name} ABA at sample {k}")


def test_the_mujoco_plant_compiles_with_one_body_per_joint_of_pinocchios_mass(erd):
    """What the old urdf_prep failed on (SO-101, Talos's left arm, Tiago): the plant compiles, has the
    chain's joints in order, and each joint moves one body whose mass (welded links merged into it) is
    the one pinocchio gives that joint."""
    robot, model = erd.robot, erd.pin_model
    plant = _mujoco_plant(erd)
    m = plant.model
    assert [m.joint(i).name for i in range(m.njnt)] == list(robot.joint_names)
    assert (m.nq, m.nv, m.nu) == (robot.nq,) * 3
    assert plant.substeps == robot.plant_substeps
    ours = np.array([m.body_mass[m.jnt_bodyid[i]] for i in range(m.njnt)])
    theirs = np.array([model.inertias[i].mass for i in range(1, model.njoints)])
    np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=0, err_msg=f"{robot.name}: body masses")
    # Nothing else moves: every body with mass is one of the joints' bodies.
    moving = {int(m.jnt_bodyid[i]) for i in range(m.njnt)}
    assert all(m.body_mass[b] == 0.0 for b in range(m.nbody) if b not in moving)


def test_mujocos_accelerations_match_pinocchios_aba(erd):
    robot, model = erd.robot, erd.pin_model
    data = model.createData()
    plant = _mujoco_plant(erd)
    m, d = plant.model, plant.data
    for k, (q, dq, _, u) in enumerate(_samples(robot, seed=32, n=POINTS)):
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, dq, u
        mujoco.mj_forward(m, d)
        ref = pin.aba(model, data, _pin_q(model, q), dq, u)
        err = _worst(d.qacc, ref)
        assert err <= ACC_TOL, f"{robot.name} at sample {k}: MuJoCo's qacc off pinocchio's ABA by {err:.3g} relative"


def test_one_period_of_the_mujoco_plant_equals_the_model_plants(erd):
    """Torques pinocchio's RNEA gives for accelerations up to 10 rad/s^2 (what an arm does; the full
    effort of a light wrist throws it rad away in one period). The 8-substep `Arm.step` must differ
    from the 16-substep plants by more than PERIOD_TOL, or the check could not tell the integrator."""
    arm, robot, model = erd.arm, erd.robot, erd.pin_model
    data = model.createData()
    plant = _mujoco_plant(erd)
    plant.reset()
    coarse = 0.0
    for k, (q, dq, ddq, _) in enumerate(_samples(robot, seed=33, n=POINTS)):
        x, u = _interleave(q, dq), pin.rnea(model, data, _pin_q(model, q), dq, ddq)
        ref = arm.plant_step(x, u)
        err = _worst(plant.step(x, u), ref)
        assert err <= PERIOD_TOL, f"{robot.name} at sample {k}: one MuJoCo period off Arm.plant_step by {err:.3g}"
        coarse = max(coarse, _worst(arm.step(x, u), ref))
    assert coarse > 10 * PERIOD_TOL, f"{robot.name}: 8 and 16 RK4 substeps differ by {coarse:.3g} only"


def test_the_bench_run_flies_on_both_plants_with_the_same_result(erd):
    """`robotmpc bench --robot`'s late-kick LMT run of the arm (a reach inside its limits: the plan's
    nominal torques within u_max, or the run would be refused), on engine "model" and on "mujoco"."""
    robot = erd.robot
    table = robot_table(str(erd.path), erd.joints)
    late = bench_scenarios(table)[0]
    # the same arm, its model at the substeps the bench chooses (read_urdf's "auto", within the tolerance)
    assert late.name.endswith("-lmt-late") and dataclasses.replace(late.arm, substeps=robot.substeps) == robot
    assert late.arm.substeps == read_urdf(erd.path, erd.joints, substeps="auto").substeps
    arm = erd.arm if late.arm == robot else Arm(late.arm)
    runs = {}
    for engine in ("model", "mujoco"):
        result = run_scenario(dataclasses.replace(late, plant=PlantSpec(engine=engine)), arm)
        s = result.summary
        assert result.plant["engine"] == engine
        assert result.backend == "c"
        assert s.verdict == "stable", f"{robot.name} on {engine}: {s.verdict} ({s.stop_reason})"
        assert s.steps == round(late.duration / robot.dt)
        # The kick took the arm off its plan and the controller brought it back.
        assert s.final_tracking_error < 0.1 * s.max_tracking_error
        runs[engine] = result
    model, mj = runs["model"], runs["mujoco"]
    assert mj.summary.J == pytest.approx(model.summary.J, rel=RUN_TOL)
    assert _worst(mj.trace.x, model.trace.x) <= RUN_TOL
    assert _worst(mj.trace.u, model.trace.u) <= RUN_TOL


def test_the_double_pendulum_is_refused_for_its_zero_effort_limit(tmp_path):
    """Its file gives joint1 effort="0" (read here with ElementTree): no torque, no arm to control.
    Refused before anything is built, by the model and by the benchmark's runs."""
    path = ERD / "double_pendulum_description/urdf/double_pendulum.urdf"
    joint1 = next(j for j in ET.parse(path).getroot().iter("joint") if j.get("name") == "joint1")
    assert float(joint1.find("limit").get("effort")) == 0.0
    gen = tmp_path / "gen"
    with pytest.raises(URDFError, match=r"joint 'joint1' has effort limit 0\.0"):
        Arm.from_urdf(path, directory=gen)
    assert not gen.exists()
    with pytest.raises(URDFError, match=r"joint 'joint1' has effort limit 0\.0"):
        bench_scenarios(robot_table(str(path)))
