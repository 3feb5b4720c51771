"""Your own robot in the tools (issue 32, item 6): ``robotmpc codegen --robot`` and ``robotmpc
bench --robot`` take a URDF path with ``--joints`` and ``--locked``, as a scenario file's
``[robot]`` table does; a library ``build="never"`` does not find is named with the command
that builds it.

One real build of the test arm (tests/robots/rpr.urdf: revolute, prismatic, continuous, a
locked slide) by the command line, in the background from the session's start: its model, its
linear algebra and its C cycle (about 20 to 30 s on two shared cores).
"""

from __future__ import annotations

import contextlib
import io
import json
import shlex
import warnings
from pathlib import Path

import pytest
from conftest import background_job, in_background

from robotmpc import Arm, ArmParams, robots
from robotmpc.cli import main
from robotmpc.control import LMT, ControllerConfig, CycleLinearAlgebra
from robotmpc.control.cycle_c import CCycle
from robotmpc.native.manifest import NotBuiltError

RPR = Path(__file__).resolve().parent / "robots" / "rpr.urdf"
JOINTS = ["shoulder", "slide", "wrist"]
CHAIN = ["--robot", str(RPR), "--joints", ",".join(JOINTS), "--locked", "grip=0.01"]


def _rpr(directory, build="never") -> Arm:
    return Arm.from_urdf(RPR, JOINTS, locked={"grip": 0.01}, directory=directory, build=build)


def build_own_robot(directory: Path) -> None:
    """``robotmpc codegen --robot rpr.urdf ...`` into ``directory/generated``, its output lines
    into ``directory/codegen.txt``: in the background from the session's start (tests/conftest.py)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(["codegen", *CHAIN, "--dir", str(directory / "generated")])
    (directory / "codegen.txt").write_text(out.getvalue())
    if rc != 0:
        raise SystemExit(rc)


in_background("own_robot_built", __name__, "build_own_robot")


@pytest.fixture(scope="module")
def built(request):
    """The build above: (its generated-code directory, its output lines)."""
    d = background_job(request, "own_robot_built")
    return d / "generated", (d / "codegen.txt").read_text().splitlines()


def test_codegen_builds_the_libraries_of_a_urdf_and_they_load_without_a_build(built):
    d, lines = built
    assert lines[0].startswith("[1/3] building model of robot 'rpr' (3 joints)")
    assert any(s.startswith("controller linear algebra (6 states): liblinalg_") for s in lines)
    assert any(s.startswith("control cycle in C ('rpr', N = 50, saturate policy): libcycle_") for s in lines)
    assert lines[-1].startswith(f"built the libraries of robot 'rpr' into {d} (argument) in ")
    # Everything a first use of the arm and of its C controllers needs is there.
    arm = _rpr(d)
    assert arm.robot.joint_names == tuple(JOINTS) and dict(arm.robot.locked) == {"grip": 0.01}
    CycleLinearAlgebra(d, build="never", nx=6, nu=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a missing cycle would warn and run the Python pipeline
        ctrl = LMT(ControllerConfig.for_robot(arm), arm=arm, backend="c", directory=d)
    assert ctrl.backend == "c"


def test_bench_flies_a_urdf_of_ones_own(built, tmp_path, monkeypatch, capsys):
    d, _ = built
    monkeypatch.setenv("ROBOTMPC_GENERATED_DIR", str(d))  # the first use finds the build above
    out = tmp_path / "bench.json"
    argv = ["bench", *CHAIN, "--cycles", "20", "--controllers", "lmt,lmt-python", "--floor-passes", "0"]
    assert main([*argv, "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    assert rec["robot"] == "rpr" and rec["scenarios"] == ["rpr-lmt-late", "rpr-lmt-torque"]
    assert rec["urdf"] == {"path": str(RPR), "joints": JOINTS, "locked": {"grip": 0.01}}
    assert rec["cycles"] == {"lmt": 20, "lmt-python": 20}
    assert "lmt-python" in capsys.readouterr().out


def test_the_bench_runs_of_a_urdf_are_read_as_a_scenario_file_and_stay_inside_the_arm():
    """The two runs go through the scenario loader with the [robot] table the options make; the
    plan stays inside every joint's range; the push is at most half of each effort limit."""
    from robotmpc.bench.latency import robot_scenarios

    late, torque = robot_scenarios(str(RPR), JOINTS, {"grip": 0.01})
    assert (late.urdf, late.arm.joint_names, dict(late.arm.locked)) == (str(RPR), tuple(JOINTS), {"grip": 0.01})
    lower, upper = late.arm.position_limits
    for q in (late.trajectory.q_start, late.trajectory.q_end):
        assert all(lo <= v <= hi for v, lo, hi in zip(q, lower, upper))
    assert late.disturbance.channel == "state" and torque.disturbance.channel == "torque"
    assert all(0 < d <= 0.5 * e for d, e in zip(torque.disturbance.amplitude, late.arm.effort_limits))
    assert [s.name for s in robot_scenarios("panda")] == ["panda-lmt-late", "panda-lmt-torque"]


