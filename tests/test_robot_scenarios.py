"""The scenarios, the plants and the runners on arms of n joints (the Panda, the UR5, a three-joint arm).

A scenario file's robot sections read (and refused when wrong), LM, LMT and
the MPC peer on a three-joint arm with a prismatic joint, a Panda run on the
MuJoCo plant compiled from its URDF, the supervisor holding a robot to its
URDF limits, the do-mpc peer on the paper's URDF equal to it on the
hand-written arm, a study drawing seven-joint samples inside the limits, a
margin task running the Panda in a worker, an InputError crossing a process
boundary whole. The controllers and the C cycle on n joints against their
oracles: tests/test_robot_control.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robotmpc import robots
from robotmpc.control import LM, LMT, ControllerConfig
from robotmpc.control.mpc import MPC
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenario_schema import ScenarioError
from robotmpc.experiments.scenarios import load_scenario, scenario_from_dict
from robotmpc.model.contract import InputError
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.simulation import ClosedLoop, simulate
from robotmpc.sim.trajectory import QuinticTrajectory, nominal

HERE = Path(__file__).resolve().parent


def _scenario(**sections):
    data = {
        "scenario": {"name": "t", "controller": "lq", "duration": 2.0},
        "trajectory": {"q_start": [0.0] * 6, "q_end": [0.1] * 6, "duration": 1.0},
        "disturbance": {"channel": "none"},
        "stability": {"settle_time": 0.5},
    }
    data.update(sections)
    return data


def test_scenario_robot_sections(tmp_path):
    sc = scenario_from_dict(_scenario(robot={"name": "ur5", "dt": 0.005, "rate_weight": 3.0}))
    assert sc.arm.name == "ur5" and sc.arm.dt == 0.005 and sc.controller_config.Q[1, 1] == 3.0
    cases = {
        "exclude each other": _scenario(robot={"name": "ur5"}, arm={"m1": 5.0}),
        "is not a bundled robot": _scenario(robot={"name": "kuka"}),
        "exactly one of name": _scenario(robot={"name": "ur5", "urdf": "x.urdf"}),
        "go with urdf": _scenario(robot={"name": "ur5", "joints": ["a"]}),
        "6 joint positions": _scenario(
            robot={"name": "ur5"}, trajectory={"q_start": [0.0] * 2, "q_end": [0.0] * 2, "duration": 1.0}
        ),
        "MAX_SUBSTEPS": _scenario(robot={"name": "ur5", "substeps": 1000}),
    }
    for words, data in cases.items():
        with pytest.raises(ScenarioError, match=words):
            scenario_from_dict(data, "s.toml")
    # A URDF of one's own, relative to the scenario file.
    (tmp_path / "arm.urdf").write_text((HERE / "robots" / "rpr.urdf").read_text())
    data = _scenario(
        robot={"urdf": "arm.urdf", "joints": ["shoulder", "slide", "wrist"], "locked": {"grip": 0.01}},
        trajectory={"q_start": [0.0, 0.0, 0.0], "q_end": [0.3, 0.1, -0.5], "duration": 1.0},
    )
    sc = scenario_from_dict(data, str(tmp_path / "s.toml"))
    assert sc.arm.joint_names == ("shoulder", "slide", "wrist") and dict(sc.arm.locked) == {"grip": 0.01}
    data["robot"]["joints"] = ["shoulder", "elbow"]
    with pytest.raises(ScenarioError, match="joint 'elbow' is not in the file"):
        scenario_from_dict(data, str(tmp_path / "s.toml"))


def test_lm_lmt_and_mpc_run_on_a_three_joint_arm_with_a_prismatic_joint(tmp_path):
    """A robot of the user's own (tests/robots/rpr.urdf) through the whole Python pipeline."""
    from robotmpc.native.arm import Arm

    arm = Arm.from_urdf(HERE / "robots" / "rpr.urdf", ["shoulder", "slide", "wrist"], directory=tmp_path / "gen")
    cfg = ControllerConfig.for_robot(arm)
    traj = QuinticTrajectory((0.0, 0.0, 0.0), (0.8, 0.15, -1.0), 0.2, 1.0)
    dist = Disturbance("state", 0.6, 0.7, (0.0, 0.5, 0.0, 0.05, 0.0, 0.5))
    for cls in (LM, LMT, MPC):
        res = simulate(arm, cls(cfg, arm, backend="python"), traj, dist, 2.5)
        assert res.summary.verdict == "stable", (cls.name, res.summary)


def test_a_panda_run_on_the_mujoco_plant_compiled_from_the_urdf(panda):
    """A scenario file's [plant] engine = "mujoco" on a [robot]: MuJoCo compiles the same URDF. With
    no mismatch the run's J equals the model plant's to 1e-6; a 0.5 kg payload at the tip changes it."""
    import dataclasses
    import tomllib

    data = tomllib.loads((PAPER_SCENARIO_DIR / "panda-lmt-late.toml").read_text())
    runs = {}
    for label, plant in (
        ("model", {}),
        ("mujoco", {"engine": "mujoco"}),
        ("payload", {"engine": "mujoco", "payload_kg": 0.5}),
    ):
        sc = scenario_from_dict({**data, "plant": plant}, str(PAPER_SCENARIO_DIR / "panda-lmt-late.toml"))
        sc = dataclasses.replace(sc, duration=4.0)
        runs[label] = run_scenario(sc, panda)
    assert runs["mujoco"].plant["engine"] == "mujoco" and runs["model"].plant["engine"] == "model"
    assert runs["mujoco"].summary.J == pytest.approx(runs["model"].summary.J, rel=1e-6)
    assert abs(runs["payload"].summary.J / runs["model"].summary.J - 1) > 1e-3


