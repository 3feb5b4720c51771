"""Any serial arm from its URDF: the compiled model against independent oracles.

- pinocchio (`pin`) reads the URDF on its own (urdfdom's parser, its own CRBA,
  RNEA and ABA): for the Panda and the UR5 it reads the *original* files of
  example-robot-data, not the bundled copies, so the bundling is checked too.
- central finite differences of the compiled step check the compiled
  linearisation;
- the paper arm's hand-written closed-form model checks the paper URDF;
- a test arm (tests/robots/rpr.urdf) has what the bundled ones lack: a
  prismatic joint in the chain, a tilted axis, a fixed link between two chain
  joints, rotated inertial frames and a locked branch.
"""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from robotmpc import robots  # noqa: E402
from robotmpc.model.params import ArmParams  # noqa: E402
from robotmpc.model.urdf import URDFError, read_urdf  # noqa: E402
from robotmpc.native.arm import Arm  # noqa: E402
from robotmpc.native.errors import GeneratedCodeError  # noqa: E402

HERE = Path(__file__).resolve().parent
RPR = HERE / "robots" / "rpr.urdf"
ERD = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
ORIGINAL = {
    "panda": ERD / "panda_description" / "urdf" / "panda.urdf",
    "ur5": ERD / "ur_description" / "urdf" / "ur5_robot.urdf",
    "paper": robots.path("paper"),
}
POINTS = 1000
TOL = 1e-10


def _pin_model(urdf: Path, joint_names, locked: dict[str, float]):
    """pinocchio's model of ``urdf`` with every joint but ``joint_names`` locked at ``locked``."""
    model = pin.buildModelFromUrdf(str(urdf))
    names = list(model.names)[1:]
    lock_ids = [model.getJointId(n) for n in names if n not in joint_names]
    if lock_ids:
        reference = pin.neutral(model)
        for name, value in locked.items():
            j = model.joints[model.getJointId(name)]
            reference[j.idx_q] = value
        model = pin.buildReducedModel(model, lock_ids, reference)
    assert tuple(list(model.names)[1:]) == tuple(joint_names)
    return model


def _pin_q(model, q: np.ndarray) -> np.ndarray:
    """Joint positions as pinocchio's configuration (a continuous joint is (cos, sin))."""
    out = np.zeros(model.nq)
    for i, joint in enumerate(list(model.joints)[1:]):
        if joint.nq == 2:
            out[joint.idx_q : joint.idx_q + 2] = np.cos(q[i]), np.sin(q[i])
        else:
            out[joint.idx_q] = q[i]
    return out


def _samples(robot, seed: int, n: int = POINTS):
    rng = np.random.default_rng(seed)
    lower, upper = robot.position_limits
    lower = np.where(np.isfinite(lower), lower, -np.pi)
    upper = np.where(np.isfinite(upper), upper, np.pi)
    for _ in range(n):
        q = rng.uniform(lower, upper)
        dq = rng.uniform(-1.0, 1.0, robot.nq) * np.minimum(robot.velocity_limits, 3.0)
        ddq = rng.uniform(-10.0, 10.0, robot.nq)
        u = rng.uniform(-1.0, 1.0, robot.nq) * robot.effort_limits
        yield q, dq, ddq, u


def _interleave(q, dq):
    return np.column_stack([q, dq]).ravel()


def _close(ours, ref, what):
    scale = max(1.0, float(np.max(np.abs(ref))))
    err = float(np.max(np.abs(np.asarray(ours) - np.asarray(ref))))
    assert err <= TOL * scale, f"{what}: |ours - pinocchio| = {err:.3g} > {TOL:g} * {scale:.3g}"


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    """The bundled robots' compiled models (from `make codegen`'s directory, built there if missing)."""
    return {name: robots.load(name) for name in robots.names()}


