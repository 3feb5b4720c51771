"""Planned (nominal) trajectories and their inverse-dynamics torques.

The paper does not give its trajectory; the reading notes ask for a smooth one
that moves both links and keeps the nominal torques inside the limits with a
margin. `QuinticTrajectory` is the classical rest-to-rest quintic (zero
velocity and acceleration at both ends) per joint, held at the end pose
afterwards. `nominal` samples it on the controller grid and computes
``U_N`` by Newton-Euler through the compiled arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model import contract
from ..native.arm import Arm


@dataclass(frozen=True)
class QuinticTrajectory:
    """Rest-to-rest quintic from ``q_start`` (at ``t_start``) to ``q_end``
    (at ``t_start + duration``), holding still before and after.

    Parameters
    ----------
    q_start, q_end : tuple of n floats
        Joint positions [rad; m for a prismatic joint], one per joint of the
        arm (the paper's: q1 from the horizontal, q2 relative to link 1).
    t_start, duration : float
        Start time and length of the motion [s].
    """

    q_start: tuple[float, float]
    q_end: tuple[float, float]
    t_start: float = 0.0
    duration: float = 5.0

    def __post_init__(self):
        for name in ("q_start", "q_end"):
            q = contract.real_array(f"trajectory.{name}", getattr(self, name), None, contract.ANGLE_BOUND)
            if q.ndim != 1 or q.size < 1:
                raise contract.InputError(f"trajectory.{name}", f"must be one position per joint, got shape {q.shape}")
            object.__setattr__(self, name, tuple(q.tolist()))
        if len(self.q_start) != len(self.q_end):
            raise contract.InputError(
                "trajectory.q_end", f"has {len(self.q_end)} joints, q_start {len(self.q_start)}: they must match"
            )
        T = contract.real_number("trajectory.duration", self.duration, high=1e4)
        if T <= 0:
            raise contract.InputError("trajectory.duration", f"must be positive [s], got {self.duration!r}", bound=0.0)
        object.__setattr__(self, "duration", T)
        object.__setattr__(self, "t_start", contract.real_number("trajectory.t_start", self.t_start, low=0.0, high=1e4))
        # The quintic's peak rate and acceleration (15/8 and 10/sqrt(3) times |dq| / T, |dq| / T^2) must be
        # states and accelerations of the input contract, or every cycle along it would be refused.
        dq = max(abs(a - b) for a, b in zip(self.q_end, self.q_start))
        if 1.875 * dq / T > contract.RATE_BOUND or 10.0 / math.sqrt(3.0) * dq / T**2 > contract.ACCEL_BOUND:
            raise contract.InputError(
                "trajectory.duration",
                f"is too short for the motion: its peak rate "
                f"{1.875 * dq / T:.4g} rad/s must stay within {contract.RATE_BOUND:g} rad/s "
                f"and its peak acceleration {10.0 / math.sqrt(3.0) * dq / T**2:.4g} within "
                f"{contract.ACCEL_BOUND:g} rad/s^2 (robotmpc.model.contract)",
            )

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Angles, rates and accelerations at times ``t``.

        Parameters
        ----------
        t : array_like (K,)
            Times [s].

        Returns
        -------
        q, dq, ddq : ndarray (K, n)
            [rad], [rad/s], [rad/s^2].
        """
        t = np.asarray(t, dtype=float)
        s = np.clip((t - self.t_start) / self.duration, 0.0, 1.0)[:, None]
        inside = ((t > self.t_start) & (t < self.t_start + self.duration))[:, None]
        q0 = np.array(self.q_start)
        dq_total = np.array(self.q_end) - q0
        T = self.duration
        # s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its derivatives.
        pos = 10 * s**3 - 15 * s**4 + 6 * s**5
        vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        acc = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        return q0 + dq_total * pos, dq_total * vel * inside, dq_total * acc * inside

    def to_dict(self) -> dict:
        return {
            "kind": "quintic",
            "q_start": list(self.q_start),
            "q_end": list(self.q_end),
            "t_start": self.t_start,
            "duration": self.duration,
        }


@dataclass(frozen=True)
class Nominal:
    """The nominal trajectory on the controller grid.

    ``nominal(arm, trajectory, K)`` makes it; the controller's window at
    period k is ``u[k : k + N]`` and ``x[k + 1 : k + 1 + N]``.

    Parameters
    ----------
    t : ndarray (K,)
        Times k T [s].
    x : ndarray (K, 2 n)
        Nominal states [q1, dq1, ..., qn, dqn].
    u : ndarray (K, n)
        Nominal torques U_N (Newton-Euler inverse dynamics) [N m].
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray


def nominal(arm: Arm, trajectory: QuinticTrajectory, steps: int) -> Nominal:
    """Sample ``trajectory`` at ``k T`` for ``k < steps`` and compute U_N.

    ``U_N,k`` is the inverse dynamics at the planned (q, dq, ddq) of instant
    k: the torque that realises the plan's acceleration there (paper eq. 5's
    direct contribution).

    Parameters
    ----------
    arm : Arm
        The compiled arm (its ``dt`` and inverse dynamics).
    trajectory : QuinticTrajectory
        One position per joint of ``arm``.
    steps : int
        Samples K. A loop of K periods with horizon N needs K + N + 1 (the
        window of the last period, and its ``x_nominal`` one step further):
        `robotmpc.sim.simulation.simulate` samples that many.

    Returns
    -------
    Nominal
        ``t`` (K,) [s], ``x`` (K, 2 n) [rad, rad/s], ``u`` (K, n) [N m].
        Past the trajectory's end (``t_start + duration``) the samples hold
        its end pose: ``q_end`` at rest, the torques holding it against
        gravity; that is how a controller's window is extended past the end
        of a plan (repeat the last row).
    """
    n = len(trajectory.q_start)
    arm_nq = getattr(arm, "nq", None)  # an arm of the user's own may not say
    if arm_nq is not None and n != arm_nq:
        raise contract.InputError("trajectory.q_start", f"has {n} joints, the arm {arm_nq}")
    t = np.arange(steps) * arm.dt
    q, dq, ddq = trajectory.sample(t)
    x = np.empty((steps, 2 * n))
    x[:, 0::2], x[:, 1::2] = q, dq
    u = np.empty((steps, n))
    for k in range(steps):
        arm.inverse_dynamics(q[k], dq[k], ddq[k], out=u[k])
    return Nominal(t, x, u)
