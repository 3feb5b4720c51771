"""A URDF is read within bounds (issue 32, items 2 and 4): every fault one `URDFError` before any work.

Each bound is tested by what it must refuse and by a case just inside it that
is accepted. The files are tests/robots/rpr.urdf edited one attribute at a
time, chains written out here, and example-robot-data's own files; the
oracle of what is refused is the file's text itself (the value written, the
limits written), never robotmpc's reading of it. The FIFO and ``/dev/zero``
are read in a subprocess with a timeout and an address-space limit, so a
reader that blocks or reads without end fails the test instead of hanging it.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from robotmpc import robots
from robotmpc.experiments.scenario_schema import ScenarioError
from robotmpc.experiments.scenarios import scenario_from_dict
from robotmpc.model import urdf_checks
from robotmpc.model.robot import LockedJoint
from robotmpc.model.urdf import URDFError, read_urdf
from robotmpc.model.urdf_checks import MAX_FILE_BYTES, MAX_GRAVITY, MAX_INERTIA, MAX_MASS, MAX_OFFSET
from robotmpc.model.urdf_tree import MAX_CHAIN_JOINTS
from robotmpc.native.arm import Arm

HERE = Path(__file__).resolve().parent
RPR = HERE / "robots" / "rpr.urdf"
RPR_CHAIN = ["shoulder", "slide", "wrist"]
ERD = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
needs_erd = pytest.mark.skipif(not ERD.is_dir(), reason="example-robot-data is not installed")


def _refused(path, *words, **kwargs) -> str:
    """The one-line `URDFError` of reading ``path``, which starts with the path and holds ``words``."""
    with pytest.raises(URDFError) as info:
        read_urdf(path, **kwargs)
    message = str(info.value)
    assert message.startswith(str(path)), message
    for word in words:
        assert word in message, message
    assert "\n" not in message, message
    return message


def _edited(tmp_path: Path, old: str, new: str, name: str = "arm.urdf") -> Path:
    """rpr.urdf with its one ``old`` replaced by ``new``, written to ``tmp_path / name``."""
    text = RPR.read_text()
    assert text.count(old) == 1, old
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def _chain(n: int) -> str:
    """A URDF of ``n`` revolute joints in one chain, each moving a 1 kg link."""
    inertial = (
        '<inertial><origin xyz="0 0 0.05"/><mass value="1"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
    )
    parts = ['<robot name="chain">', '<link name="base"/>']
    for i in range(n):
        parent = "base" if i == 0 else f"l{i - 1}"
        parts.append(f'<link name="l{i}">{inertial}</link>')
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            '<origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit effort="10" lower="-1" upper="1" velocity="2"/></joint>'
        )
    parts.append("</robot>")
    return "\n".join(parts)


# -- the file itself ---------------------------------------------------------------------------------


def _read_in_subprocess(path: Path) -> subprocess.CompletedProcess:
    """read_urdf(path) in a child limited to 60 s and 1.5 GiB of address space; it prints the error."""
    code = textwrap.dedent(
        f"""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (3 << 29, 3 << 29))
        from robotmpc.model.urdf import URDFError, read_urdf
        try:
            read_urdf({str(path)!r})
        except URDFError as exc:
            print(exc)
        else:
            print("accepted")
        """
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.exists("/dev/zero"), reason="POSIX only")
def test_a_fifo_and_dev_zero_are_refused_by_stat_without_blocking_or_reading(tmp_path):
    fifo = tmp_path / "arm.urdf"
    os.mkfifo(fifo)  # nobody writes to it: an open for reading would block
    for path, kind in ((fifo, "a FIFO (named pipe)"), (Path("/dev/zero"), "a character device")):
        try:
            out = _read_in_subprocess(path)
        except subprocess.TimeoutExpired:
            pytest.fail(f"reading {path} blocked")
        assert out.returncode == 0, out.stderr[-2000:]
        assert out.stdout.strip() == f"{path}: is {kind}, not a regular file: give the path of a .urdf file"


def test_a_directory_is_refused_as_not_a_regular_file(tmp_path):
    _refused(tmp_path, "is a directory, not a regular file")


def test_a_missing_file_is_refused_as_before(tmp_path):
    _refused(tmp_path / "none.urdf", "cannot read the file (No such file or directory)")


def _padded(tmp_path: Path, size: int) -> Path:
    """rpr.urdf followed by comment lines (allowed after the root element) to ``size`` bytes; one
    run of 16 MB of spaces would be one node, beyond libxml2's own 10 MB limit on one."""
    data = RPR.read_bytes()
    pad = size - len(data)
    line = b"<!--" + b"." * 92 + b"-->\n"
    path = tmp_path / "padded.urdf"
    path.write_bytes(data + line * (pad // len(line)) + b" " * (pad % len(line)))
    assert path.stat().st_size == size
    return path


def test_a_file_above_the_size_cap_is_refused_before_it_is_read(tmp_path, monkeypatch):
    big = tmp_path / "big.urdf"
    with big.open("wb") as f:  # sparse: 200 MB of nothing on disk
        f.truncate(200_000_000)
    read = []
    monkeypatch.setattr(urdf_checks, "parse_checked", lambda *a: read.append(a))
    _refused(big, f"MAX_FILE_BYTES = {MAX_FILE_BYTES}", "is it a URDF?")
    _refused(_padded(tmp_path, MAX_FILE_BYTES + 1), "MAX_FILE_BYTES")
    assert read == []


def test_a_file_at_the_size_cap_is_accepted(tmp_path):
    robot = read_urdf(_padded(tmp_path, MAX_FILE_BYTES), RPR_CHAIN)
    # The same arm as the file unpadded; another file (its hash) all the same.
    plain = read_urdf(RPR, RPR_CHAIN)
    assert robot.joints == plain.joints and robot.source_sha256 != plain.source_sha256


def test_a_file_growing_past_the_cap_after_its_stat_is_cut_by_the_bounded_read(tmp_path, monkeypatch):
    """The stat says nothing (as a file growing after it would): reading at most cap + 1 bytes still refuses it."""
    monkeypatch.setattr(urdf_checks, "_stat", lambda result: (result.st_mode, 0))
    _refused(_padded(tmp_path, MAX_FILE_BYTES + 1), "MAX_FILE_BYTES")
    assert read_urdf(_padded(tmp_path, MAX_FILE_BYTES), RPR_CHAIN).nq == 3


# -- what kind of XML --------------------------------------------------------------------------------


def test_a_xacro_file_is_named_and_the_expansion_command_given(tmp_path):
    # By its name, before it is parsed (the content is a valid URDF).
    named = tmp_path / "arm.urdf.xacro"
    named.write_text(RPR.read_text())
    _refused(named, "this is a xacro file (its name ends in .xacro)", "`xacro arm.urdf.xacro > arm.urdf`")
    # By its elements, with the namespace declared, or not (then it is not well-formed XML).
    ns = 'xmlns:xacro="http://wiki.ros.org/xacro"'
    declared = _edited(
        tmp_path, '<robot name="rpr">', f'<robot name="rpr" {ns}><xacro:property name="l" value="0.3"/>', "d.urdf"
    )
    _refused(declared, "this is a xacro file (it has <xacro:property>)", "`xacro d.urdf > d_expanded.urdf`")
    bare = _edited(tmp_path, '<robot name="rpr">', '<robot name="rpr"><xacro:include filename="x"/>', "b.urdf")
    _refused(bare, "this is a xacro file (it has <xacro:...> elements)")
    # By an unexpanded ${...}: today a bare ValueError of float('${l}').
    subst = _edited(tmp_path, '<origin xyz="0 0 0.25" rpy="0 0 0.4"/>', '<origin xyz="0 0 ${l}"/>', "s.urdf")
    _refused(subst, "this is a xacro file", 'xyz="0 0 ${l}"> is not expanded')


def test_an_expanded_file_that_keeps_the_xacro_namespace_and_a_commented_macro_is_accepted(tmp_path):
    """As example-robot-data's files do (the UR5's, Talos's): the declaration alone is no xacro."""
    path = _edited(
        tmp_path,
        '<robot name="rpr">',
        '<robot name="rpr" xmlns:xacro="http://wiki.ros.org/xacro"><!-- <xacro:macro name="m"/> ${x} -->',
    )
    assert read_urdf(path, RPR_CHAIN).joints == read_urdf(RPR, RPR_CHAIN).joints


SRDF = """<?xml version="1.0" ?>
<robot name="rpr">
  <group name="arm"><chain base_link="base" tip_link="hand"/></group>
  <group_state name="home" group="arm"><joint name="shoulder" value="0"/></group_state>
  <disable_collisions link1="base" link2="upper" reason="Adjacent"/>
</robot>
"""


def test_an_srdf_is_named_by_its_extension_and_by_its_content(tmp_path):
    by_name = tmp_path / "arm.srdf"
    by_name.write_text(SRDF)
    _refused(by_name, "this is an SRDF (its name ends in .srdf)", "give the robot's URDF")
    by_content = tmp_path / "arm.urdf"
    by_content.write_text(SRDF)
    # Today: "expected one root link, found 0 (a cycle)".
    _refused(by_content, "this is an SRDF (its <robot> holds <disable_collisions>, <group>, <group_state>)")


def test_a_urdf_with_a_stray_srdf_element_but_real_links_is_accepted(tmp_path):
    path = _edited(tmp_path, '<link name="world"/>', '<link name="world"/><group name="arm"/>')
    assert read_urdf(path, RPR_CHAIN).nq == 3


@needs_erd
def test_example_robot_datas_srdfs_are_all_named_as_srdfs(tmp_path):
    srdfs = sorted(ERD.rglob("*.srdf"))
    assert len(srdfs) >= 30
    for srdf in srdfs:
        _refused(srdf, "this is an SRDF")
        copy = tmp_path / f"{srdf.stem}.urdf"
        copy.write_bytes(srdf.read_bytes())
        _refused(copy, "this is an SRDF (its <robot> holds")


def test_entities_are_refused_not_expanded(tmp_path):
    text = RPR.read_text().replace('<?xml version="1.0"?>', '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY m "3.2">]>')
    path = tmp_path / "arm.urdf"
    path.write_text(text.replace('<mass value="3.2"/>', '<mass value="&m;"/>'))
    _refused(path, "declares XML entities")


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ('<robot name="rpr">', "<robot>", ['<robot> has no name attribute (<robot name="...">)']),
        ('<link name="tool"/>', '<link name="tool"/><link/>', ["a <link>", "has no name attribute"]),
        ('<parent link="rod"/>', "", ["joint 'wrist' has no <parent link=\"...\">"]),
        ('<child link="jaw"/>', '<child name="jaw"/>', ["joint 'grip' has no <child link=\"...\">"]),
    ],
)
def test_a_missing_name_parent_or_child_is_named(tmp_path, old, new, words):
    # Today: KeyError 'name' or AttributeError from yourdfpy.
    _refused(_edited(tmp_path, old, new), *words)


