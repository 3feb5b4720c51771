"""Disturbances of the closed loop: where they enter and when.

A disturbance acts during the window ``t_on <= k T < t_off`` (controller
steps ``k``), with one of three channels:

``state``
    Additive on the plant's state once per control period, after the plant
    step: ``x_{k+1} = F_plant(x_k, u_k) + d`` with ``d`` (4,) in
    [rad, rad/s, rad, rad/s]. The paper's "additive step perturbation on the
    state of each link with the same amplitude". With ``d = [0, a, 0, a]`` it
    is a velocity kick of ``a`` rad/s per period on both joints, i.e. a
    constant joint acceleration ``a / T`` for the length of the window.
``torque``
    Additive on the torque reaching the joints, after the actuator's
    clipping (an external torque the controller cannot saturate away):
    ``u_plant = clip(u) + d`` with ``d`` (2,) [N m].
``measurement``
    Additive on what the controller sees: ``x_meas = x + d`` with ``d``
    (4,); the plant is untouched.
``none``
    No disturbance.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from ..model import contract
from ..model.contract import InputError, real_array

CHANNELS = {"none": 0, "state": 4, "torque": 2, "measurement": 4}
UNITS = {"state": "rad, rad/s, rad, rad/s per period", "torque": "N m", "measurement": "rad, rad/s, rad, rad/s"}


@dataclass(frozen=True)
class Disturbance:
    """One windowed additive disturbance.

    Parameters
    ----------
    channel : {"none", "state", "torque", "measurement"}
    t_on, t_off : float
        Window [s], ``t_on < t_off``.
    amplitude : sequence of float
        Length 4 for state and measurement, 2 for torque, empty for none;
        inside the input contract (`robotmpc.model.contract`): a state or
        measurement amplitude within the deviation bounds (6 pi rad,
        100 rad/s per entry), a torque within 1e4 N m.
    """

    channel: str = "none"
    t_on: float = 0.0
    t_off: float = 0.0
    amplitude: tuple[float, ...] = ()

    def __post_init__(self):
        if self.channel not in CHANNELS:
            raise ValueError(f"disturbance.channel must be one of {sorted(CHANNELS)}, got {self.channel!r}")
        if any(isinstance(a, (bool, np.bool_)) or not isinstance(a, numbers.Real) for a in self.amplitude):
            raise InputError("disturbance.amplitude", f"must be real numbers, got {list(self.amplitude)!r}")
        n = len(self.amplitude)
        paper = CHANNELS[self.channel]
        # The paper arm's sizes, or any arm's: one entry per joint (torque) or per state entry
        # (state, measurement: an even count); the closed loop checks it against the arm.
        sized = (
            n == paper
            or (self.channel == "torque" and n >= 1)
            or (self.channel in ("state", "measurement") and n >= 2 and n % 2 == 0)
        )
        if self.channel == "none" and n:
            sized = False
        if not sized:
            raise InputError(
                "disturbance.amplitude",
                f"must have {paper} entries for channel {self.channel!r} on the paper's arm (one per joint for "
                f"a torque, two per joint for a state or measurement on any arm), got {n}",
            )
        if self.channel == "torque":
            bound = contract.TORQUE_BOUND
        else:
            bound = contract.deviation_bound(n // 2) if n else None
        amp = real_array("disturbance.amplitude", [float(a) for a in self.amplitude], (n,), bound if n else None)
        object.__setattr__(self, "amplitude", tuple(amp.tolist()))
        for name in ("t_on", "t_off"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"disturbance.{name} must be a time >= 0 [s], got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.channel != "none" and not self.t_on < self.t_off:
            raise ValueError(f"disturbance.t_on ({self.t_on}) must be before t_off ({self.t_off})")

    def window_steps(self, dt: float) -> range:
        """Controller steps k with ``t_on <= k dt < t_off``.

        Parameters
        ----------
        dt : float
            The control period [s].
        """
        if self.channel == "none":
            return range(0)
        # The 1e-9 guards against 3.2 / 0.01 = 319.99999999999994.
        return range(math.ceil(self.t_on / dt - 1e-9), math.ceil(self.t_off / dt - 1e-9))

    @property
    def end(self) -> float:
        """When the disturbance is over [s]: ``t_off``, or 0 for ``none``."""
        return self.t_off if self.channel != "none" else 0.0

    def scaled(self, factor: float) -> Disturbance:
        """The same disturbance with the amplitude multiplied by ``factor``.

        Parameters
        ----------
        factor : float
        """
        return Disturbance(self.channel, self.t_on, self.t_off, tuple(factor * a for a in self.amplitude))

    def vector(self) -> np.ndarray:
        return np.array(self.amplitude, dtype=float)

    def to_dict(self) -> dict:
        return {
            "channel": self.channel,
            "t_on": self.t_on,
            "t_off": self.t_off,
            "amplitude": list(self.amplitude),
            "units": UNITS.get(self.channel, ""),
        }
