"""A URDF's values are read within bounds (issue 32, items 2 and 4): every number, the chain's length, locked joints, gravity.

Each value the physics cannot take is one `URDFError` naming its element
before anything is built, and each value just inside its bound is read as
written; a chain above the joint cap is refused before the build is looked
for and in seconds however long it is; a locked position must lie inside
its joint's limits (a continuous joint has none) and the joints locked by
default are recorded; gravity must be three finite numbers within its cap
and is checked before the file is read. The files are tests/robots/rpr.urdf
edited one attribute at a time and chains written out here (the helpers of
tests/test_urdf_bounds.py); the oracle is the file's text itself.
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from test_urdf_bounds import RPR, RPR_CHAIN, _chain, _edited, _refused

from robotmpc.model.robot import LockedJoint
from robotmpc.model.urdf import URDFError, read_urdf
from robotmpc.model.urdf_checks import MAX_GRAVITY, MAX_INERTIA, MAX_MASS, MAX_OFFSET
from robotmpc.model.urdf_tree import MAX_CHAIN_JOINTS
from robotmpc.native.arm import Arm

# -- every number ------------------------------------------------------------------------------------

SLIDE_ORIGIN = '<origin xyz="0 0.05 0" rpy="0.2 0 -0.3"/>'
UPPER_COM = '<origin xyz="0.05 0.12 0.02" rpy="0.3 -0.2 0.5"/>'
ROD_INERTIA = 'ixx="0.001" ixy="0.0001" ixz="0" iyy="0.02" iyz="0" izz="0.02"'
SLIDE_LIMIT = '<limit effort="200" lower="-0.1" upper="0.2" velocity="0.5"/>'

# (old, new, the words of the one error): each a value the physics cannot take.
BAD_NUMBERS = {
    "origin xyz nan": (SLIDE_ORIGIN, '<origin xyz="nan 0.05 0" rpy="0.2 0 -0.3"/>', ["joint 'slide'", "finite"]),
    "origin xyz inf": (SLIDE_ORIGIN, '<origin xyz="0 inf 0"/>', ["joint 'slide'", "finite"]),
    "origin xyz words": (SLIDE_ORIGIN, '<origin xyz="a b c"/>', ["joint 'slide'", 'xyz="a b c"', "3 numbers"]),
    "origin xyz two numbers": (SLIDE_ORIGIN, '<origin xyz="0 0.05"/>', ["joint 'slide'", "3 numbers"]),
    "origin xyz 1e300": (SLIDE_ORIGIN, '<origin xyz="1e300 0 0"/>', ["joint 'slide'", "MAX_OFFSET = 100 m"]),
    "origin xyz above the cap": (
        SLIDE_ORIGIN,
        f'<origin xyz="0 0 {-MAX_OFFSET * 1.000001!r}"/>',
        [f"<origin xyz> is {-MAX_OFFSET * 1.000001:.12g} m, beyond MAX_OFFSET"],
    ),
    "origin rpy nan": (SLIDE_ORIGIN, '<origin xyz="0 0.05 0" rpy="0.2 nan -0.3"/>', ["joint 'slide'", "rpy"]),
    "origin rpy inf": (SLIDE_ORIGIN, '<origin rpy="0 0 -inf"/>', ["joint 'slide'", "rpy", "finite"]),
    "centre of mass nan": (UPPER_COM, '<origin xyz="0.05 nan 0.02"/>', ["link 'upper' <inertial>", "finite"]),
    "centre of mass inf": (UPPER_COM, '<origin xyz="0.05 0 -inf"/>', ["link 'upper' <inertial>", "finite"]),
    "visual origin words": (
        '<link name="tool"/>',
        '<link name="tool"><visual><origin xyz="1 2"/></visual></link>',
        ["link 'tool' <visual>", "3 numbers"],
    ),
    "axis words": ('<axis xyz="0 0.6 0.8"/>', '<axis xyz="0 y 0.8"/>', ["joint 'shoulder'", "3 numbers"]),
    "axis nan": ('<axis xyz="0 0.6 0.8"/>', '<axis xyz="0 nan 0.8"/>', ["joint 'shoulder'", "finite"]),
    "mass nan": ('<mass value="3.2"/>', '<mass value="nan"/>', ["link 'upper'", "must be finite"]),
    "mass inf": ('<mass value="3.2"/>', '<mass value="inf"/>', ["link 'upper'", "must be finite"]),
    "mass words": ('<mass value="3.2"/>', '<mass value="heavy"/>', ["link 'upper'", "must be a number"]),
    "mass above the cap": ('<mass value="3.2"/>', f'<mass value="{MAX_MASS * 1.000001!r}"/>', ["MAX_MASS"]),
    "mass 1e300": ('<mass value="3.2"/>', '<mass value="1e300"/>', ["link 'upper'", "MAX_MASS"]),
    "inertia 1e300": (ROD_INERTIA, ROD_INERTIA.replace('ixx="0.001"', 'ixx="1e300"'), ["link 'rod'", "MAX_INERTIA"]),
    "inertia nan": (ROD_INERTIA, ROD_INERTIA.replace('iyz="0"', 'iyz="nan"'), ["link 'rod'", "iyz", "finite"]),
    "lower nan": (SLIDE_LIMIT, SLIDE_LIMIT.replace('lower="-0.1"', 'lower="nan"'), ["joint 'slide'", "lower"]),
    "upper inf": (SLIDE_LIMIT, SLIDE_LIMIT.replace('upper="0.2"', 'upper="inf"'), ["joint 'slide'", "upper"]),
    "velocity nan": (SLIDE_LIMIT, SLIDE_LIMIT.replace('velocity="0.5"', 'velocity="nan"'), ["velocity", "finite"]),
    "velocity inf": (SLIDE_LIMIT, SLIDE_LIMIT.replace('velocity="0.5"', 'velocity="inf"'), ["velocity", "finite"]),
    "velocity 0": (
        SLIDE_LIMIT,
        SLIDE_LIMIT.replace('velocity="0.5"', 'velocity="0"'),
        ["joint 'slide'", "velocity limit 0.0: it must be positive"],
    ),
    "velocity negative": (
        SLIDE_LIMIT,
        SLIDE_LIMIT.replace('velocity="0.5"', 'velocity="-0.5"'),
        ["joint 'slide'", "velocity limit -0.5"],
    ),
    "effort nan": (SLIDE_LIMIT, SLIDE_LIMIT.replace('effort="200"', 'effort="nan"'), ["joint 'slide'", "effort"]),
    "effort zero": (SLIDE_LIMIT, SLIDE_LIMIT.replace('effort="200"', 'effort="0"'), ["joint 'slide'", "positive"]),
    "limits equal": (
        SLIDE_LIMIT,
        SLIDE_LIMIT.replace('lower="-0.1" upper="0.2"', 'lower="0" upper="0"'),
        ["joint 'slide'", "lower limit = upper limit = 0.0: it cannot move", "leave it out of joints"],
    ),
    "limits crossed": (
        SLIDE_LIMIT,
        SLIDE_LIMIT.replace('lower="-0.1" upper="0.2"', 'lower="0.2" upper="-0.1"'),
        ["joint 'slide'", "above its upper limit"],
    ),
    "damping nan": ('<dynamics damping="0.2"', '<dynamics damping="nan"', ["joint 'shoulder'", "damping"]),
}


@pytest.mark.parametrize("case", sorted(BAD_NUMBERS))
def test_a_number_out_of_its_range_is_one_error_naming_the_element_and_nothing_is_built(tmp_path, case):
    old, new, words = BAD_NUMBERS[case]
    path = _edited(tmp_path, old, new)
    _refused(path, *words, joints=RPR_CHAIN)
    gen = tmp_path / "gen"
    with pytest.raises(URDFError):
        Arm.from_urdf(path, RPR_CHAIN, directory=gen)
    assert not gen.exists()


# (old, new): each value just inside its bound, read as written.
GOOD_NUMBERS = {
    "origin xyz at the cap": (SLIDE_ORIGIN, f'<origin xyz="{MAX_OFFSET!r} 0 {-MAX_OFFSET!r}" rpy="0.2 0 -0.3"/>'),
    "rpy of many turns": (SLIDE_ORIGIN, '<origin xyz="0 0.05 0" rpy="31.4 -12.6 100"/>'),
    "mass at the cap": ('<mass value="3.2"/>', f'<mass value="{MAX_MASS!r}"/>'),
    "mass zero on a locked link": ('<mass value="0.2"/>', '<mass value="0"/>'),
    "inertia at the cap": (
        ROD_INERTIA,
        f'ixx="{MAX_INERTIA!r}" ixy="0" ixz="0" iyy="{MAX_INERTIA!r}" iyz="0" izz="1e8"',
    ),
    "velocity tiny": (SLIDE_LIMIT, SLIDE_LIMIT.replace('velocity="0.5"', 'velocity="1e-9"')),
    "velocity absent": (SLIDE_LIMIT, SLIDE_LIMIT.replace(' velocity="0.5"', "")),
    "limits just apart": (SLIDE_LIMIT, SLIDE_LIMIT.replace('lower="-0.1" upper="0.2"', 'lower="0" upper="1e-9"')),
    "velocity 0 on a locked joint": (
        '<limit effort="30" lower="0" upper="0.04" velocity="0.1"/>',
        '<limit effort="30" lower="0" upper="0.04" velocity="0"/>',
    ),
}


def _attribute(text: str, tag: str, key: str) -> str:
    return re.search(rf'<{tag}\b[^>]*\b{key}="([^"]*)"', text).group(1)


@pytest.mark.parametrize("case", sorted(GOOD_NUMBERS))
def test_a_number_just_inside_its_range_is_read_as_written(tmp_path, case):
    old, new = GOOD_NUMBERS[case]
    robot = read_urdf(_edited(tmp_path, old, new), RPR_CHAIN)
    slide = robot.joints[1]
    assert robot.joint_names == tuple(RPR_CHAIN)
    if case == "velocity tiny":
        assert slide.velocity == 1e-9
    elif case == "velocity absent":
        assert slide.velocity == np.inf
    elif case == "limits just apart":
        assert (slide.lower, slide.upper) == (0.0, 1e-9)
    elif case == "mass at the cap":
        # The upper arm and the sleeve fixed to it: the oracle is the file's two masses.
        sleeve = float(_attribute(RPR.read_text().split('<link name="sleeve">')[1], "mass", "value"))
        assert robot.joints[0].body.mass == pytest.approx(MAX_MASS + sleeve, rel=1e-15)
    elif case == "origin xyz at the cap":
        # (100, 0, -100) m rotated into the upper arm's frame, plus the sleeve's 0.3 m offset.
        assert abs(np.linalg.norm(slide.translation) - MAX_OFFSET * np.sqrt(2.0)) < 0.5


# -- the chain's length ------------------------------------------------------------------------------


def test_a_chain_above_the_cap_is_refused_and_one_at_the_cap_is_read(tmp_path):
    over = tmp_path / "over.urdf"
    over.write_text(_chain(MAX_CHAIN_JOINTS + 1))
    n = MAX_CHAIN_JOINTS + 1
    _refused(over, f"chain of {n} joints, more than MAX_CHAIN_JOINTS = {MAX_CHAIN_JOINTS}", "joints=[...]")
    _refused(over, f"joints make a chain of {n} joints", joints=[f"j{i}" for i in range(n)])
    at = tmp_path / "at.urdf"
    at.write_text(_chain(MAX_CHAIN_JOINTS))
    assert read_urdf(at).nq == MAX_CHAIN_JOINTS
    # A shorter chain of the long file is fine: the rest is locked.
    assert read_urdf(over, [f"j{i}" for i in range(8)]).nq == 8


def test_a_chain_above_the_cap_is_refused_before_the_build_is_looked_for(tmp_path):
    over = tmp_path / "over.urdf"
    over.write_text(_chain(MAX_CHAIN_JOINTS + 1))
    # Today: the build lookup, GeneratedCodeError (or, with build="auto", a build of days).
    with pytest.raises(URDFError, match="MAX_CHAIN_JOINTS"):
        Arm.from_urdf(over, directory=tmp_path / "gen", build="never")
    assert not (tmp_path / "gen").exists()


def test_a_ten_thousand_link_chain_is_refused_in_seconds(tmp_path):
    path = tmp_path / "long.urdf"
    path.write_text(_chain(10_000))
    start = time.perf_counter()
    _refused(path, "a chain of 10000 joints, more than MAX_CHAIN_JOINTS")
    # Linear in the links (parse, tree, one walk): well under a second on a loaded core.
    assert time.perf_counter() - start < 30.0


# -- locked joints -----------------------------------------------------------------------------------


def test_a_locked_position_outside_its_limits_is_refused_and_one_on_a_limit_is_taken():
    limits = RPR.read_text().split('<joint name="grip"')[1]
    lower, upper = float(_attribute(limits, "limit", "lower")), float(_attribute(limits, "limit", "upper"))
    for value in (upper + 0.01, lower - 1e-6, 2.0):
        _refused(
            RPR,
            f"locked position {value:.12g} of joint 'grip' is outside its limits",
            joints=RPR_CHAIN,
            locked={"grip": value},
        )
    for value in (lower, upper, (lower + upper) / 2):
        robot = read_urdf(RPR, RPR_CHAIN, locked={"grip": value})
        assert robot.locked_joints == (LockedJoint("grip", value, True),)


def test_a_locked_continuous_joint_has_no_limits_to_be_inside():
    robot = read_urdf(RPR, ["shoulder", "slide"], locked={"wrist": 40.0})
    assert dict(robot.locked) == {"grip": 0.0, "wrist": 40.0}


def test_the_joints_locked_by_default_are_recorded_with_their_positions(tmp_path, caplog):
    with caplog.at_level("WARNING", logger="robotmpc"):
        robot = read_urdf(RPR, RPR_CHAIN)
    assert [r.getMessage() for r in caplog.records] == [
        f"robotmpc: {RPR}: grip not in joints and not given in locked: locked at grip = 0 (pass locked={{...}} to "
        "choose)"
    ]
    caplog.clear()
    with caplog.at_level("WARNING", logger="robotmpc"):
        read_urdf(RPR, RPR_CHAIN, locked={"grip": 0.0})
    assert caplog.records == []  # a position given is no surprise
    assert robot.locked_joints == (LockedJoint("grip", 0.0, False),)
    assert robot.locked_by_default == ("grip",)
    # The nearest limit when 0 lies outside them.
    shifted = _edited(
        tmp_path,
        '<limit effort="30" lower="0" upper="0.04" velocity="0.1"/>',
        '<limit effort="30" lower="0.01" upper="0.04" velocity="0.1"/>',
    )
    assert read_urdf(shifted, RPR_CHAIN).locked_joints == (LockedJoint("grip", 0.01, False),)
    # Given or defaulted, one position is one model: the same build.
    given = read_urdf(RPR, RPR_CHAIN, locked={"grip": 0.0})
    assert given.locked_joints == (LockedJoint("grip", 0.0, True),)
    assert given.digest() == robot.digest() and given == robot
    assert "locked_by_default" not in robot.to_dict()


def test_a_locked_argument_that_is_not_a_dict_is_refused():
    _refused(RPR, "locked must be a dict", joints=RPR_CHAIN, locked=[("grip", 0.0)])


# -- gravity -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "gravity",
    [
        9.81,
        "0 0 -9.81",
        (0.0, -9.81),
        (0.0, 0.0, 0.0, -9.81),
        (0.0, 0.0, float("nan")),
        (0.0, "x", 0.0),
        (0.0, 0.0, True),
    ],
)
def test_gravity_that_is_not_three_finite_numbers_is_refused_before_the_file_is_read(tmp_path, gravity):
    # Today a scalar is a TypeError, a string a bare ValueError. The file does not exist: gravity is checked first.
    message = _refused(tmp_path / "none.urdf", "gravity must be", gravity=gravity)
    assert "cannot read" not in message


def test_gravity_beyond_the_cap_is_refused_and_at_it_accepted():
    _refused(RPR, f"MAX_GRAVITY = {MAX_GRAVITY:g}", joints=RPR_CHAIN, gravity=(0.0, 0.0, -MAX_GRAVITY * 1.001))
    for gravity in ((0, 0, -MAX_GRAVITY), np.array([0, 0, -10]), [0.0, 9.81, 0.0]):
        assert read_urdf(RPR, RPR_CHAIN, gravity=gravity).gravity == tuple(float(g) for g in gravity)