def test_an_empty_robot_is_refused(tmp_path):
    path = tmp_path / "empty.urdf"
    path.write_text('<robot xmlns:xacro="http://wiki.ros.org/xacro"></robot>')  # example-robot-data's ur3.urdf
    _refused(path, "<robot> has no <link>")


def test_what_the_checks_do_not_read_is_still_one_urdf_error(tmp_path):
    """A visual's geometry is yourdfpy's to parse: its failure too is a URDFError naming the file."""
    path = _edited(
        tmp_path,
        '<link name="tool"/>',
        '<link name="tool"><visual><geometry><sphere radius="big"/></geometry></visual></link>',
    )
    _refused(path, "yourdfpy cannot parse the file", "ValueError")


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


# -- a scenario file's urdf --------------------------------------------------------------------------


def _scenario(urdf: str) -> dict:
    return {
        "scenario": {"name": "t", "controller": "lq", "duration": 2.0},
        "robot": {"urdf": urdf, "joints": RPR_CHAIN},
        "trajectory": {"q_start": [0.0] * 3, "q_end": [0.1] * 3, "duration": 1.0},
        "disturbance": {"channel": "none"},
        "stability": {"settle_time": 0.5},
    }


def test_a_scenarios_relative_urdf_stays_in_its_folder(tmp_path):
    folder = tmp_path / "scenarios"
    (folder / "robots").mkdir(parents=True)
    (folder / "robots" / "arm.urdf").write_text(RPR.read_text())
    outside = tmp_path / "outside.urdf"
    outside.write_text(RPR.read_text())
    where = str(folder / "s.toml")
    for escape in ("../outside.urdf", "robots/../../outside.urdf", "../../etc/x.urdf"):
        with pytest.raises(ScenarioError) as info:
            scenario_from_dict(_scenario(escape), where)
        message = str(info.value)
        assert message.startswith(f"{where}: [robot] urdf = {escape!r} leads outside the scenario's folder"), message
        assert "give an absolute path" in message
    # Inside the folder, however written; outside it, absolutely.
    for inside in ("robots/arm.urdf", "robots/../robots/arm.urdf", "./robots/arm.urdf"):
        assert scenario_from_dict(_scenario(inside), where).urdf == str(folder / "robots" / "arm.urdf")
    assert scenario_from_dict(_scenario(str(outside)), where).urdf == str(outside)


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