def test_the_supervisor_can_hold_a_robot_to_its_urdf_limits(panda):
    """[supervisor] joint_limits = true: a kick past the Panda's velocity limits (2.175 rad/s on
    joints 1-4) stops the run, naming the joint; without it the controller rides it out."""
    import tomllib

    data = tomllib.loads((PAPER_SCENARIO_DIR / "panda-lmt-late.toml").read_text())
    where = str(PAPER_SCENARIO_DIR / "panda-lmt-late.toml")
    free = run_scenario(scenario_from_dict(data, where), panda).summary
    held = run_scenario(scenario_from_dict({**data, "supervisor": {"joint_limits": True}}, where), panda).summary
    assert free.verdict == "stable" and free.measurement_faults == 0
    assert held.verdict == "diverged" and held.measurement_faults >= 5
    assert "faster than its velocity limit" in held.stop_reason and "panda_joint" in held.stop_reason
    paper = tomllib.loads((PAPER_SCENARIO_DIR / "lmt-late.toml").read_text())
    with pytest.raises(ScenarioError, match="joint_limits needs a robot"):
        scenario_from_dict({**paper, "supervisor": {"joint_limits": True}}, "lmt.toml")


def test_the_do_mpc_peer_on_the_paper_urdf_equals_it_on_the_hand_written_arm():
    """do-mpc's NMPC built on a Robot's rigid-body model (here the paper URDF) solves the same
    problem as on the hand-written arm: the same commands to IPOPT's tolerance, cycle by cycle."""
    pytest.importorskip("do_mpc")
    from robotmpc.control.do_mpc_peer import DoMPC
    from robotmpc.native.arm import Arm

    sc = load_scenario(PAPER_SCENARIO_DIR / "lmt-late.toml")
    hand, urdf = Arm(), robots.load("paper")
    peers = [DoMPC(sc.controller_config, arm=a) for a in (hand, urdf)]
    loops = [ClosedLoop(a, p, sc.trajectory, sc.disturbance, sc.duration) for a, p in zip((hand, urdf), peers)]
    for _ in range(4):
        for lp in loops:
            lp.step()
    assert loops[0].status == loops[1].status == ["optimal-constrained"] * 4
    np.testing.assert_allclose(loops[1].us[:4], loops[0].us[:4], rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match="config is for 2 joints, the arm has 6"):
        DoMPC(sc.controller_config, arm=robots.load("ur5"))


def test_a_study_on_the_panda_draws_seven_joint_samples_inside_the_limits(panda):
    """The study takes a robot's scenario as its base: one start and one end per joint, the base's
    torque limits for the plan's check, disturbances sized for seven joints."""
    from robotmpc.experiments.study_file import STUDY_DIR, StudyError, draw_sample, load_study, study_from_dict

    study = load_study(STUDY_DIR / "panda-free-choices.toml")
    assert study.nq == 7 and study.u_max == (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    lo, hi = panda.robot.position_limits
    for i in range(3):
        sample = draw_sample(study, i, panda)
        sc = scenario_from_dict(sample["scenario"], "sample")
        assert len(sc.trajectory.q_start) == 7 and sc.arm.name == "panda"
        assert np.all((lo <= sc.trajectory.q_end) & (sc.trajectory.q_end <= hi))
        assert len(sc.disturbance.amplitude) == {"state": 14, "torque": 7}[sc.disturbance.channel]
        u = nominal(panda, sc.trajectory, int(round(sc.duration / panda.dt))).u
        assert np.all(np.abs(u) <= 0.8 * np.asarray(study.u_max))
    import tomllib

    data = tomllib.loads((STUDY_DIR / "panda-free-choices.toml").read_text())
    del data["trajectory"]["q7_end"]
    with pytest.raises(StudyError, match=r"needs 'q7_end' \(the base's arm has 7 joints\)"):
        study_from_dict(data, "s.toml")


def test_a_margin_task_on_the_panda_runs_the_panda_in_a_worker():
    """A map's task on a robot's scenario builds that robot's model and linear algebra in the worker
    (the worker kept one arm for [arm] alone and one paper-sized linear algebra: a Panda task failed)."""
    from robotmpc.experiments.margin_map import map_tasks
    from robotmpc.experiments.tasks import run_task

    (task,) = map_tasks([3.2], ("lq",), ("torque",), 0.2, 0, str(PAPER_SCENARIO_DIR / "panda-lmt-late.toml"))
    assert task["shape"] == [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
    result = run_task(task)
    assert result["stable_at_zero"] and 0 < result["margin"] < 12.8


def test_an_input_error_crosses_a_process_boundary_whole():
    """Errors with a bound pickle with their fields, so a worker's InputError reaches the caller as
    itself (unpicklable, it broke the process pool: "its worker died 4 times")."""
    import pickle

    from robotmpc.experiments.scenario_schema import ScenarioInputError
    from robotmpc.runtime.executors import ExecutorError, LocalExecutor

    for err in (InputError("u_max", "must be positive", 0.0), ScenarioInputError("f: [arm] dt", "arm.dt", 1e-4)):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err)
        assert (back.argument, back.bound) == (err.argument, err.bound)
    with pytest.raises(ExecutorError, match="task t failed: InputError: u_max must be positive"):
        list(LocalExecutor(workers=1).run(_raise_input_error, [{"id": "t"}]))


def _raise_input_error(task):
    raise InputError("u_max", "must be positive", 0.0)
