"""The closed loop of paper section 5.4 (fig. 2) on the nonlinear arm.

Each period T (controller step k):

1. measure ``x_meas = x_k`` (the plant's sensors: + noise if it has any;
   + a measurement disturbance);
2. the controller linearises at ``(x_meas, u_{k-1})`` and returns ``du``
   against the nominal ``x_N,k`` and the next N nominal torques;
3. ``u_k = clip(U_N,k + du, -u_max, u_max)`` (the actuator; counted when it
   clips);
4. the plant (`robotmpc.sim.plants`; by default the nonlinear arm integrated
   by RK4 with ``plant_substeps`` (16) substeps over T) is stepped with
   ``u_k`` (delayed if the plant has an actuation delay; + a torque
   disturbance), then a state disturbance is added.

How a run is judged (`StabilityCriterion`, `VERDICTS`, `Summary`) lives in
`robotmpc.sim.outcome`; its names are importable from here too.

A run is also stopped, verdict ``diverged`` with the reason and the time in
its summary (``stop_reason``, ``diverged_at``), never with a traceback, when
the state leaves the model's range (non-finite, or outside the input
contract's state bounds, `robotmpc.model.contract`), the plant or the controller
cannot go on (an error they raise, a non-finite command), or the
measurement supervisor (`robotmpc.sim.supervisor`) has rejected too many
measurements in a row; a rejected measurement is not shown to the
controller, the loop holds the nominal torque instead (status
``measurement-fault``).
"""

from __future__ import annotations

import time

import numpy as np

from ..control import PHASES, Controller, ControlStatus
from ..control.cycle_c import CycleError
from ..model import contract
from ..native.arm import Arm
from .disturbance import Disturbance
from .outcome import RunResult, StabilityCriterion, Summary, Trace, measured_cost, tracking_error
from .plants import ModelPlant, Plant, PlantSpec
from .supervisor import MeasurementSupervisor, SupervisorConfig
from .trajectory import Nominal, QuinticTrajectory, nominal

_clock = time.perf_counter_ns
_cpu_clock = time.thread_time_ns  # CPU time of this thread: what another tenant's load does not add
SATURATION_TOL = 1e-9  # N m
MEASUREMENT_FAULT = "measurement-fault"  # Trace.status of a period whose measurement the supervisor rejected
# What the plant or the controller may raise when it cannot go on (the run then stops, "diverged").
_LOOP_ERRORS = (ValueError, ArithmeticError, CycleError)
# The most periods one run may have: a run keeps ~200 bytes a period (the
# plan, the trace, the timings) and steps the controller each one. The longest
# scenario run at the finest period a scenario accepts (robotmpc.experiments.scenarios:
# MAX_DURATION / MIN_DT = 120 s / 1e-4 s), ~0.3 GB; a duration / dt of 1e11
# (dt = 1e-9) was a MemoryError after the arm's build.
MAX_PERIODS = 1_200_000


# How far a nominal torque may pass its limit before the plan is refused: roundoff of
# the inverse dynamics, not a margin (a plan exactly at its limit is flown).
PLAN_TORQUE_TOL = 1e-9


def _check_plan_torques(arm: Arm, nom: Nominal, u_max: np.ndarray, periods: int) -> None:
    """Refuse, before the run, a plan whose nominal torques (Newton-Euler)
    pass the torque limits over the periods the controller reads (the run's
    and one horizon past it): no controller keeps it inside them, and the run
    would only end ``diverged``. The error names the joint, the time and the
    excess."""
    U = nom.u[:periods]
    over = np.abs(U) - np.asarray(u_max) * (1.0 + PLAN_TORQUE_TOL)
    if not (over > 0).any():
        return
    k, j = np.unravel_index(np.argmax(np.abs(U) / u_max), U.shape)
    names = getattr(getattr(arm, "robot", None), "joint_names", None)
    joint = f"joint {j + 1}" + (f" ({names[j]})" if names else "")
    bad = np.flatnonzero((over > 0).any(axis=1))
    raise contract.InputError(
        "trajectory",
        f"needs more torque than the limits allow: {joint} needs {U[k, j]:.4g} N m at t = {k * arm.dt:.3f} s, "
        f"{abs(U[k, j]) / u_max[j]:.3g} times its limit {u_max[j]:g} N m (nominal torques over a limit from "
        f"t = {bad[0] * arm.dt:.3f} to {bad[-1] * arm.dt:.3f} s); slow the plan down, move it, or raise u_max",
    )


