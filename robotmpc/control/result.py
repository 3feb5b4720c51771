"""What every controller returns each cycle."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

PHASES = ("model", "gains", "cost_matrix", "constraints", "qp")
GAINS_PATHS = ("none", "warm", "cold", "kept")  # ControlResult.gains_path (rmpc_gains_path)
# ControlResult.deadline_phase, by the C result's deadline_phase (RMPC_PHASE_*; 0: none, the model is never skipped)
DEADLINE_PHASES = ("",) + PHASES[1:]


def deadline_note(phase: str) -> str:
    """``solver_status`` of a cycle whose clock did not pay for ``phase``
    (one of `DEADLINE_PHASES` but "" and "qp"): no QP was run."""
    return f"not-run (deadline: no time for the {phase.replace('_', ' ')})"


class ControlStatus(str, enum.Enum):
    """How the cycle's command was obtained."""

    OPTIMAL_UNCONSTRAINED = "optimal-unconstrained"
    """The LQ prediction meets every horizon constraint (or the controller
    is plain LQ): alpha = beta = 0, du = -K_LQ dx."""
    OPTIMAL_CONSTRAINED = "optimal-constrained"
    """OSQP solved the (alpha, beta) QP and the solution passed the checks."""
    INFEASIBLE_RECOVERED = "infeasible-recovered"
    """No (alpha, beta) meets the horizon constraints; the configured
    infeasibility policy chose the command."""
    SOLVER_FAILED_RECOVERED = "solver-failed-recovered"
    """OSQP did not return a usable answer (max iterations, inaccurate,
    non-finite, or a solution failing the checks, also after one tighter
    re-solve) and did not prove infeasibility: the cheapest candidate
    certified feasible was used (OSQP's point, or a pure candidate), or, if
    none could be certified, the infeasibility policy's choice."""
    ROLLOUT_RANKED = "rollout-ranked"
    """The rollout policy with ``rollout_scope = "constrained"``: the LQ plan
    breaks a horizon row, and the candidate whose clipped rollout costs
    least was applied without a QP (`robotmpc.control.rollout`); it may
    break rows in prediction (``max_violation`` says by how much)."""
    DEADLINE_FALLBACK = "deadline-fallback"
    """The cycle's deadline (`ControllerConfig.deadline_us`) did not pay for a
    phase; ``ControlResult.deadline_phase`` names which.

    ``"qp"``: it cut or skipped a QP solve (or the rollout policy's ranking)
    before it gave a usable answer; the command is the best checked one at
    hand, as for SOLVER_FAILED_RECOVERED (the cheapest certified feasible
    candidate, else the infeasibility policy's choice from what could still
    run). With ``deadline_clock``, the clock pays for every phase
    (`ControllerConfig`): ``"gains"`` before K_LQ, the last good cycle's
    K_LQ on this ``dx`` (``gains_path`` ``"kept"``; ``du = 0``, the nominal
    torque, before any good cycle, less the offset of an `OffsetFree`
    wrapper); ``"gains"`` before K_ML,
    ``"cost_matrix"`` or ``"constraints"``, the LQ command ``-K_LQ dx``,
    which the actuator clips (``max_violation``: its plan's largest
    violation of the horizon rows, NaN before they were checked)."""


@dataclass(frozen=True)
class PhaseTimes:
    """Wall time of each phase of the cycle [ns] (perf_counter_ns; the C
    backend: CLOCK_MONOTONIC); the phases are `PHASES`.

    Parameters
    ----------
    model : int
        The linearisation (or the given model's checks).
    gains : int
        K_LQ, and K_ML when the cycle needs it.
    cost_matrix : int
        The two-mode cost matrix P (LM, LMT; the MPC peer: its QP's data).
    constraints : int
        The horizon rows: the LQ plan's check, the rows linear in (alpha, beta).
    qp : int
        The QP, its checks and recovery, and the result's bookkeeping.
    """

    model: int = 0
    gains: int = 0
    cost_matrix: int = 0
    constraints: int = 0
    qp: int = 0

    @property
    def total(self) -> int:
        return self.model + self.gains + self.cost_matrix + self.constraints + self.qp