@pytest.mark.parametrize("name", ["paper", "panda", "ur5"])
def test_compiled_model_matches_pinocchio_on_the_original_urdf(arms, name):
    arm = arms[name]
    robot = arm.robot
    entry = robots.BUNDLED[name]
    model = _pin_model(ORIGINAL[name], robot.joint_names, entry.locked)
    data = model.createData()
    for k, (q, dq, ddq, u) in enumerate(_samples(robot, seed=21 + len(name))):
        pq = _pin_q(model, q)
        mass = pin.crba(model, data, pq)
        mass = np.triu(mass) + np.triu(mass, 1).T  # pinocchio fills the upper triangle
        D, h, c = arm.lagrange(q, dq)
        _close(D, mass, f"{name} M at sample {k}")
        _close(arm.inverse_dynamics(q, dq, ddq), pin.rnea(model, data, pq, dq, ddq), f"{name} RNEA at sample {k}")
        _close(c + h, pin.rnea(model, data, pq, dq, np.zeros(robot.nq)), f"{name} h + c at sample {k}")
        _close(c, pin.computeGeneralizedGravity(model, data, pq), f"{name} gravity at sample {k}")
        xdot = arm.forward_dynamics(_interleave(q, dq), u)
        _close(xdot[0::2], dq, f"{name} dq at sample {k}")
        _close(xdot[1::2], pin.aba(model, data, pq, dq, u), f"{name} ABA at sample {k}")


def test_locked_joints_move_the_body_they_are_locked_on():
    """The Panda's fingers locked open (0.04 m) against pinocchio's reduced model at the same
    reference: their mass sits elsewhere, so a wrong locking transform shows in M and gravity."""
    joints = robots.BUNDLED["panda"].joints
    locked = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    robot = read_urdf(robots.path("panda"), joints, locked=locked)
    assert dict(robot.locked) == locked
    from robotmpc.model.robot_functions import build_functions

    f = build_functions(robot, "locked")
    model = _pin_model(ORIGINAL["panda"], joints, locked)
    closed = _pin_model(ORIGINAL["panda"], joints, {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
    data, data_closed = model.createData(), closed.createData()
    moved = 0.0
    for q, dq, ddq, _ in _samples(robot, seed=5, n=50):
        tau = np.asarray(f["inverse_dynamics"](q, dq, ddq)).ravel()
        _close(tau, pin.rnea(model, data, q, dq, ddq), "Panda, fingers open")
        moved = max(moved, float(np.max(np.abs(tau - pin.rnea(closed, data_closed, q, dq, ddq)))))
    assert moved > 1e-4  # the test can tell open from closed fingers


def test_a_prismatic_and_a_tilted_chain_with_a_locked_branch_matches_pinocchio():
    joints = ["shoulder", "slide", "wrist"]
    robot = read_urdf(RPR, joints, locked={"grip": 0.03})
    assert [j.kind for j in robot.joints] == ["revolute", "prismatic", "revolute"]
    arm = Arm(robot)
    model = _pin_model(RPR, joints, {"grip": 0.03})
    data = model.createData()
    for k, (q, dq, ddq, u) in enumerate(_samples(robot, seed=3, n=300)):
        pq = _pin_q(model, q)
        mass = pin.crba(model, data, pq)
        _close(arm.lagrange(q, dq)[0], np.triu(mass) + np.triu(mass, 1).T, f"rpr M at {k}")
        _close(arm.inverse_dynamics(q, dq, ddq), pin.rnea(model, data, pq, dq, ddq), f"rpr RNEA at {k}")
        _close(arm.forward_dynamics(_interleave(q, dq), u)[1::2], pin.aba(model, data, pq, dq, u), f"rpr ABA at {k}")
    # The URDF's limits and friction reach the Robot as the file states them.
    shoulder, slide, wrist = robot.joints
    assert (shoulder.effort, shoulder.lower, shoulder.upper, shoulder.velocity) == (60.0, -2.5, 2.5, 3.0)
    assert (shoulder.damping, shoulder.friction) == (0.2, 0.1)
    assert (slide.lower, slide.upper, slide.effort) == (-0.1, 0.2, 200.0)
    assert wrist.lower == -np.inf and wrist.upper == np.inf and wrist.velocity == 6.0
    np.testing.assert_allclose(np.linalg.norm(slide.axis), 1.0, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_linearisation_matches_central_differences_of_the_compiled_step(arms, name):
    arm = arms[name]
    robot = arm.robot
    h = 1e-6
    for k, (q, dq, _, u) in enumerate(_samples(robot, seed=8, n=5)):
        x = _interleave(q, dq)
        u = 0.3 * u
        A, B = arm.linearize(x, u)
        A_fd = np.column_stack([(arm.step(x + h * e, u) - arm.step(x - h * e, u)) / (2 * h) for e in np.eye(robot.nx)])
        B_fd = np.column_stack([(arm.step(x, u + h * e) - arm.step(x, u - h * e)) / (2 * h) for e in np.eye(robot.nu)])
        np.testing.assert_allclose(A, A_fd, rtol=0, atol=2e-7 * max(1.0, np.abs(A).max()), err_msg=f"{name} A {k}")
        np.testing.assert_allclose(B, B_fd, rtol=0, atol=2e-7 * max(1.0, np.abs(B).max()), err_msg=f"{name} B {k}")


def test_paper_urdf_equals_the_hand_written_model(arms):
    urdf, hand = arms["paper"], Arm(ArmParams())
    rng = np.random.default_rng(12)
    for k in range(300):
        x = rng.uniform([-3, -5, -3, -5], [3, 5, 3, 5])
        u = rng.uniform([-90, -15], [90, 15])
        q, dq, ddq = x[0::2], x[1::2], rng.uniform(-10, 10, 2)
        for name in ("forward_dynamics", "step", "plant_step"):
            a, b = getattr(urdf, name)(x, u), getattr(hand, name)(x, u)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=f"{name} at {k}")
        for a, b, what in zip(urdf.linearize(x, u), hand.linearize(x, u), "AB"):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=f"{what} at {k}")
        ours, theirs = urdf.inverse_dynamics(q, dq, ddq), hand.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12 * 90)
        for a, b in zip(urdf.lagrange(q, dq), hand.lagrange(q, dq)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * 90)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_bundled_files_record_their_source(name):
    """Each bundled URDF names the example-robot-data file it was taken from and that file's hash."""
    text = robots.path(name).read_text()
    digest = re.search(r"sha256 ([0-9a-f]{64})", text).group(1)
    assert hashlib.sha256(ORIGINAL[name].read_bytes()).hexdigest() == digest
    assert "<visual" not in text and "<collision" not in text and "<mesh" not in text


