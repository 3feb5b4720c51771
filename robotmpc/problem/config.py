"""Controller configuration: frozen, validated, JSON-ready (`ControllerConfig`).

The defaults are the paper's: Q and R of eq. 20, input limits of eq. 19.
The policy enums and OSQP's settings it holds are `robotmpc.problem.settings`.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np

from ..model.contract import (
    ML_FACTOR_MAX,
    Q_OVER_R_MAX,
    R_CONDITION_MAX,
    TORQUE_BOUND,
    WEIGHT_MAX,
    WEIGHT_MIN,
    InputError,
    real_array,
    real_number,
    state_bound,
)
from .settings import InfeasibilityPolicy, OSQPSettings, RolloutScope, positive

# A sanity bound: 10 s of prediction at T = 10 ms. Nothing is generated per
# horizon, so this is not a build limit.
MAX_HORIZON = 1000
# The offset-free observer's default gain (see `robotmpc.control.offset_free`):
# the estimation error's pole is 1 - gain per period.
DEFAULT_OBSERVER_GAIN = 0.07
# The smallest deadline: the reserve for the non-QP work (100 us) plus room for one short solve.
DEADLINE_MIN_US = 150.0
# `ControllerConfig.for_robot`'s weights per joint: Q = diag(position, rate) per joint, R = input I.
# The paper's eq. 20 weighs its two joints (1500, 20) and (500, 5) with R = 0.1 I.
DEFAULT_POSITION_WEIGHT = 1000.0
DEFAULT_RATE_WEIGHT = 10.0
DEFAULT_INPUT_WEIGHT = 0.1


def _matrix(name: str, value, shape, bound=None) -> np.ndarray:
    arr = np.array(real_array(name, value, shape, bound))  # a copy: the config owns it
    arr.setflags(write=False)
    return arr


def _weights(Q: np.ndarray, R: np.ndarray) -> None:
    """The contract's conditioning of Q and R (robotmpc.model.contract)."""
    scale = lambda M: max(1.0, float(np.abs(M).max()))  # noqa: E731
    if not np.allclose(Q, Q.T, rtol=0, atol=1e-12 * scale(Q)):
        raise InputError("Q", "must be symmetric")
    q = np.linalg.eigvalsh(Q)
    if q.min() < -1e-12 * scale(Q):
        raise InputError("Q", f"must be positive semidefinite (smallest eigenvalue {q.min():.3g})")
    if q.max() > WEIGHT_MAX:
        raise InputError(
            "Q",
            f"is outside its bound: largest eigenvalue {q.max():.3g} > {WEIGHT_MAX:g} (robotmpc.model.contract)",
            bound=WEIGHT_MAX,
        )
    if not np.allclose(R, R.T, rtol=0, atol=1e-12 * scale(R)):
        raise InputError("R", "must be symmetric")
    r = np.linalg.eigvalsh(R)
    if r.min() <= 0:
        raise InputError("R", f"must be positive definite (smallest eigenvalue {r.min():.3g})")
    if r.min() < WEIGHT_MIN or r.max() > WEIGHT_MAX:
        raise InputError(
            "R",
            f"is outside its bound: eigenvalues {r.min():.3g} .. {r.max():.3g}, allowed "
            f"{WEIGHT_MIN:g} .. {WEIGHT_MAX:g} (robotmpc.model.contract)",
            bound=WEIGHT_MIN if r.min() < WEIGHT_MIN else WEIGHT_MAX,
        )
    if r.max() / r.min() > R_CONDITION_MAX:
        raise InputError(
            "R",
            f"is too ill-conditioned: condition number {r.max() / r.min():.3g} > "
            f"{R_CONDITION_MAX:g} (robotmpc.model.contract)",
            bound=R_CONDITION_MAX,
        )
    if q.max() / r.min() > Q_OVER_R_MAX:
        raise InputError(
            "Q",
            f"is too heavy for R: largest eigenvalue of Q over smallest of R {q.max() / r.min():.3g}"
            f" > {Q_OVER_R_MAX:g} (robotmpc.model.contract)",
            bound=Q_OVER_R_MAX,
        )


