"""Your own closed loop: LMT on the paper's arm, every period written out, no `simulate`.

Each period T = 10 ms: hand the controller the deviation from the plan and the next N
nominal torques, apply U_N,k + du clipped to the torque limits, step the plant. A velocity
kick hits both joints in the middle of the run; the run goes on after the plan has ended.
"""

import numpy as np

from robotmpc import LMT, Arm, ControllerConfig, ControlStatus, simulate
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.trajectory import QuinticTrajectory, nominal

arm = Arm()  # the paper's two-link arm; x = [q1, dq1, q2, dq2] [rad, rad/s], u [N m]
cfg = ControllerConfig(horizon=50)  # the paper's Q and R, |u| <= (90, 15) N m, N = 50 periods
ctrl = LMT(cfg, arm=arm)
N, u_max, K = cfg.horizon, cfg.u_max, 400  # K periods: a 4 s run

plan = QuinticTrajectory((-0.8, 0.6), (0.9, -0.9), t_start=0.5, duration=2.5)  # moves from 0.5 s to 3.0 s
nom = nominal(arm, plan, K + 1)  # nom.x[k] = x_N,k and nom.u[k] = U_N,k (inverse dynamics), k = 0..K


def window(a, k):
    """Rows k .. k+N-1 of a; past its end, its last row: the plan held at rest."""
    return a[np.minimum(np.arange(k, k + N), len(a) - 1)]


kick = np.array([0.0, 0.25, 0.0, 0.25])  # [rad, rad/s] added to the state after each step ...
kick_periods = range(150, 170)  # ... from 1.5 s to 1.7 s

x, u_prev = nom.x[0].copy(), nom.u[0].copy()  # start on the plan; u_{-1} = U_N,0
xs, us, constrained = np.empty((K, 4)), np.empty((K, 2)), 0
for k in range(K):
    res = ctrl.compute(x - nom.x[k], window(nom.u, k), x=x, u_prev=u_prev, x_nominal=window(nom.x, k + 1))
    constrained += res.status is not ControlStatus.OPTIMAL_UNCONSTRAINED  # the LQ plan broke a limit
    u = np.clip(nom.u[k] + res.du, -u_max, u_max)  # the actuator; equal to res.u
    xs[k], us[k] = x, u
    x = arm.plant_step(x, u)  # the nonlinear arm over T (RK4, 16 substeps)
    if k in kick_periods:
        x = x + kick
    u_prev = u

dx, du = xs - nom.x[:K], us - nom.u[:K]
J = float(np.einsum("ki,ij,kj->", dx, cfg.Q, dx) + np.einsum("ki,ij,kj->", du, cfg.R, du))
error = np.abs(dx[:, 0::2]).max(axis=1)  # tracking error [rad], the worse joint
print(f"J = {J:.6f}, max error {error.max():.3f} rad, after 2.7 s {error[270:].max():.1e} rad")
print(f"{constrained} of {K} cycles constrained by the torque limits")

# The same run through simulate, which is this loop plus a measurement supervisor and a stop on divergence.
run = simulate(arm, LMT(cfg, arm=arm), plan, Disturbance("state", 1.5, 1.7, tuple(kick)), K * arm.dt)
print(f"simulate: J = {run.summary.J:.6f}, |J - J_sim| / J = {abs(J - run.summary.J) / J:.1e}")
assert error[270:].max() < 0.02, "the tracking error did not settle 1 s after the kick"
assert abs(J - run.summary.J) <= 1e-12 * J and np.allclose(xs, run.trace.x, rtol=0, atol=1e-12)
