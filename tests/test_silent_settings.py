"""Settings that did nothing and mistakes taken without a word, found by an
audit: a configuration's ``offset_free`` on a controller nothing wraps (the
same J to the digit as without it), and a plan that needs more torque than
the limits allow (flown, and ended ``diverged`` with only ``stop_reason`` to
say why). Each is refused before any work, with what to do; what it must
still accept is flown."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from test_robots import ORIGINAL, _pin_model, _pin_q

from robotmpc import robots
from robotmpc.control import LM, LMT, LQ, ControllerConfig, OffsetFree
from robotmpc.model.contract import InputError
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.simulation import simulate
from robotmpc.sim.trajectory import QuinticTrajectory

N = 50


@pytest.mark.parametrize("cls", [LQ, LM, LMT])
@pytest.mark.parametrize("backend", ["c", "python"])
def test_offset_free_on_a_bare_controller_is_refused_and_changes_nothing(arm, la, cls, backend):
    """``ControllerConfig(offset_free=True)`` given to a controller alone is
    refused at its first cycle (InputError naming the config and saying to
    wrap it); nothing is stored. Wrapped in OffsetFree it is applied: the
    torque offset is estimated from the second cycle on."""
    cfg = ControllerConfig(offset_free=True)
    bare = cls(cfg, arm=arm, linalg=la, backend=backend)
    x, U = np.array([0.1, 0.0, 0.2, 0.0]), np.tile([10.0, 2.0], (N, 1))
    with pytest.raises(InputError, match=r"offset_free=True.*OffsetFree") as info:
        bare.compute(np.full(4, 0.01), U, x=x, u_prev=np.zeros(2))
    assert info.value.argument == "config"
    with pytest.raises(RuntimeError):  # refused: no cycle was kept
        bare.gains()
    wrapped = OffsetFree(cls(cfg, arm=arm, linalg=la, backend=backend))
    wrapped.compute(np.zeros(4), U, x=x, u_prev=np.zeros(2))
    r = wrapped.compute(np.zeros(4), U, x=x + np.array([0, 0.01, 0, 0]), u_prev=np.zeros(2))
    assert np.abs(r.torque_offset).max() > 0
    plain = cls(dataclasses.replace(cfg, offset_free=False), arm=arm, linalg=la, backend=backend)
    assert plain.compute(np.zeros(4), U, x=x, u_prev=np.zeros(2)).torque_offset is None


def test_simulate_refuses_offset_free_on_a_bare_controller_before_the_run(arm, la):
    traj = QuinticTrajectory(q_start=(0.0, 0.0), q_end=(0.3, 0.2), t_start=0.0, duration=0.5)
    with pytest.raises(InputError, match="OffsetFree") as info:
        simulate(arm, LMT(ControllerConfig(offset_free=True), arm=arm, linalg=la), traj, Disturbance(), 0.6)
    assert info.value.argument == "config"


def _pinocchio_plan_torques(robot_name: str, traj: QuinticTrajectory, dt: float, steps: int) -> np.ndarray:
    """The plan's inverse dynamics by pinocchio's RNEA at each period (the oracle)."""
    robot = robots.load(robot_name).robot
    model = _pin_model(ORIGINAL[robot_name], robot.joint_names, robots.BUNDLED[robot_name].locked)
    data = model.createData()
    Q, dQ, ddQ = traj.sample(np.arange(steps) * dt)
    return np.array([pin.rnea(model, data, _pin_q(model, q), dq, ddq) for q, dq, ddq in zip(Q, dQ, ddQ)])


def test_a_plan_beyond_the_torque_limits_is_refused_naming_joint_time_and_excess():
    """The paper robot (its URDF) on a fast move, limits set from pinocchio's
    inverse dynamics of the plan: 0.9 of the largest |tau_2| is refused before
    the run, naming joint 2, the time of that peak and 1.11 times the limit;
    1.001 of it is flown."""
    paper = robots.load("paper")
    traj = QuinticTrajectory(q_start=(0.0, 0.0), q_end=(1.0, 1.5), t_start=0.1, duration=0.5)
    duration = 0.8
    steps = int(round(duration / paper.dt)) + N
    tau = _pinocchio_plan_torques("paper", traj, paper.dt, steps)
    peak = np.abs(tau[:, 1]).max()
    k_peak = int(np.argmax(np.abs(tau[:, 1])))
    tight = ControllerConfig.for_robot(paper, u_max=[1e3, 0.9 * peak])
    with pytest.raises(InputError) as info:
        simulate(paper, LQ(tight, arm=paper), traj, Disturbance(), duration)
    msg = str(info.value)
    assert info.value.argument == "trajectory"
    assert "joint 2" in msg and f"t = {k_peak * paper.dt:.3f} s" in msg and "1.11 times" in msg, msg
    loose = ControllerConfig.for_robot(paper, u_max=[1e3, 1.001 * peak])
    res = simulate(paper, LQ(loose, arm=paper), traj, Disturbance(), duration)
    assert res.summary.verdict != "diverged"
