"""Real arms' URDFs are read as before the bounds (issue 32, items 2 and 4).

The bundled robots (Panda, UR5, the paper's arm) and example-robot-data's
fixed-base arms (`ERD_ARMS`: file, chain, DoF, the joints locked by
default; tests/test_erd_arms.py runs them on both plants) are accepted with
their locked joints; Tiago's torso locked beyond its stroke is refused, and
the double pendulum (effort limit 0) is refused with the message it had
before the new checks. The bounds themselves: tests/test_urdf_bounds.py,
tests/test_urdf_numbers.py.
"""

from __future__ import annotations

import pytest
from test_urdf_bounds import ERD, _refused, needs_erd
from test_urdf_numbers import _attribute

from robotmpc import robots
from robotmpc.model.robot import LockedJoint
from robotmpc.model.urdf import read_urdf

# -- real arms read as before ------------------------------------------------------------------------


def test_the_bundled_robots_are_accepted():
    panda = robots.describe("panda")
    assert panda.nq == 7 and panda.locked_joints == (
        LockedJoint("panda_finger_joint1", 0.0, True),
        LockedJoint("panda_finger_joint2", 0.0, True),
    )
    assert panda.effort_limits.tolist() == [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
    assert robots.describe("ur5").nq == 6 and robots.describe("ur5").locked_joints == ()
    assert robots.describe("paper").nq == 2


# (file under example-robot-data, chain or None, its DoF, the joints locked by default).
ERD_ARMS = [
    ("kinova_description/robots/kinova.urdf", None, 6, ()),
    ("xarm_description/urdf/xarm7.urdf", None, 7, ()),
    ("z1_description/urdf/z1.urdf", None, 7, ()),
    ("so_arm_description/urdf/so101.urdf", None, 6, ()),
    ("finger_edu_description/robots/finger_edu.urdf", None, 3, ()),
    ("talos_data/robots/talos_left_arm.urdf", None, 7, ()),
    (
        "tiago_description/robots/tiago_no_hand.urdf",
        ["torso_lift_joint"] + [f"arm_{i}_joint" for i in range(1, 8)],
        8,
        ("head_1_joint", "head_2_joint", "wheel_left_joint", "wheel_right_joint"),
    ),
]


@needs_erd
@pytest.mark.parametrize(("file", "joints", "dof", "defaulted"), ERD_ARMS, ids=[a[0].split("/")[-1] for a in ERD_ARMS])
def test_example_robot_data_arms_are_accepted(file, joints, dof, defaulted):
    robot = read_urdf(ERD / file, joints)
    assert robot.nq == dof
    assert robot.locked_by_default == defaulted
    assert all(j.velocity > 0 and j.effort > 0 and j.lower < j.upper for j in robot.joints)


@needs_erd
def test_tiagos_torso_locked_beyond_its_stroke_is_refused():
    path = ERD / "tiago_description/robots/tiago_no_hand.urdf"
    arm = [f"arm_{i}_joint" for i in range(1, 8)]
    torso = path.read_text().split('<joint name="torso_lift_joint"')[1]
    upper = float(_attribute(torso, "limit", "upper"))
    _refused(
        path,
        "locked position 2 of joint 'torso_lift_joint' is outside its limits [0, 0.35]",
        joints=arm,
        locked={"torso_lift_joint": 2.0},
    )
    robot = read_urdf(path, arm, locked={"torso_lift_joint": upper})
    assert LockedJoint("torso_lift_joint", upper, True) in robot.locked_joints
    assert LockedJoint("head_1_joint", 0.0, False) in robot.locked_joints


@needs_erd
def test_the_double_pendulum_is_refused_as_before():
    """Its joints have effort limit 0: refused before the new checks, with the same message."""
    _refused(ERD / "double_pendulum_description/urdf/double_pendulum.urdf", "joint 'joint1' has effort limit 0.0")