@pytest.mark.parametrize(
    "argv, words",
    [
        (["codegen", "--robot", "no/such/arm.urdf"], "--robot 'no/such/arm.urdf': no such file"),
        (["bench", "--robot", "no/such/arm.urdf", "--floor-passes", "0"], "--robot 'no/such/arm.urdf': no such file"),
        (["codegen", "--robot", "tests"], "'tests': is a directory"),
        (["codegen", "--robot", "panda", "--joints", "a,b"], "go with a URDF path, not with the bundled robot"),
        (["bench", "--robot", "ur5", "--locked", "a=0"], "go with a URDF path, not with the bundled robot"),
        (["codegen", "--joints", "a,b"], "--joints goes with --robot"),
        (["bench", "--joints", "a,b"], "--joints and --locked go with --robot"),
        (["codegen", "--robot", str(RPR), "--locked", "grip"], "JOINT=POSITION"),
        (["codegen", "--robot", str(RPR), "--joints", "shoulder,elbow"], "joint 'elbow' is not in the file"),
        (["codegen", "--robot", str(RPR), "--policies", "gentle"], "subset of saturate,soft,rollout"),
        (["bench", "--robot", "paper", "--floor-passes", "0"], "the paper arm's runs are the default"),
    ],
)
def test_a_robot_that_cannot_be_used_is_refused_in_one_line(tmp_path, monkeypatch, capsys, argv, words):
    monkeypatch.chdir(Path(__file__).resolve().parents[1])  # "tests" is a directory here
    if argv[0] == "codegen":
        argv = [*argv, "--dir", str(tmp_path / "g")]
    try:
        rc = main(argv)
    except SystemExit as exc:  # a usage error, found by the parser
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith(f"robotmpc {argv[0]}: error: ") and words in err, err
    assert not (tmp_path / "g").exists()  # nothing built


# ------------------------------------------------------------------ build="never": which library, and the command
def _never_message(directory) -> str:
    with pytest.raises(NotBuiltError) as e:
        _rpr(directory)
    return str(e.value)


PLACEHOLDER = "<URDF of robot 'rpr'>"


def test_never_names_the_missing_library_and_the_command_that_builds_it(tmp_path):
    empty = tmp_path / "empty"
    message = _never_message(empty)
    assert message.startswith(f"no generated code in {empty} (manifest.json missing): ")
    assert "the model of robot 'rpr' (3 joints) is not built" in message
    assert "manifest has" not in message and "build_arm" not in message  # no listing, no private function
    command = message.split("; build it with: ", 1)[1]
    assert (
        command
        == f"robotmpc codegen --robot {PLACEHOLDER} --joints shoulder,slide,wrist --locked grip=0.01 --dir {empty}"
    )
    assert not empty.exists()


def test_the_command_never_names_builds_what_was_missing(built, tmp_path):
    """With the file's path put in, the command is the one this module's build ran, after which
    the same load needs no build."""
    empty = tmp_path / "empty"
    command = _never_message(empty).split("; build it with: ", 1)[1]
    words = shlex.split(command.replace(PLACEHOLDER, str(RPR)).replace(str(empty), str(built[0])))
    assert words == ["robotmpc", "codegen", *CHAIN, "--dir", str(built[0])]
    assert _rpr(built[0]).prefix


def test_never_names_a_cycle_its_controller_and_policy_and_a_bundled_robot_by_name(built, tmp_path):
    arm = _rpr(built[0])
    soft = ControllerConfig.for_robot(arm, policy="soft")
    with pytest.raises(NotBuiltError) as e:
        CCycle(arm.robot, "lmt", soft, built[0], build="never")  # a manifest without this entry
    message = str(e.value)
    assert message.startswith("no generated cycle library cycle_") and f"for these parameters in {built[0]}" in message
    assert "the control cycle in C of robot 'rpr' (N = 50, soft policy) for LMT is not built" in message
    assert message.endswith(f"--locked grip=0.01 --policies soft --dir {built[0]}")
    assert "manifest has" not in message
    with pytest.raises(NotBuiltError, match=r"the Panda's model \(7 joints\) is not built; build it with: "):
        robots.load("panda", directory=tmp_path / "none", build="never")
    with pytest.raises(NotBuiltError) as e:
        robots.load("panda", directory=tmp_path / "none", build="never", dt=0.005)
    # the Panda's own substeps are spelled out: that hint is written below the bundled robots' layer
    assert str(e.value).endswith(f"robotmpc codegen --robot panda --dt 0.005 --substeps 2 --dir {tmp_path / 'none'}")
    with pytest.raises(NotBuiltError, match='no robotmpc codegen command builds it: load it once with build="auto"'):
        Arm(ArmParams(m2=4.0), directory=tmp_path / "none", build="never")
    with pytest.raises(NotBuiltError, match=r"build it with: robotmpc codegen --dir \S+none$"):
        Arm(directory=tmp_path / "none", build="never")
