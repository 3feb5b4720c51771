"""The controllers' policy choices and OSQP's settings: small validated values a configuration holds.

`InfeasibilityPolicy` (what a controller does when no (alpha, beta) meets
the horizon constraints), `RolloutScope` (which cycles the rollout policy
ranks) and `OSQPSettings` (the (alpha, beta) QP's solver settings and the
checks' tolerances), with `positive`, the check of a positive setting.
`robotmpc.problem.config.ControllerConfig` is built from them.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from ..model.contract import InputError, real_number


class InfeasibilityPolicy(str, enum.Enum):
    """What a controller does when no (alpha, beta) meets the horizon constraints.

    SATURATE
        The paper's behaviour: apply the least-bad pure candidate (the simplex
        vertex with the smallest worst-case predicted violation, ties to the
        cheaper) and let the actuator clip. Used for the reproduction.
    SOFT
        Exact-penalty relaxation: one slack ``s >= 0`` shared by every
        constraint row, ``lo - s <= row <= hi + s``, cost ``+ penalty * s``;
        still one small QP (three variables), always feasible, and equal to
        the hard solution whenever that exists and the penalty is large
        enough.
    ROLLOUT
        Ranked by what the clipped command would do: over the vertices and a
        0.1 grid of the simplex, the point whose predicted input plan,
        clipped to the limits and rolled out on the cycle's linear model for
        the horizon, costs least, the terminal cost ``x_N' P_LQ x_N``
        included (`robotmpc.control.rollout`); both backends. The deadline
        pays for it per candidate. Where it applies is
        ``ControllerConfig.rollout_scope``.
    """

    SATURATE = "saturate"
    SOFT = "soft"
    ROLLOUT = "rollout"


class RolloutScope(str, enum.Enum):
    """Which cycles the ROLLOUT policy ranks (`ControllerConfig.rollout_scope`).

    INFEASIBLE
        Only those where no (alpha, beta) meets the horizon rows (the other
        constrained cycles solve the QP, as with every policy).
    CONSTRAINED
        Every cycle whose LQ plan breaks a horizon row: no QP is solved, and
        the ranked point is applied even where a feasible one exists (status
        ``rollout-ranked``). The limits are then not met in prediction and
        the interpolation's cost-decrease argument does not hold; what it buys
        is measured in the docs ("Torque disturbances and the rollout policy").
    """

    INFEASIBLE = "infeasible"
    CONSTRAINED = "constrained"


def positive(name: str, value, integer: bool = False, high: float | None = None):
    v = real_number(name, value, high=high, integer=integer)
    if v <= 0:
        raise InputError(name, f"must be positive, got {value!r}", bound=0.0)
    return v


@dataclass(frozen=True)
class OSQPSettings:
    """OSQP settings for the (alpha, beta) QP. ADMM alone reaches ~eps; the
    ``polish`` step then solves the identified active set exactly, so the
    constraints hold to ~1e-9, which the post-solve checks rely on. On the
    paper scenarios' QPs, eps = 1e-5 with polishing matches an exact solver
    to 1e-15 in the objective in about half the iterations of eps = 1e-7.

    Parameters
    ----------
    eps_abs, eps_rel : float
        OSQP's absolute and relative tolerances.
    max_iter : int
        OSQP's iteration cap (the deadline may cap lower).
    polish : bool
        OSQP's solution polishing.
    simplex_tol : float
        How far outside the simplex a returned point may be before it is a failure.
    constraint_tol : float
        Accepted violation of a horizon row [N m; rad, rad/s for state rows].
    """

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 20000
    polish: bool = True
    # Tolerances of robotmpc's own checks on the returned solution.
    simplex_tol: float = 1e-6  # how far outside the simplex before it is a failure
    constraint_tol: float = 1e-6  # N m (rad, rad/s for state rows) of accepted violation

    def __post_init__(self):
        for name in ("eps_abs", "eps_rel", "simplex_tol", "constraint_tol"):
            object.__setattr__(self, name, positive(f"osqp.{name}", getattr(self, name)))
        object.__setattr__(self, "max_iter", positive("osqp.max_iter", self.max_iter, integer=True))
        if not isinstance(self.polish, bool):
            raise InputError("osqp.polish", f"must be a bool, got {self.polish!r}")