@dataclass(frozen=True)
class ControlResult:
    """One controller cycle.

    Attributes
    ----------
    du : ndarray (nu,)
        Feedback torque deviation [N m]; the command is ``U_N + du``.
    alpha, beta : float
        Interpolation weights. LM: alpha weighs ML (eq. 10), beta = 0.
        LMT: alpha weighs the tail, beta weighs ML (eq. 15). LQ: both 0.
    status : ControlStatus
    cost : float
        Predicted cost ``J`` of the chosen plan (eq. 6 on deviations).
    max_violation : float
        Largest predicted violation of a horizon constraint by the chosen
        plan [N m, or state units]; 0 when it is feasible. LQ: not computed
        (nan).
    solver_status : str
        OSQP's status name, or "not-run".
    qp_iterations : int
    times : PhaseTimes
    torque_offset : ndarray (nu,) or None
        Offset-free tracking only (`robotmpc.control.offset_free`): the
        estimated torque offset ``d`` [N m] this cycle fed forward, i.e. the
        model's belief that the joints feel ``u + d`` when ``u`` is applied;
        ``du`` then already contains ``-d``. None without offset-free.
    u : ndarray (nu,) or None
        The total torque the command implies, ``clip(U_N,k + du, -u_max,
        u_max)`` [N m] (finite, inside the limits), when ``u_nominal`` was
        given; what the actuator applies.
    gains_path : str
        How the LQ gain and cost-to-go were obtained (`GAINS_PATHS`):
        ``"warm"``, Newton steps from the previous cycle's P, each gain
        certified to stabilise the model; ``"cold"``, the doubling solve
        from scratch (the first cycle, after a reset, or a warm start
        refused); ``"kept"``, no time for this cycle's (``deadline_clock``):
        the last good cycle's gain; ``"none"``, no gain: a controller that
        solves no Riccati equation (the do-mpc peer), or no time for one
        before any good cycle.
    newton_steps : int
        The Newton steps of a warm gain (1 to ``NEWTON_STEPS``), else 0.
    deadline_phase : str
        With status DEADLINE_FALLBACK, the phase (one of `PHASES` but
        ``"model"``) the deadline did not pay for; else ``""``.
    """

    du: np.ndarray
    alpha: float
    beta: float
    status: ControlStatus
    cost: float
    max_violation: float
    solver_status: str
    qp_iterations: int
    times: PhaseTimes
    torque_offset: np.ndarray | None = None
    u: np.ndarray | None = None
    gains_path: str = "none"
    newton_steps: int = 0
    deadline_phase: str = ""


@dataclass(frozen=True)
class Gains:
    """The feedback gains of a controller's last successful cycle
    (`robotmpc.control.base.Controller.gains`).

    Parameters
    ----------
    K_lq : ndarray (nu, nx)
        The LQ gain of that cycle's model, ``du = -K_LQ dx`` [N m per state
        unit], from the discrete Riccati equation with Q and R.
    K_ml : ndarray (nu, nx) or None
        The mean-level gain (Q and ``R * ml_factor``), or None when that
        cycle did not solve it: LQ and the MPC peer never do, LM and LMT only
        when the LQ plan broke a horizon constraint.
    """

    K_lq: np.ndarray
    K_ml: np.ndarray | None


@dataclass(frozen=True)
class Prediction:
    """The plan of a controller's last successful cycle
    (`robotmpc.control.base.Controller.prediction`), in deviations from the
    nominal trajectory (the totals are ``U_N,k+i + du[i]``,
    ``x_N,k+i + dx[i]``).

    Parameters
    ----------
    du : ndarray (N, nu)
        Predicted input deviations ``du_0 .. du_N-1`` [N m], N =
        ``config.horizon``; ``du[0]`` is that cycle's ``result.du`` (to
        rounding). LQ, LM, LMT: the two-mode prediction ``du_i = -K_LQ
        Phi_LQ^i w - K_ML Phi_ML^i z`` with ``Phi = A - B K`` of that cycle's
        model. The MPC peer: its QP's solution (before the first input's
        clipping to the limits).
    dx : ndarray (N + 1, nx)
        Predicted state deviations ``dx_0 = dx .. dx_N`` [rad, rad/s]:
        ``Phi_LQ^i w + Phi_ML^i z``.
    w, z : ndarray (nx,) or None
        The split ``dx = w + z`` the cycle chose (README, "Controllers"): LQ
        and a feasible LQ plan ``w = dx, z = 0``; LM ``w = (1 - alpha) dx``;
        LMT ``w = (1 - alpha - beta) dx + alpha t`` with the tail ``t``.
        None for the MPC peer.
    """

    du: np.ndarray
    dx: np.ndarray
    w: np.ndarray | None = None
    z: np.ndarray | None = None


_new = object.__new__


def fast_result(
    du,
    alpha,
    beta,
    status,
    cost,
    max_violation,
    solver_status,
    qp_iterations,
    times: PhaseTimes,
    u=None,
    gains_path="none",
    newton_steps=0,
    deadline_phase="",
) -> ControlResult:
    """A `ControlResult` equal to ``ControlResult(du, ..., times)``, made
    without the frozen dataclass's per-field ``object.__setattr__``: the C
    backend's cycle returns one every call, and the dataclass constructor
    alone was 1.3 us of a 15 us cycle (`benchmarks/call_overhead.py`). The
    object is the same class, as frozen and as comparable."""
    r = _new(ControlResult)
    r.__dict__.update(
        du=du,
        alpha=alpha,
        beta=beta,
        status=status,
        cost=cost,
        max_violation=max_violation,
        solver_status=solver_status,
        qp_iterations=qp_iterations,
        times=times,
        torque_offset=None,
        u=u,
        gains_path=gains_path,
        newton_steps=newton_steps,
        deadline_phase=deadline_phase,
    )
    return r


def fast_times(model: int, gains: int, cost_matrix: int, constraints: int, qp: int) -> PhaseTimes:
    """``PhaseTimes(model, gains, cost_matrix, constraints, qp)``, made the
    same way as `fast_result`."""
    t = _new(PhaseTimes)
    t.__dict__.update(model=model, gains=gains, cost_matrix=cost_matrix, constraints=constraints, qp=qp)
    return t