class ClosedLoop:
    """The loop of one run, advanced one control period at a time.

    `simulate` runs it to the end; the benchmark steps several in lockstep
    so that machine noise hits every controller alike.

    Parameters are those of `simulate`.
    """

    def __init__(
        self,
        arm: Arm,
        controller: Controller,
        trajectory: QuinticTrajectory,
        disturbance: Disturbance,
        duration: float,
        stability: StabilityCriterion | None = None,
        plant: Plant | None = None,
        supervisor: SupervisorConfig | None = None,
    ):
        self.stability = stability or StabilityCriterion()
        self.arm, self.controller, self.disturbance = arm, controller, disturbance
        self.plant = plant if plant is not None else ModelPlant(PlantSpec(), arm.params, arm=arm)
        if abs(self.plant.dt - arm.dt) > 1e-15:
            raise ValueError(f"the plant's period ({self.plant.dt} s) differs from the controller's ({arm.dt} s)")
        dt = arm.dt
        if not duration / dt <= MAX_PERIODS:  # also NaN
            raise contract.InputError(
                "duration",
                f"/ T = {duration / dt:.6g} periods (duration {duration!r} s, T {dt:g} s) is more than "
                f"MAX_PERIODS = {MAX_PERIODS} (robotmpc.sim.simulation)",
                bound=MAX_PERIODS,
            )
        K = int(round(duration / dt))
        if K < 1:
            raise ValueError(f"duration must cover at least one period, got {duration}")
        self.K = K
        self.N = controller.config.horizon
        if isinstance(controller, Controller):
            controller.check_settings_applied()  # before any work: a setting no cycle would apply
        self.nom: Nominal = nominal(arm, trajectory, K + self.N + 1)
        _check_plan_torques(arm, self.nom, controller.config.u_max, K + self.N)
        self._window = set(disturbance.window_steps(dt))
        self._d = disturbance.vector()
        nu = controller.config.nu  # the controller's arm: its config is sized for it
        nx = 2 * nu
        need = {"state": nx, "measurement": nx, "torque": nu}.get(disturbance.channel)
        if need is not None and self._d.size != need:
            raise contract.InputError(
                "disturbance.amplitude",
                f"has {self._d.size} entries; the {disturbance.channel} channel of this {nu}-joint arm needs {need}",
            )
        self._state_bound = contract.state_bound(nu)
        self._u_max = controller.config.u_max
        controller.reset()
        self.xs = np.empty((K, nx))
        self.us = np.empty((K, nu))
        self.ucmd = np.empty((K, nu))
        self.alpha = np.zeros(K)
        self.beta = np.zeros(K)
        self.status: list[str] = []
        self.gains_path: list[str] = []  # per cycle, ControlResult.gains_path ("none" on a measurement fault)
        self.deadline_phase: list[str] = []  # per cycle, ControlResult.deadline_phase ("" on a measurement fault)
        self.newton_steps = np.zeros(K, dtype=np.int32)
        self.offset: np.ndarray | None = None  # allocated at the first offset-free result
        self.cycle_ns = np.zeros(K, dtype=np.int64)
        self.cycle_cpu_ns = np.zeros(K, dtype=np.int64)  # the calling thread's CPU time of each call
        self.phase_ns = {p: np.zeros(K, dtype=np.int64) for p in PHASES}
        self.x = self.nom.x[0].copy()
        self.u_prev = self.nom.u[0].copy()
        self.plant.reset(u_initial=self.u_prev)
        self.supervisor = MeasurementSupervisor(arm, supervisor)
        self.supervisor.reset(self.x)
        self.k = 0
        self.saturated = 0
        self.infeasible = 0
        self.diverged_at: float | None = None
        self.stop_reason: str | None = None

    @property
    def done(self) -> bool:
        return self.k >= self.K or self.diverged_at is not None

    def _stop(self, k: int, reason: str) -> None:
        """Stop the run after period k (k + 1 periods recorded or not, see callers)."""
        self.diverged_at = float(k * self.arm.dt)
        self.stop_reason = reason

    def step(self) -> None:
        """One control period (see the module docstring)."""
        k, x, nom, ch = self.k, self.x, self.nom, self.disturbance.channel
        in_window = k in self._window
        self.xs[k] = x
        x_meas = self.plant.measure(x)
        if ch == "measurement" and in_window:
            x_meas = x_meas + self._d
        fault = self.supervisor.check(x_meas)
        t0, c0 = _clock(), _cpu_clock()
        if fault is None:
            try:
                res = self.controller.compute(
                    x_meas - nom.x[k],
                    nom.u[k : k + self.N],
                    x=x_meas,
                    u_prev=self.u_prev,
                    x_nominal=nom.x[k + 1 : k + 1 + self.N],
                )
            except _LOOP_ERRORS as exc:
                return self._stop(k, f"the controller could not go on at t = {k * self.arm.dt:.2f} s: {exc}")
            self.cycle_ns[k] = _clock() - t0
            self.cycle_cpu_ns[k] = _cpu_clock() - c0
            if not np.isfinite(res.du).all():  # a controller of the user's own may break the promise
                return self._stop(k, f"the controller returned a non-finite command at t = {k * self.arm.dt:.2f} s")
            self.supervisor.accept(x_meas)
            du, status = res.du, res.status.value
        else:
            if self.supervisor.reject():
                return self._stop(
                    k,
                    f"measurement supervisor: {self.supervisor.consecutive} consecutive faults, "
                    f"the last at t = {k * self.arm.dt:.2f} s: {fault}",
                )
            res, du, status = None, 0.0, MEASUREMENT_FAULT  # hold the nominal torque
            self.gains_path.append("none")
            self.deadline_phase.append("")
        u_c = nom.u[k] + du
        u = np.clip(u_c, -self._u_max, self._u_max)
        # Counted when the actuator really had to clip (not for a last-ulp
        # overshoot of a command computed to sit exactly on the limit).
        if np.any(np.abs(u_c) > self._u_max + SATURATION_TOL):
            self.saturated += 1
        if res is not None and res.status is ControlStatus.INFEASIBLE_RECOVERED:
            self.infeasible += 1
        self.ucmd[k] = u_c
        self.us[k] = u
        self.status.append(status)
        if res is not None:
            self.gains_path.append(getattr(res, "gains_path", "none"))
            self.deadline_phase.append(getattr(res, "deadline_phase", ""))
            self.newton_steps[k] = getattr(res, "newton_steps", 0)
            self.alpha[k], self.beta[k] = res.alpha, res.beta
            if getattr(res, "torque_offset", None) is not None:
                if self.offset is None:
                    self.offset = np.zeros((self.K, self.us.shape[1]))
                self.offset[k] = res.torque_offset
            t = res.times
            for p in PHASES:
                self.phase_ns[p][k] = getattr(t, p)
        self.k = k + 1
        try:
            x = self.plant.step(x, u, external=self._d if (ch == "torque" and in_window) else None)
        except _LOOP_ERRORS as exc:
            return self._stop(k + 1, f"the plant could not go on at t = {k * self.arm.dt:.2f} s: {exc}")
        if ch == "state" and in_window:
            x = x + self._d
        self.supervisor.advance(u)
        self.x, self.u_prev = x, u
        t_next = (k + 1) * self.arm.dt
        if not np.isfinite(x).all():
            return self._stop(k + 1, f"the state is not finite at t = {t_next:.2f} s")
        over = np.abs(x) > self._state_bound
        if over.any():
            i = int(np.flatnonzero(over)[0])
            return self._stop(
                k + 1,
                f"the state left the model's range at t = {t_next:.2f} s: |x[{i}]| = "
                f"{abs(x[i]):.6g} > {self._state_bound[i]:g} (robotmpc.model.contract)",
            )
        err = float(np.abs(x[0::2] - nom.x[k + 1, 0::2]).max())  # the largest joint's tracking error
        if err > self.stability.abort_bound:
            self._stop(
                k + 1,
                f"the tracking error passed abort_bound at t = {t_next:.2f} s: {err:.6g} > "
                f"{self.stability.abort_bound:g} rad",
            )

    def result(self) -> RunResult:
        """Trace and summary of the steps run so far."""
        n = self.k
        sl = slice(0, n)
        nom = self.nom
        trace = Trace(
            nom.t[sl],
            self.xs[sl],
            nom.x[sl],
            self.us[sl],
            nom.u[sl],
            self.ucmd[sl],
            self.alpha[sl],
            self.beta[sl],
            list(self.status),
            self.cycle_ns[sl],
            {p: v[sl] for p, v in self.phase_ns.items()},
            None if self.offset is None else self.offset[sl],
        )
        # A run stopped in its first period has no full period: judge the state it had.
        m = max(n, 1)
        err = tracking_error(self.xs[:m], nom.x[:m])
        cfg = self.controller.config
        J = measured_cost(trace.x, trace.x_nominal, trace.u, trace.u_nominal, cfg.Q, cfg.R)
        verdict = self.stability.verdict(
            trace.t, err, self.disturbance.end, stopped=self.diverged_at is not None, complete=n >= self.K
        )
        stable = verdict == "stable"
        summary = Summary(
            J=J,
            stable=bool(stable),
            max_abs_u=np.abs(trace.u).max(axis=0).tolist() if n else [0.0] * self.us.shape[1],
            saturated_steps=self.saturated,
            infeasible_steps=self.infeasible,
            max_tracking_error=float(err.max()),
            final_tracking_error=float(err[-1]),
            diverged_at=self.diverged_at,
            steps=n,
            verdict=verdict,
            stop_reason=self.stop_reason,
            measurement_faults=self.supervisor.faults,
        )
        inner = getattr(self.controller, "inner", self.controller)  # through an OffsetFree wrapper
        return RunResult(trace, summary, self.plant.to_dict(), getattr(inner, "backend", None))


