"""The measurement supervisor: what the loop does when a measurement cannot be believed.

Real arm interfaces (a joint-state watchdog in ros2_control, libfranka's
communication-constraint checks) do not pass a glitched sample on to the
controller; neither does the closed loop here. Each period, before the
controller sees ``x_meas``, `MeasurementSupervisor.check` calls it a *fault*
when it

- is not finite,
- lies outside the input contract's state bounds (`robotmpc.model.contract`:
  |q| <= 3 pi rad, |dq| <= 50 rad/s), or
- jumps away from the model's one-period prediction by more than
  ``jump_bound`` in any entry (default 0.25 rad on an angle, which would
  need 25 rad/s of unmodelled rate over the period, and 20 rad/s on a rate,
  2000 rad/s^2 of unmodelled acceleration: a few hundred N m on this arm).
  The prediction is ``arm.step`` from the last believed state under the
  torque that was applied.

On a fault the controller is not called: the loop holds the **nominal
torque** ``U_N,k`` (du = 0: the plan's inverse-dynamics torque, clipped to
the limits), the safe command that needs no measurement, and the
supervisor coasts on its prediction. After ``max_consecutive`` faults in a
row (default 5, 50 ms at T = 10 ms) the run is stopped, verdict
``diverged``, with the reason in the summary: a sensor that stays wrong that
long leaves the arm uncontrolled, and a real interface would stop too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model import contract
from ..model.contract import real_array, real_number

DEFAULT_JUMP_BOUND = (0.25, 20.0, 0.25, 20.0)


@dataclass(frozen=True)
class SupervisorConfig:
    """Parameters of `MeasurementSupervisor` (see the module docstring).

    Parameters
    ----------
    jump_bound : sequence of floats
        Largest believed jump of a measurement from the model's prediction,
        per state entry [rad, rad/s, ...]: 2 n entries for an arm of n joints,
        or a pair (angle, rate) used for every joint. The default, (0.25, 20)
        per joint, is written for the paper's two joints.
    max_consecutive : int
        Faults in a row after which the run is stopped (>= 1).
    joint_limits : bool
        Also call a measurement a fault when a joint is outside its URDF
        position limits or faster than its velocity limit (a robot read from
        a URDF; the paper arm has no limits). Off by default: on, the run
        stops as a real arm's interface does on a limit violation (libfranka's
        reflexes), which then decides the run rather than the controller.
    """

    jump_bound: tuple = field(default=DEFAULT_JUMP_BOUND)
    max_consecutive: int = 5
    joint_limits: bool = False

    def __post_init__(self):
        jb = np.asarray(self.jump_bound)
        n = jb.size if jb.ndim == 1 and jb.size % 2 == 0 and jb.size >= 2 else 4
        jb = real_array("supervisor.jump_bound", self.jump_bound, (n,), contract.deviation_bound(n // 2))
        if np.any(jb <= 0):
            raise contract.InputError("supervisor.jump_bound", f"must be positive, got {jb.tolist()}", bound=0.0)
        object.__setattr__(self, "jump_bound", tuple(jb.tolist()))
        object.__setattr__(
            self,
            "max_consecutive",
            real_number("supervisor.max_consecutive", self.max_consecutive, low=1, high=1000, integer=True),
        )
        if not isinstance(self.joint_limits, bool):
            raise contract.InputError("supervisor.joint_limits", f"must be true or false, got {self.joint_limits!r}")

    def to_dict(self) -> dict:
        return {
            "jump_bound": list(self.jump_bound),
            "max_consecutive": self.max_consecutive,
            **({"joint_limits": True} if self.joint_limits else {}),
            "safe_command": "the nominal torque U_N,k (du = 0), clipped",
        }


class MeasurementSupervisor:
    """Believes or rejects each measurement of a run (see the module docstring).

    Parameters
    ----------
    arm : Arm
        The controller's model, for the one-period prediction.
    config : SupervisorConfig, optional
    """

    def __init__(self, arm, config: SupervisorConfig | None = None):
        self.arm = arm
        self.config = config if config is not None else SupervisorConfig()
        nx = getattr(arm, "nx", 4)
        jump = np.array(self.config.jump_bound)
        if jump.size != nx:
            pair = jump[:2]
            if not (jump.size == 2 or np.array_equal(jump, np.tile(pair, jump.size // 2))):
                raise contract.InputError(
                    "supervisor.jump_bound", f"has {jump.size} entries; the arm's state has {nx} (or give a pair)"
                )
            jump = np.tile(pair, nx // 2)
        self._jump = jump
        self._bound = contract.state_bound(nx // 2)
        self._limits = None
        robot = getattr(arm, "robot", None)
        if self.config.joint_limits:
            if robot is None:
                raise contract.InputError("supervisor.joint_limits", "needs a robot read from a URDF (its limits)")
            lower, upper = robot.position_limits
            self._limits = (lower, upper, robot.velocity_limits, robot.joint_names)
        self.reset(None)

    def reset(self, x0) -> None:
        """Start of a run: ``x0`` (nx,) is the believed initial state."""
        self._believed = None if x0 is None else np.array(x0, dtype=float)
        self.consecutive = 0
        self.faults = 0

    def check(self, x_meas: np.ndarray) -> str | None:
        """None if ``x_meas`` is believed, else why it is a fault (one line)."""
        if not np.isfinite(x_meas).all():
            return "the measurement is not finite"
        over = np.abs(x_meas) > self._bound
        if over.any():
            i = int(np.flatnonzero(over)[0])
            return f"the measurement is outside the state bounds (|x[{i}]| = {abs(x_meas[i]):.6g} > {self._bound[i]:g})"
        if self._believed is not None:
            jump = np.abs(x_meas - self._believed) > self._jump
            if jump.any():
                i = int(np.flatnonzero(jump)[0])
                return (
                    f"the measurement jumps from the model's prediction (|x[{i}] - predicted| = "
                    f"{abs(x_meas[i] - self._believed[i]):.6g} > {self._jump[i]:g})"
                )
        if self._limits is not None:
            lower, upper, rate, names = self._limits
            q, dq = x_meas[0::2], x_meas[1::2]
            out = (q < lower) | (q > upper)
            if out.any():
                j = int(np.flatnonzero(out)[0])
                return f"{names[j]} is outside its position limits ({q[j]:.6g} not in [{lower[j]:g}, {upper[j]:g}])"
            fast = np.abs(dq) > rate
            if fast.any():
                j = int(np.flatnonzero(fast)[0])
                return f"{names[j]} is faster than its velocity limit (|{dq[j]:.6g}| > {rate[j]:g})"
        return None

    def accept(self, x_meas: np.ndarray) -> None:
        """The measurement was believed and used."""
        self._believed = x_meas
        self.consecutive = 0

    def reject(self) -> bool:
        """Count a fault; True when the run must stop (``max_consecutive`` in a row)."""
        self.faults += 1
        self.consecutive += 1
        return self.consecutive >= self.config.max_consecutive

    def advance(self, u_applied: np.ndarray) -> None:
        """The period ended with ``u_applied`` on the joints: predict the next state."""
        if self._believed is None:
            return
        try:
            self._believed = self.arm.step(self._believed, u_applied)
        except (ValueError, FloatingPointError):
            self._believed = None  # the prediction left the model's range: jumps are not judged until a new belief
