"""The closed loop of paper section 5.4 (fig. 2) on the nonlinear arm.

Each period T (controller step k):

1. measure ``x_meas = x_k`` (+ a measurement disturbance);
2. the controller linearises at ``(x_meas, u_{k-1})`` and returns ``du``
   against the nominal ``x_N,k`` and the next N nominal torques;
3. ``u_k = clip(U_N,k + du, -u_max, u_max)`` (the actuator; counted when it
   clips);
4. the plant, the nonlinear arm integrated by RK4 with ``plant_substeps``
   (16) substeps over T, is stepped with ``u_k`` (+ a torque disturbance),
   then a state disturbance is added.

Stability (`StabilityCriterion`): the run is stable if the tracking error
(largest joint-angle deviation from the plan) never exceeds
``diverge_bound`` and, from ``settle_time`` after the disturbance ends to the
end of the run, stays below ``settle_bound``. A run whose error passes
``abort_bound`` is stopped early (it has diverged; integrating further only
produces numbers without meaning).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .arm import Arm
from .controllers import Controller
from .disturbance import Disturbance
from .trajectory import Nominal, QuinticTrajectory, nominal


@dataclass(frozen=True)
class StabilityCriterion:
    """When a run counts as stable (see module docstring). Units: rad, s."""

    settle_time: float = 1.0
    settle_bound: float = 0.02
    diverge_bound: float = 1.0
    abort_bound: float = 3.0

    def __post_init__(self):
        for name in ("settle_time", "settle_bound", "diverge_bound", "abort_bound"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"stability.{name} must be positive, got {v!r}")
            object.__setattr__(self, name, float(v))
        if not self.settle_bound < self.diverge_bound <= self.abort_bound:
            raise ValueError("stability bounds must satisfy settle_bound < diverge_bound <= abort_bound")

    def to_dict(self) -> dict:
        return {"settle_time": self.settle_time, "settle_bound": self.settle_bound,
                "diverge_bound": self.diverge_bound, "abort_bound": self.abort_bound,
                "error": "max(|q1 - q1_N|, |q2 - q2_N|) [rad]"}


@dataclass
class Trace:
    """Per-step record of a run (K steps; arrays over k)."""

    t: np.ndarray
    x: np.ndarray
    x_nominal: np.ndarray
    u: np.ndarray
    u_nominal: np.ndarray
    u_command: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    status: list
    cycle_ns: np.ndarray
    phase_ns: dict = field(default_factory=dict)


@dataclass
class Summary:
    J: float
    stable: bool
    max_abs_u: list
    saturated_steps: int
    infeasible_steps: int
    max_tracking_error: float
    final_tracking_error: float
    diverged_at: float | None
    steps: int

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class RunResult:
    trace: Trace
    summary: Summary


def tracking_error(x: np.ndarray, x_nominal: np.ndarray) -> np.ndarray:
    """max(|q1 - q1_N|, |q2 - q2_N|) per step [rad]."""
    d = x - x_nominal
    return np.maximum(np.abs(d[..., 0]), np.abs(d[..., 2]))


def measured_cost(x, x_nominal, u, u_nominal, Q, R) -> float:
    """The paper's measured cost: sum_k dx_k' Q dx_k + du_k' R du_k with the
    applied (clipped) du."""
    dx = x - x_nominal
    du = u - u_nominal
    return float(np.einsum("ki,ij,kj->", dx, Q, dx) + np.einsum("ki,ij,kj->", du, R, du))


def simulate(arm: Arm, controller: Controller, trajectory: QuinticTrajectory, disturbance: Disturbance,
             duration: float, stability: StabilityCriterion | None = None) -> RunResult:
    """Run the closed loop for ``duration`` seconds from the plan's start.

    Parameters
    ----------
    arm : Arm
        Model and plant (``plant_step``); also the controller's linearisation.
    controller : Controller
        Reset before the run.
    trajectory, disturbance : see their modules.
    duration : float
        [s]; K = round(duration / T) steps.

    Returns
    -------
    RunResult
    """
    stability = stability or StabilityCriterion()
    dt = arm.dt
    K = int(round(duration / dt))
    if K < 1:
        raise ValueError(f"duration must cover at least one period, got {duration}")
    N = controller.config.horizon
    nom: Nominal = nominal(arm, trajectory, K + N)
    u_max = controller.config.u_max
    window = disturbance.window_steps(dt)
    d = disturbance.vector()
    channel = disturbance.channel
    controller.reset()

    xs = np.empty((K, 4))
    us = np.empty((K, 2))
    ucmd = np.empty((K, 2))
    alpha = np.zeros(K)
    beta = np.zeros(K)
    status: list[str] = []
    cycle_ns = np.zeros(K, dtype=np.int64)
    phases = {p: np.zeros(K, dtype=np.int64) for p in ("model", "gains", "cost_matrix", "constraints", "qp")}

    x = nom.x[0].copy()
    u_prev = nom.u[0].copy()
    saturated = infeasible = 0
    diverged_at = None
    steps = K
    for k in range(K):
        xs[k] = x
        x_meas = x + d if (channel == "measurement" and k in window) else x
        res = controller.compute(x_meas - nom.x[k], nom.u[k:k + N], x=x_meas, u_prev=u_prev)
        u_c = nom.u[k] + res.du
        u = np.clip(u_c, -u_max, u_max)
        if np.any(u != u_c):
            saturated += 1
        if res.status.value in ("infeasible-recovered",):
            infeasible += 1
        ucmd[k] = u_c
        us[k] = u
        alpha[k], beta[k] = res.alpha, res.beta
        status.append(res.status.value)
        t = res.times
        cycle_ns[k] = t.total
        for p in phases:
            phases[p][k] = getattr(t, p)
        u_plant = u + d if (channel == "torque" and k in window) else u
        x = arm.plant_step(x, u_plant)
        if channel == "state" and k in window:
            x = x + d
        u_prev = u
        err = max(abs(x[0] - nom.x[k + 1, 0]), abs(x[2] - nom.x[k + 1, 2]))
        if err > stability.abort_bound or not np.all(np.isfinite(x)):
            diverged_at = float((k + 1) * dt)
            steps = k + 1
            break

    sl = slice(0, steps)
    trace = Trace(nom.t[sl], xs[sl], nom.x[sl], us[sl], nom.u[sl], ucmd[sl], alpha[sl], beta[sl], status,
                  cycle_ns[sl], {p: v[sl] for p, v in phases.items()})
    err = tracking_error(trace.x, trace.x_nominal)
    cfg = controller.config
    J = measured_cost(trace.x, trace.x_nominal, trace.u, trace.u_nominal, cfg.Q, cfg.R)
    t_settle = (disturbance.t_off if channel != "none" else 0.0) + stability.settle_time
    after = trace.t >= t_settle - 1e-9
    stable = (diverged_at is None and float(err.max()) <= stability.diverge_bound
              and bool(np.any(after)) and float(err[after].max()) <= stability.settle_bound)
    summary = Summary(
        J=J, stable=bool(stable), max_abs_u=np.abs(trace.u).max(axis=0).tolist(), saturated_steps=saturated,
        infeasible_steps=infeasible, max_tracking_error=float(err.max()), final_tracking_error=float(err[-1]),
        diverged_at=diverged_at, steps=steps,
    )
    return RunResult(trace, summary)
