"""The plant interface and the description of a mismatched plant.

A `Plant` advances the true state over one control period T with a torque
held constant, and says what a sensor measures. The closed loop never asks
how; engines (`ModelPlant`, `robotmpc.sim.plants.mujoco.MujocoPlant`) implement
`Plant._advance` and `Plant.to_dict`; this base class adds what every engine
shares: the actuation delay and the measurement noise.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ...model.contract import InputError
from ...model.params import ArmParams

ENGINES = ("model", "mujoco")
# The actuation delay line holds one torque per period of delay (filled at
# every reset), so delay_periods = 1e12 asked for terabytes before the first
# step. 10_000 periods is 100 s at the paper's T (10 ms), most of the longest
# run a scenario may have (robotmpc.experiments.scenarios.MAX_DURATION = 120 s); real
# actuation delays are a few periods.
MAX_DELAY_PERIODS = 10_000


def _nonneg_vector(name: str, value, n: int) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != n:
        raise ValueError(f"plant.{name} must be a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"plant.{name} entries must be finite numbers >= 0, got {list(value)!r}")
        out.append(float(v))
    return tuple(out)


@dataclass(frozen=True)
class PlantSpec:
    """How the simulated arm differs from the controller's model.

    Every field defaults to the nominal plant (the controller's own arm).

    Parameters
    ----------
    engine : {"model", "mujoco"}
        What integrates the plant (see `robotmpc.sim.plants`).
    payload_kg : float
        A point mass at the tip of link 2 [kg], >= 0.
    payload_offset : float
        Where the payload sits relative to the tip, along link 2 [m]
        (negative: towards joint 2); it must stay on the link's line at
        distance >= 0 from joint 2.
    viscous : (float, float)
        Viscous joint friction [N m s/rad] (torque ``-b dq``), >= 0.
    coulomb : (float, float)
        Coulomb joint friction [N m] (magnitude, opposing motion), >= 0.
    m1_scale, m2_scale : float
        Relative errors of the links' masses and inertias: the plant's link i
        has mass ``m_i * m_i_scale`` and inertia ``I_i * m_i_scale``, > 0.
    noise_std : (float, float, float, float)
        Standard deviation of additive Gaussian measurement noise per state
        [rad, rad/s, rad, rad/s], >= 0.
    noise_seed : int
        Seed of the noise (the same seed gives the same noise).
    delay_periods : int
        Actuation delay in control periods, in [0, `MAX_DELAY_PERIODS`]: the
        torque commanded at k reaches the joints at k + delay_periods (the
        nominal torque U_N,0 before that).

    Raises
    ------
    ValueError
        A field of the wrong type or range, naming it
        (`robotmpc.model.contract.InputError` for ``delay_periods`` past its bound).
    """

    engine: str = "model"
    payload_kg: float = 0.0
    payload_offset: float = 0.0
    viscous: tuple[float, float] = (0.0, 0.0)
    coulomb: tuple[float, float] = (0.0, 0.0)
    m1_scale: float = 1.0
    m2_scale: float = 1.0
    noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    noise_seed: int = 0
    delay_periods: int = 0

    def __post_init__(self):
        if self.engine not in ENGINES:
            raise ValueError(f"plant.engine must be one of {list(ENGINES)}, got {self.engine!r}")
        for name, low, strict in (("payload_kg", 0.0, False), ("m1_scale", 0.0, True), ("m2_scale", 0.0, True)):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or (v <= low if strict else v < low)
            ):
                raise ValueError(f"plant.{name} must be a finite number {'>' if strict else '>='} {low:g}, got {v!r}")
            object.__setattr__(self, name, float(v))
        v = self.payload_offset
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"plant.payload_offset must be a finite number [m], got {v!r}")
        object.__setattr__(self, "payload_offset", float(v))
        object.__setattr__(self, "viscous", _nonneg_vector("viscous", self.viscous, 2))
        object.__setattr__(self, "coulomb", _nonneg_vector("coulomb", self.coulomb, 2))
        object.__setattr__(self, "noise_std", _nonneg_vector("noise_std", self.noise_std, 4))
        for name in ("noise_seed", "delay_periods"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"plant.{name} must be an integer >= 0, got {v!r}")
        if self.delay_periods > MAX_DELAY_PERIODS:
            raise InputError(
                "plant.delay_periods",
                f"must be <= MAX_DELAY_PERIODS = {MAX_DELAY_PERIODS} (robotmpc.sim.plants.base), got {self.delay_periods}",
                bound=MAX_DELAY_PERIODS,
            )
        if self.engine == "model" and (any(self.viscous) or any(self.coulomb)):
            raise ValueError(
                'plant.viscous and plant.coulomb need engine = "mujoco" (the model engine is the '
                "arm's own friction-free equations)"
            )

    @property
    def nominal(self) -> bool:
        """True when the plant is exactly the controller's model."""
        return self == PlantSpec(engine=self.engine)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def lumped_payload(params: ArmParams, payload_kg: float, offset: float = 0.0) -> ArmParams:
    """``params`` with a point mass rigidly on link 2 lumped into that link.

    The mass sits at ``l2 + offset`` from joint 2 on the link's line. Exact
    for a rigid point mass: ``m2' = m2 + mp``,
    ``lc2' = (m2 lc2 + mp r) / m2'`` and, about the new centre of mass,
    ``I2' = I2 + m2 (lc2 - lc2')^2 + mp (r - lc2')^2``.
    """
    if payload_kg == 0.0:
        return params
    r = params.l2 + offset
    if r < 0:
        raise ValueError(f"the payload sits at {r:g} m from joint 2: behind the joint")
    m2 = params.m2 + payload_kg
    lc2 = (params.m2 * params.lc2 + payload_kg * r) / m2
    I2 = params.I2 + params.m2 * (params.lc2 - lc2) ** 2 + payload_kg * (r - lc2) ** 2
    # A payload beyond the tip moves the centre of mass past l2: the
    # equations only need lc2 <= the link's reach, so lengthen nothing and
    # record the true lc2 (ArmParams accepts lc2 <= l2 only).
    if lc2 > params.l2:
        raise ValueError(
            f"the lumped centre of mass ({lc2:g} m) lies beyond the tip: payload_offset too large for the model engine"
        )
    return dataclasses.replace(params, m2=m2, lc2=lc2, I2=I2)


def plant_params(spec: PlantSpec, params: ArmParams) -> ArmParams:
    """The plant's rigid-body parameters without the payload: the nominal
    arm with its links' masses and inertias scaled."""
    if spec.m1_scale == 1.0 and spec.m2_scale == 1.0:
        return params
    return dataclasses.replace(
        params,
        m1=params.m1 * spec.m1_scale,
        I1=params.I1 * spec.m1_scale,
        m2=params.m2 * spec.m2_scale,
        I2=params.I2 * spec.m2_scale,
    )


class Plant:
    """One simulated arm: ``step(x, u)`` over T, ``measure(x)``.

    Parameters
    ----------
    spec : PlantSpec
    dt : float
        The control period T [s].
    """

    def __init__(self, spec: PlantSpec, dt: float):
        self.spec, self.dt = spec, float(dt)
        self._queue: deque = deque()
        self.reset()

    def reset(self, u_initial=None) -> None:
        """Start a run: restart the noise sequence and fill the actuation
        delay line with ``u_initial`` (N m; zeros if omitted)."""
        self._rng = np.random.default_rng(self.spec.noise_seed)
        u0 = np.zeros(2) if u_initial is None else np.array(u_initial, dtype=float)
        self._queue = deque(u0.copy() for _ in range(self.spec.delay_periods))
        self._noise = np.asarray(self.spec.noise_std, dtype=float)
        self._noisy = bool(self._noise.any())

    def step(self, x, u, external=None) -> np.ndarray:
        """The true state after one period T.

        Parameters
        ----------
        x : ndarray (4,)
            True state [rad, rad/s, rad, rad/s].
        u : ndarray (2,)
            Torque the actuator was commanded this period [N m]; it reaches
            the joints ``delay_periods`` later.
        external : ndarray (2,), optional
            Torque acting on the joints now, undelayed (a torque disturbance).
        """
        if self._queue:
            self._queue.append(np.array(u, dtype=float))
            u = self._queue.popleft()
        if external is not None:
            u = u + external
        return self._advance(np.asarray(x, dtype=float), np.asarray(u, dtype=float))

    def measure(self, x) -> np.ndarray:
        """What the sensors report for the true state ``x``: ``x`` plus the
        seeded Gaussian noise (``x`` itself when noise_std is zero)."""
        if not self._noisy:
            return x
        return x + self._noise * self._rng.standard_normal(4)

    def _advance(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def to_dict(self) -> dict:
        raise NotImplementedError