def _with_inf(name: str, value, nq: int) -> np.ndarray:
    """A state bound vector: real numbers, +-inf allowed (an unbounded entry), finite ones inside the contract."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        real_array(name, value, (2 * nq,))  # raises, naming the kind
    arr = arr.astype(float)
    finite = np.where(np.isinf(arr), 0.0, arr)
    real_array(name, finite, (2 * nq,), state_bound(nq))  # shape, NaN and the finite entries' bounds
    return arr


def _default_q():
    return np.diag([1500.0, 20.0, 500.0, 5.0])


def _default_r():
    return np.diag([0.1, 0.1])


@dataclass(frozen=True)
class ControllerConfig:
    """Weights, limits and solver settings shared by LQ, LM and LMT.

    Every field is checked against the input contract (`robotmpc.model.contract`);
    a bad one raises `robotmpc.model.contract.InputError` (a ValueError) naming it.

    The sizes follow ``u_max``: an arm of n joints has n torque limits, a
    state of ``nx = 2 n`` entries ``[q1, dq1, ..., qn, dqn]``, Q (nx, nx) and
    R (n, n). The defaults are the paper arm's (n = 2); `for_robot` gives a
    configuration for any arm, its torque limits from the URDF.

    Parameters
    ----------
    Q : array_like (nx, nx)
        State weight, symmetric positive semidefinite (eq. 20:
        diag(1500, 20, 500, 5)), largest eigenvalue <= 1e8 and <= 1e12
        times R's smallest.
    R : array_like (nu, nu)
        Input weight, symmetric positive definite (eq. 20: 0.1 I),
        eigenvalues in [1e-6, 1e8], condition number <= 1e8.
    u_max : array_like (nu,)
        Torque limits ``|u_i| <= u_max_i`` on the total torque [N m] (eq. 19:
        90, 15), positive and <= 1e4.
    horizon : int
        Number N of predicted steps on which the constraints are imposed,
        1 <= N <= 1000.
    ml_factor : float
        The mean-level problem uses R * ml_factor ("much more strong weights
        in R than in Q"), 1 <= ml_factor <= 1e6. Default 1000.
    x_min, x_max : array_like (nx,) or None
        Optional state bounds (eq. 8) on the total state, off by default;
        entries may be +-inf, finite ones within the input contract's state
        bounds (``|q| <= 3 pi`` rad, ``|dq| <= 50`` rad/s).
    policy : InfeasibilityPolicy
        What to do when the horizon constraints admit no (alpha, beta).
    rollout_scope : RolloutScope
        With the ROLLOUT policy, which cycles it ranks: ``"infeasible"``
        (default) or every ``"constrained"`` one. Another scope than the
        default needs ``policy = "rollout"``.
    soft_penalty : float
        Cost per unit of slack for the SOFT policy (positive, <= 1e12).
    riccati_tol : float
        Largest accepted relative residual (positive, <= 1e-2) of the generated Riccati and Stein
        solutions before the cycle falls back to scipy (their convergence
        indicator is checked too). On the arm's models converged doubling
        leaves ~1e-15; cheap-control problems (large B / R) lose digits to the
        conditioning of I + G H and leave up to ~1e-9.
    osqp : OSQPSettings
    offset_free : bool
        Add integral action: wrap the controller in
        `robotmpc.control.offset_free.OffsetFree`, which estimates a
        constant torque offset and feeds it forward (`make_controller` does
        the wrapping). Off by default: the paper's controllers as published.
    deadline_us : float
        The cycle's time budget [us] (default 1000, a 1 kHz loop's period;
        at least 150): every QP solve of LM and LMT is capped at the ADMM
        iterations the rest of the budget pays for (100 us are reserved for
        the rest of the cycle; the cost model is
        `robotmpc.problem.qp.iteration_ns`; see also
        ``deadline_clock``). A cycle whose QP it cut returns
        the best checked command at hand with status ``deadline-fallback``.
        Deterministic: the caps count iterations, so both backends and any
        machine cut at the same iteration. The MPC peer's solves are not
        capped.
    deadline_clock : bool
        The cycle's own clock also pays for every phase (for a real-time
        deployment; the results then depend on the machine's timing): LQ,
        LM and LMT start no phase (the LQ gain, the LQ plan's check, the ML
        gain, the cost matrix, the rows) that would end past ``deadline_us``
        at the cost it took when it last ran, cap the QP's iterations at what
        the deadline leaves when it starts, and start no QP solve once the
        clock has passed it; the cycle hands back the fallback for where it stands
        (`robotmpc.control.deadline`), status ``deadline-fallback`` with
        ``deadline_phase`` naming the phase. Off by default, so simulations
        and their recorded results reproduce.
    observer_gain : float
        Gain of the offset estimate's update, in (0, 1]: its error decays as
        (1 - gain)^k, a time constant of about T / gain (default 0.07: 0.14 s
        at T = 10 ms; why 0.07: `robotmpc.control.offset_free`). Used
        only with ``offset_free``.
    """

    Q: np.ndarray = field(default_factory=_default_q)
    R: np.ndarray = field(default_factory=_default_r)
    u_max: np.ndarray = field(default_factory=lambda: np.array([90.0, 15.0]))
    horizon: int = 50
    ml_factor: float = 1000.0
    x_min: np.ndarray | None = None
    x_max: np.ndarray | None = None
    policy: InfeasibilityPolicy = InfeasibilityPolicy.SATURATE
    rollout_scope: RolloutScope = RolloutScope.INFEASIBLE
    soft_penalty: float = 1e5
    riccati_tol: float = 1e-8
    osqp: OSQPSettings = field(default_factory=OSQPSettings)
    offset_free: bool = False
    observer_gain: float = DEFAULT_OBSERVER_GAIN
    deadline_us: float = 1000.0
    deadline_clock: bool = False

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen)
        # The sizes: R weighs one torque per joint; Q the 2 n states; u_max one limit per joint.
        R = _matrix("R", self.R, None)
        if R.ndim != 2 or R.shape[0] != R.shape[1] or R.size < 1:
            raise InputError("R", f"must be a square matrix, one row per joint, got shape {R.shape}")
        nu = R.shape[0]
        hint = " (ControllerConfig.for_robot sizes Q, R and u_max for an arm)"
        try:
            Q = _matrix("Q", self.Q, (2 * nu, 2 * nu))
        except InputError as exc:
            raise InputError("Q", f"{str(exc)[2:]}, for R's {nu} joints{hint}") from None
        u_max = _matrix("u_max", self.u_max, None, TORQUE_BOUND)
        if u_max.shape != (nu,):
            raise InputError(
                "u_max", f"must have shape ({nu},), one limit per joint of Q and R, got {u_max.shape}{hint}"
            )
        if np.any(u_max <= 0):
            raise InputError("u_max", f"must be positive, got {u_max.tolist()}", bound=0.0)
        set_("Q", Q)
        set_("R", R)
        set_("u_max", u_max)
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, numbers.Integral):
            raise InputError("horizon", f"must be an integer, got {self.horizon!r}")
        if not 1 <= self.horizon <= MAX_HORIZON:
            raise InputError("horizon", f"must be in [1, {MAX_HORIZON}], got {self.horizon}", bound=float(MAX_HORIZON))
        set_("horizon", int(self.horizon))
        ml = real_number("ml_factor", self.ml_factor, high=ML_FACTOR_MAX)
        if ml < 1.0:
            raise InputError(
                "ml_factor", f"must be >= 1 (ML weighs R more than LQ does), got {self.ml_factor!r}", bound=1.0
            )
        set_("ml_factor", ml)
        _weights(Q, R)
        set_("soft_penalty", positive("soft_penalty", self.soft_penalty, high=1e12))
        set_("riccati_tol", positive("riccati_tol", self.riccati_tol, high=1e-2))
        if (self.x_min is None) != (self.x_max is None):
            raise InputError("x_min", "and x_max must be given together (use +-inf for unbounded entries)")
        if self.x_min is not None:
            lo, hi = (_with_inf(name, v, nu) for name, v in (("x_min", self.x_min), ("x_max", self.x_max)))
            if np.any(lo >= hi):
                raise InputError("x_min", "must be below x_max in every entry")
            lo.setflags(write=False)
            hi.setflags(write=False)
            set_("x_min", lo)
            set_("x_max", hi)
        try:
            set_("policy", InfeasibilityPolicy(self.policy))
        except ValueError:
            raise InputError(
                "policy", f"must be one of {[p.value for p in InfeasibilityPolicy]}, got {self.policy!r}"
            ) from None
        try:
            set_("rollout_scope", RolloutScope(self.rollout_scope))
        except ValueError:
            raise InputError(
                "rollout_scope",
                f"must be one of {[p.value for p in RolloutScope]}, got {self.rollout_scope!r}",
            ) from None
        if self.rollout_scope is not RolloutScope.INFEASIBLE and self.policy is not InfeasibilityPolicy.ROLLOUT:
            raise InputError(
                "rollout_scope",
                f"{self.rollout_scope.value!r} applies to the rollout policy only, got policy {self.policy.value!r}",
            )
        if not isinstance(self.osqp, OSQPSettings):
            raise InputError("osqp", f"must be an OSQPSettings, got {type(self.osqp).__name__}")
        if not isinstance(self.offset_free, (bool, np.bool_)):
            raise InputError("offset_free", f"must be a bool, got {self.offset_free!r}")
        set_("offset_free", bool(self.offset_free))
        g = real_number("observer_gain", self.observer_gain, high=1.0)
        if not g > 0.0:
            raise InputError(
                "observer_gain",
                f"must be in (0, 1] (the estimate's error decays as (1 - gain)^k per "
                f"period), got {self.observer_gain!r}",
                bound=0.0,
            )
        set_("observer_gain", g)
        set_("deadline_us", real_number("deadline_us", self.deadline_us, low=DEADLINE_MIN_US, high=1e7))
        if not isinstance(self.deadline_clock, (bool, np.bool_)):
            raise InputError("deadline_clock", f"must be a bool, got {self.deadline_clock!r}")
        set_("deadline_clock", bool(self.deadline_clock))

    @property
    def has_state_bounds(self) -> bool:
        return self.x_min is not None

    @property
    def nu(self) -> int:
        """Number of inputs (joints), ``len(u_max)``."""
        return int(self.u_max.size)

    @property
    def nx(self) -> int:
        """State size, ``2 * nu``."""
        return 2 * int(self.u_max.size)

    @classmethod
    def for_robot(
        cls,
        robot,
        position_weight: float = DEFAULT_POSITION_WEIGHT,
        rate_weight: float = DEFAULT_RATE_WEIGHT,
        input_weight: float = DEFAULT_INPUT_WEIGHT,
        **fields,
    ) -> ControllerConfig:
        """A configuration sized for ``robot``: its torque limits and per-joint weights.

        Parameters
        ----------
        robot : Robot or Arm
            Anything with ``effort_limits`` (a `robotmpc.model.robot.Robot`) or
            a ``robot`` attribute holding one (a compiled `robotmpc.Arm`).
        position_weight, rate_weight : float
            Q's diagonal per joint: ``diag(position_weight, rate_weight, ...)``.
        input_weight : float
            R's diagonal.
        **fields
            Any other field of `ControllerConfig` (Q, R or u_max given here
            replace the derived ones).

        Returns
        -------
        ControllerConfig
        """
        robot = getattr(robot, "robot", None) or robot
        limits = np.asarray(robot.effort_limits, dtype=float)
        n = limits.size
        fields.setdefault("u_max", limits)
        fields.setdefault("Q", np.diag(np.tile([float(position_weight), float(rate_weight)], n)))
        fields.setdefault("R", float(input_weight) * np.eye(n))
        return cls(**fields)

    def to_dict(self) -> dict:
        """JSON-ready description (for run files)."""
        return {
            "Q": self.Q.tolist(),
            "R": self.R.tolist(),
            "u_max": self.u_max.tolist(),
            "horizon": self.horizon,
            "ml_factor": self.ml_factor,
            "x_min": None if self.x_min is None else self.x_min.tolist(),
            "x_max": None if self.x_max is None else self.x_max.tolist(),
            "policy": self.policy.value,
            "rollout_scope": self.rollout_scope.value,
            "soft_penalty": self.soft_penalty,
            "offset_free": self.offset_free,
            "observer_gain": self.observer_gain,
            "deadline_us": self.deadline_us,
            "deadline_clock": self.deadline_clock,
        }