def test_the_manifest_records_the_urdf_hash_and_the_chain(arms):
    arm = arms["panda"]
    params = arm.manifest_entry["parameters"]
    assert params["source_sha256"] == hashlib.sha256(robots.path("panda").read_bytes()).hexdigest()
    assert [j["name"] for j in params["joints"]] == [f"panda_joint{i}" for i in range(1, 8)]
    assert dict(params["locked"]) == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert arm.manifest_entry["kind"] == "robot"


def test_an_edited_urdf_is_a_new_build(tmp_path):
    urdf = tmp_path / "rpr.urdf"
    urdf.write_text(RPR.read_text())
    gen = tmp_path / "gen"
    first = Arm.from_urdf(urdf, ["shoulder", "slide", "wrist"], directory=gen)
    # Loads again without a build.
    again = Arm.from_urdf(urdf, ["shoulder", "slide", "wrist"], directory=gen, build="never")
    assert again.prefix == first.prefix
    # A comment only: another file, another build (the manifest holds the file's hash).
    urdf.write_text(RPR.read_text().replace("<robot name", "<!-- edited --><robot name"))
    with pytest.raises(GeneratedCodeError):
        Arm.from_urdf(urdf, ["shoulder", "slide", "wrist"], directory=gen, build="never")
    # Another chain of the same file: another build too.
    urdf.write_text(RPR.read_text())
    with pytest.raises(GeneratedCodeError):
        Arm.from_urdf(urdf, ["shoulder", "slide"], directory=gen, build="never")
    # A heavier rod: another model, and the rebuilt one computes with it.
    urdf.write_text(RPR.read_text().replace('<mass value="1.5"/>', '<mass value="2.5"/>'))
    heavier = Arm.from_urdf(urdf, ["shoulder", "slide", "wrist"], directory=gen)
    q, dq = np.array([0.3, 0.05, -0.4]), np.zeros(3)
    assert heavier.prefix != first.prefix
    assert not np.allclose(heavier.lagrange(q, dq)[0], first.lagrange(q, dq)[0])


