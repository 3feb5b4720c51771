"""A URDF is read within bounds (issue 32, items 2 and 4): every fault one `URDFError` before any work.

Each bound is tested by what it must refuse and by a case just inside it that
is accepted. The files are tests/robots/rpr.urdf edited one attribute at a
time, chains written out here, and example-robot-data's own files; the
oracle of what is refused is the file's text itself (the value written, the
limits written), never robotmpc's reading of it. The FIFO and ``/dev/zero``
are read in a subprocess with a timeout and an address-space limit, so a
reader that blocks or reads without end fails the test instead of hanging it.

Here: the file itself, what kind of XML it is, a scenario file's relative
urdf. Every number, the chain's length, locked joints and gravity:
tests/test_urdf_numbers.py; real arms read as before: tests/test_urdf_real_arms.py
(both take the helpers and rpr.urdf's paths from here).
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest

from robotmpc.experiments.scenario_schema import ScenarioError
from robotmpc.experiments.scenarios import scenario_from_dict
from robotmpc.model import urdf_checks
from robotmpc.model.urdf import URDFError, read_urdf
from robotmpc.model.urdf_checks import MAX_FILE_BYTES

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
