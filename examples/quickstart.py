"""Quickstart: run a bundled scenario, then the same loop on a plan of your own.

Run it from anywhere: ``python examples/quickstart.py``. The first run builds the
generated C it needs (logged; a few seconds per library) unless ``robotmpc codegen``
has built it already.
"""

from robotmpc import LMT, Arm, ControllerConfig, load_scenario, simulate
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.runs import run_scenario
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.trajectory import QuinticTrajectory

# 1. A bundled scenario: LMT on the paper's two-link arm, kicked late in its motion.
scenario = load_scenario(PAPER_SCENARIO_DIR / "lmt-late.toml")
run = run_scenario(scenario)
print(f"{scenario.name}: {run.summary.verdict}, J = {run.summary.J:.1f}")  # stable, J = 39663.8

# 2. The same closed loop on your own plan and disturbance.
arm = Arm()  # the paper's arm: T = arm.dt = 10 ms, |u| <= (90, 15) N m
controller = LMT(ControllerConfig(horizon=50), arm=arm)
plan = QuinticTrajectory(q_start=(-0.5, 0.4), q_end=(0.6, -0.6), t_start=0.5, duration=2.0)  # rad, s
kick = Disturbance("state", t_on=1.2, t_off=1.4, amplitude=(0.0, 0.2, 0.0, 0.2))  # rad/s per period
run = simulate(arm, controller, plan, kick, duration=4.0)  # s
s = run.summary
print(f"own plan: {s.verdict}, J = {s.J:.1f}, max error {s.max_tracking_error:.3f} rad")
print(f"saturated steps {s.saturated_steps}, final error {s.final_tracking_error:.1e} rad")

# run.trace holds every period: t [s], x and x_nominal, u and u_nominal [N m], alpha, beta, status.
t, e = run.trace.t, abs(run.trace.x[:, 0::2] - run.trace.x_nominal[:, 0::2]).max(axis=1)
assert s.verdict == "stable" and e[t >= 2.4].max() < 0.02  # settled 1 s after the kick
