"""A robot from its URDF: read the chain, build its generated C on first use, control it.

The file here is the Franka Panda installed with robotmpc; put the path of your own URDF in
its place. The first use of a robot builds its C (logged: tens of seconds, once); later runs
load it.
"""

import logging

import numpy as np

from robotmpc import LMT, Arm, ControllerConfig, robots, simulate
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.trajectory import QuinticTrajectory

logging.basicConfig(level=logging.WARNING, format="%(message)s")  # shows what a first use builds

urdf = robots.path("panda")  # your_arm.urdf
joints = [f"panda_joint{i}" for i in range(1, 8)]  # the chain, base to tip
fingers = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}  # other movable joints, locked [m]
arm = Arm.from_urdf(urdf, joints=joints, locked=fingers)
robot = arm.robot
print(f"{robot.name}: {robot.nq} joints, effort limits {robot.effort_limits} N m, T = {arm.dt} s")

# The model read from the file: the torque that holds a pose at rest [N m] must hold it.
q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])  # rad
hold = arm.inverse_dynamics(q, np.zeros(7), np.zeros(7))
x_rest = np.stack([q, np.zeros(7)], axis=1).ravel()  # [q1, dq1, ..., q7, dq7]
print("holding torque:", np.round(hold, 2))
assert np.abs(arm.forward_dynamics(x_rest, hold)[1::2]).max() < 1e-9  # no acceleration [rad/s^2]

cfg = ControllerConfig.for_robot(arm)  # u_max = the effort limits; Q = diag(1000, 10), R = 0.1 per joint
plan = QuinticTrajectory(q, (1.2, 0.6, -0.5, -1.2, 1.0, 1.0, -0.5), t_start=0.5, duration=2.0)  # rad, s
kick = Disturbance("state", 1.8, 2.0, (0.0, 0.1) * robot.nq)  # rad, rad/s per period on every joint
run = simulate(arm, LMT(cfg, arm=arm), plan, kick, duration=3.5)
s = run.summary
print(f"{s.verdict}: J = {s.J:.1f}, max error {s.max_tracking_error:.3f} rad, saturated {s.saturated_steps}")
print("max |u| [N m]:", np.round(s.max_abs_u, 1))
assert s.verdict == "stable"