# Each bad file: (edit of rpr.urdf, joints, the words the one error must hold).
BAD = {
    "missing inertial": (
        lambda s: re.sub(r'(<link name="rod">)\s*<inertial>.*?</inertial>', r"\1", s, flags=re.S),
        None,
        ["link 'rod'", "no <inertial>"],
    ),
    "negative mass": (
        lambda s: s.replace('<mass value="3.2"/>', '<mass value="-3.2"/>'),
        None,
        ["'upper'", "negative"],
    ),
    "zero mass": (
        lambda s: s.replace('<mass value="0.6"/>', '<mass value="0"/>').replace(
            '<mass value="0.2"/>', '<mass value="0"/>'
        ),
        ["shoulder", "slide", "wrist"],
        ["joint 'wrist'", "zero mass"],
    ),
    "indefinite inertia": (
        lambda s: s.replace('ixx="0.05" ixy="0.004"', 'ixx="0.05" ixy="0.2"'),
        None,
        ["link 'upper'", "not positive semi-definite"],
    ),
    "triangle inequality": (
        lambda s: s.replace(
            'ixx="0.001" ixy="0.0001" ixz="0" iyy="0.02" iyz="0" izz="0.02"',
            'ixx="0.05" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"',
        ),
        None,
        ["link 'rod'", "triangle inequality"],
    ),
    "joint not in file": (lambda s: s, ["shoulder", "elbow"], ["joint 'elbow'", "not in the file"]),
    "missing effort": (
        lambda s: s.replace('<limit effort="200" lower', "<limit lower"),
        None,
        ["joint 'slide'", "no effort limit"],
    ),
    "mimic": (
        lambda s: s.replace(
            '<limit effort="10" velocity="6"/>', '<limit effort="10" velocity="6"/><mimic joint="shoulder"/>'
        ),
        None,
        ["joint 'wrist'", "mimics"],
    ),
    "floating": (
        lambda s: s.replace('name="mount" type="fixed"', 'name="mount" type="floating"'),
        None,
        ["joint 'mount'", "floating"],
    ),
    "branching without a tip": (
        lambda s: s.replace(
            '<joint name="tool_frame" type="fixed">',
            '<joint name="tool_frame" type="revolute"><limit effort="1" velocity="1" lower="-1" upper="1"/>',
        ),
        None,
        ["branches", "joints=[...]"],
    ),
    "not xml": (lambda s: s[: len(s) // 2], None, ["not well-formed XML"]),
    "unordered chain": (lambda s: s, ["slide", "shoulder"], ["base to the tip"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_urdf_gets_one_clear_error_and_nothing_is_built(tmp_path, case):
    edit, joints, words = BAD[case]
    text = RPR.read_text()
    bad = edit(text)
    assert bad != text or joints is not None  # the edit took
    urdf = tmp_path / f"{case.replace(' ', '_')}.urdf"
    urdf.write_text(bad)
    gen = tmp_path / "gen"
    with pytest.raises(URDFError) as info:
        Arm.from_urdf(urdf, joints, directory=gen)
    message = str(info.value)
    assert message.startswith(str(urdf)), message
    for word in words:
        assert word in message, message
    assert "\n" not in message
    assert not gen.exists()


def test_a_missing_file_and_a_locked_chain_joint_are_refused(tmp_path):
    with pytest.raises(URDFError, match="cannot read"):
        read_urdf(tmp_path / "none.urdf")
    with pytest.raises(URDFError, match="cannot also be locked"):
        read_urdf(RPR, ["shoulder", "slide"], locked={"slide": 0.1})
    with pytest.raises(URDFError, match="not a movable joint"):
        read_urdf(RPR, ["shoulder"], locked={"mount": 0.1})


def test_robots_command_lists_the_three_bundled_robots():
    out = subprocess.run(
        [sys.executable, "-m", "robotmpc.cli", "robots", "--json"], capture_output=True, text=True, check=True
    ).stdout
    listed = {r["name"]: r for r in json.loads(out)["robots"]}
    assert {n: r["dof"] for n, r in listed.items()} == {"paper": 2, "panda": 7, "ur5": 6}
    assert listed["panda"]["effort_limits"] == [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
    assert listed["paper"]["effort_limits"] == [90.0, 15.0]
    assert listed["ur5"]["joints"][0] == "shoulder_pan_joint"
    assert Path(listed["ur5"]["urdf"]).is_file()


def test_an_unknown_robot_name_is_one_clear_error():
    with pytest.raises(ValueError, match="'kuka' is not a bundled robot; bundled: paper, panda, ur5"):
        robots.load("kuka")
