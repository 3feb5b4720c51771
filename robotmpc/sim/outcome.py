"""What a closed-loop run produces and how it is judged.

Stability (`StabilityCriterion`): the run is stable if the tracking error
(largest joint-angle deviation from the plan) never exceeds
``diverge_bound`` and, from ``settle_time`` after the disturbance ends to the
end of the run, stays below ``settle_bound``. A run whose error passes
``abort_bound`` is stopped early (it has diverged; integrating further only
produces numbers without meaning). Each run also gets a verdict saying how
it ended (`VERDICTS`): stable, not-settled (slow recovery), excursion (past
diverge_bound) or diverged (stopped).

`robotmpc.sim.simulation` runs the loop; this module holds its records (`Trace`,
`Summary`, `RunResult`), the verdicts and the two measures every run gets
(`tracking_error`, `measured_cost`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class StabilityCriterion:
    """When a run counts as stable (see module docstring). Units: rad, s.

    Parameters
    ----------
    settle_time : float
        [s] after the disturbance ends from which the error must stay below ``settle_bound``.
    settle_bound : float
        [rad] the settled tracking error.
    diverge_bound : float
        [rad] an error past it is an excursion (the run goes on).
    abort_bound : float
        [rad] an error past it stops the run (diverged).
    """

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

    def settle_from(self, disturbance_end: float) -> float:
        """Start of the settle check [s]: ``settle_time`` after the
        disturbance ends (after t = 0 without one).

        Parameters
        ----------
        disturbance_end : float
            [s] the end of the disturbance window (0 without one).
        """
        return disturbance_end + self.settle_time

    def verdict(self, t, error, disturbance_end: float, *, stopped: bool = False, complete: bool = True) -> str:
        """How a run ended (one of `VERDICTS`), from its tracking error.

        Parameters
        ----------
        t : array_like (K,)
            Times of the error samples [s].
        error : array_like (K,)
            Tracking error ``max(|q1 - q1_N|, |q2 - q2_N|)`` at those times [rad].
        disturbance_end : float
            When the disturbance ended [s] (0 without one).
        stopped : bool
            The loop stopped the run because the error passed ``abort_bound``.
        complete : bool
            The run reached its last period.

        Notes
        -----
        Bounds are inclusive on the good side: an error equal to
        ``diverge_bound`` is no excursion, one equal to ``settle_bound`` is
        settled; the settle check includes the sample at exactly
        ``settle_from``.
        """
        if stopped:
            return "diverged"
        if not complete:
            return "incomplete"
        t, error = np.asarray(t, dtype=float), np.asarray(error, dtype=float)
        if float(error.max()) > self.diverge_bound:
            return "excursion"
        after = t >= self.settle_from(disturbance_end) - 1e-9
        if not after.any() or float(error[after].max()) > self.settle_bound:
            return "not-settled"
        return "stable"

    def to_dict(self) -> dict:
        return {
            "settle_time": self.settle_time,
            "settle_bound": self.settle_bound,
            "diverge_bound": self.diverge_bound,
            "abort_bound": self.abort_bound,
            "error": "max(|q1 - q1_N|, |q2 - q2_N|) [rad]",
            "verdicts": VERDICTS,
        }


@dataclass
class Trace:
    """Per-period record of a run: K periods k = 0 .. K-1, row k of every
    array is period k (`robotmpc.sim.simulation.simulate` makes it; nx = 2 n
    states ``[q1, dq1, ..., qn, dqn]``, nu = n torques).

    Parameters
    ----------
    t : ndarray (K,)
        Times k T [s].
    x : ndarray (K, nx)
        The plant's state at the start of period k (before its measurement
        noise or disturbance) [rad, rad/s].
    x_nominal : ndarray (K, nx)
        The plan's state ``x_N,k`` [rad, rad/s].
    u : ndarray (K, nu)
        The torque applied over period k, ``clip(u_command, -u_max,
        u_max)`` [N m].
    u_nominal : ndarray (K, nu)
        The plan's inverse-dynamics torque ``U_N,k`` [N m].
    u_command : ndarray (K, nu)
        ``U_N,k + du_k`` before the actuator's clipping [N m]; ``U_N,k``
        where the measurement was rejected (``status`` "measurement-fault").
    alpha, beta : ndarray (K,)
        The controller's interpolation weights (`ControlResult`; 0 where it
        did not run).
    status : list of str
        K entries: the `ControlStatus` value of each cycle, or
        "measurement-fault".
    cycle_ns : ndarray (K,) of int64
        Wall time of each controller call as the loop saw it [ns].
    phase_ns : dict of str to ndarray (K,) of int64
        The controller's own phase times per `robotmpc.control.PHASES` name
        [ns] (`PhaseTimes`).
    torque_offset : ndarray (K, nu) or None
        The offset-free estimate fed forward [N m], None without offset-free
        tracking.
    """

    t: np.ndarray
    x: np.ndarray
    x_nominal: np.ndarray
    u: np.ndarray
    u_nominal: np.ndarray
    u_command: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    status: list
    cycle_ns: np.ndarray  # wall time of each controller call, as the loop saw it
    phase_ns: dict = field(default_factory=dict)
    torque_offset: np.ndarray | None = None  # (K, nu) the offset-free estimate fed forward [N m], if any


@dataclass
class Summary:
    """A run's measures and verdict (`RunResult.summary`; a run record's ``summary``).

    Parameters
    ----------
    J : float
        The measured cost, `measured_cost` of the applied (clipped) torques.
    stable : bool
        ``verdict == "stable"``.
    max_abs_u : list of float
        Per joint, the largest applied torque's magnitude [N m, or N for a
        prismatic joint]: after clipping, so at most ``u_max``.
    saturated_steps : int
        Periods in which the actuator clipped the command: some joint's
        command before clipping, ``U_N + du``, exceeded its limit ``u_max``
        (by more than ``robotmpc.sim.simulation.SATURATION_TOL``, 1e-9 N m,
        the rounding of a command computed to sit on it). A command at its
        limit exactly is not clipped and not counted: a controller whose
        plan meets the limits (LM, LMT, the MPC) can hold a joint at its
        limit for many periods with 0 here and ``max_abs_u`` at the limit.
        It counts clipping only, not the cycles whose constraints were active.
    infeasible_steps : int
        Periods whose controller answered ``INFEASIBLE_RECOVERED`` (no
        (alpha, beta) met the horizon constraints; its policy chose the command).
    max_tracking_error, final_tracking_error : float
        The largest and the last `tracking_error` of the run [rad].
    diverged_at : float or None
        When the loop stopped the run early [s] (None: it was not stopped).
    steps : int
        Periods run.
    verdict : str
        How the run ended, one of `VERDICTS`.
    stop_reason : str or None
        Why the loop stopped the run early (None: it ran to its end).
    measurement_faults : int
        Measurements the supervisor rejected.
    """

    J: float
    stable: bool
    max_abs_u: list
    saturated_steps: int
    infeasible_steps: int
    max_tracking_error: float
    final_tracking_error: float
    diverged_at: float | None
    steps: int
    verdict: str  # see VERDICTS
    stop_reason: str | None = None  # why the loop stopped the run early (None: it ran to its end)
    measurement_faults: int = 0  # measurements the supervisor rejected

    def to_dict(self) -> dict:
        return dict(self.__dict__)


# How a run ends, from best to worst (`StabilityCriterion`):
VERDICTS = {
    "stable": "never past diverge_bound, and below settle_bound from settle_time after the disturbance",
    "not-settled": "never past diverge_bound, but still above settle_bound after settle_time (slow recovery)",
    "excursion": "passed diverge_bound but never abort_bound (the run went to its end)",
    "diverged": "stopped: passed abort_bound, or the loop could not go on (see the summary's stop_reason)",
    "incomplete": "the loop has not reached its last period yet (a result taken mid-run)",
}


@dataclass
class RunResult:
    """What one closed-loop run produced (`robotmpc.sim.simulation.simulate`,
    `robotmpc.experiments.runs.run_scenario`).

    Parameters
    ----------
    trace : Trace
        The per-period record.
    summary : Summary
        The run's measures and verdict (``J``, ``verdict``, ``stop_reason``, ...).
    plant : dict or None
        What stepped the run (``Plant.to_dict``: engine and parameters).
    backend : str or None
        Where the controller's cycles ran, ``"c"`` or ``"python"`` (None for
        a controller of the user's own without ``backend``).
    """

    trace: Trace
    summary: Summary
    plant: dict | None = None  # what stepped the run (`Plant.to_dict`)
    backend: str | None = None  # where the controller's cycles ran ("c" or "python")


def tracking_error(x: np.ndarray, x_nominal: np.ndarray) -> np.ndarray:
    """max_i |q_i - q_i,N| over the joints, per step [rad] (states ``[q1, dq1, ..., qn, dqn]``)."""
    d = x - x_nominal
    return np.abs(d[..., 0::2]).max(axis=-1)


def measured_cost(x, x_nominal, u, u_nominal, Q, R) -> float:
    """The paper's measured cost: sum_k dx_k' Q dx_k + du_k' R du_k with the
    applied (clipped) du."""
    dx = x - x_nominal
    du = u - u_nominal
    return float(np.einsum("ki,ij,kj->", dx, Q, dx) + np.einsum("ki,ij,kj->", du, R, du))