def simulate(
    arm: Arm,
    controller: Controller,
    trajectory: QuinticTrajectory,
    disturbance: Disturbance,
    duration: float,
    stability: StabilityCriterion | None = None,
    plant: Plant | None = None,
    supervisor: SupervisorConfig | None = None,
) -> RunResult:
    """Run the closed loop for ``duration`` seconds from the plan's start.

    Parameters
    ----------
    arm : Arm
        The controller's model: the nominal torques come from its inverse
        dynamics (and the controller linearises it).
    controller : Controller
        Reset before the run.
    trajectory, disturbance : see their modules.
    duration : float
        [s]; K = round(duration / T) steps, at most `MAX_PERIODS`.
    stability : StabilityCriterion, optional
    plant : Plant, optional
        What is controlled (`robotmpc.sim.plants`); by default the arm's own
        equations (`ModelPlant` of ``arm``), as in the paper.
    supervisor : SupervisorConfig, optional
        The measurement supervisor's bounds (`robotmpc.sim.supervisor`; its
        defaults if omitted).

    Returns
    -------
    RunResult

    Raises
    ------
    robotmpc.model.contract.InputError
        A run of more than `MAX_PERIODS` periods, a plan whose nominal
        torques pass the controller's ``u_max`` (naming the joint, the time
        and the factor), or a controller given ``offset_free=True`` that no
        `OffsetFree` wraps; each before any period is run.
    """
    loop = ClosedLoop(arm, controller, trajectory, disturbance, duration, stability, plant, supervisor)
    while not loop.done:
        loop.step()
    return loop.result()
