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
from ...model.robot import Body, Robot, inertia_matrix, inertia_six, merge_bodies

ENGINES = ("model", "mujoco")
# The actuation delay line holds one torque per period of delay (filled at
# every reset), so delay_periods = 1e12 asked for terabytes before the first
# step. 10_000 periods is 100 s at the paper's T (10 ms), most of the longest
# run a scenario may have (robotmpc.experiments.scenarios.MAX_DURATION = 120 s); real
# actuation delays are a few periods.
MAX_DELAY_PERIODS = 10_000


def _nonneg_vector(name: str, value, n: int, hint: str = "") -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != n:
        raise ValueError(f"plant.{name} must be a list of {n} numbers{hint}, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"plant.{name} entries must be finite numbers >= 0, got {list(value)!r}")
        out.append(float(v))
    return tuple(out)


# The per-joint fields, their defaults (the paper arm's two joints) and their
# length per joint: viscous and coulomb one entry per joint, noise_std two
# (position and rate, in the state's interleaved order).
_PER_JOINT = (("viscous", (0.0, 0.0), 1), ("coulomb", (0.0, 0.0), 1), ("noise_std", (0.0, 0.0, 0.0, 0.0), 2))


def _is_default(value, default: tuple) -> bool:
    try:
        return tuple(value) == default
    except TypeError:
        return False


@dataclass(frozen=True)
class PlantSpec:
    """How the simulated arm differs from the controller's model.

    Every field defaults to the nominal plant (the controller's own arm).

    Parameters
    ----------
    engine : {"model", "mujoco"}
        What integrates the plant (see `robotmpc.sim.plants`).
    payload_kg : float
        A point mass [kg], >= 0, rigidly on the last link: for the paper
        arm (`ArmParams`) at the tip of link 2, for a `Robot` at the origin
        of the tip link's frame (``Robot.tip``, the last chain joint's frame).
    payload_offset : float
        Where the payload sits [m]. Paper arm: relative to the tip along
        link 2 (negative: towards joint 2); it must stay on the link's line
        at distance >= 0 from joint 2. `Robot`: along the tip frame's z axis
        from its origin (any sign; for the Panda's ``panda_link7`` +z points
        out of the flange).
    viscous : tuple of float, shape (n,)
        Viscous friction per joint [N m s/rad; N s/m for a prismatic joint]
        (effort ``-b dq``), >= 0.
    coulomb : tuple of float, shape (n,)
        Coulomb friction per joint [N m; N] (magnitude, opposing motion), >= 0.
    m1_scale, m2_scale : float
        Relative errors of the paper arm's links' masses and inertias: its
        link i has mass ``m_i * m_i_scale`` and inertia ``I_i * m_i_scale``,
        > 0. The paper arm's only: a `Robot`'s plant refuses them (!= 1).
    noise_std : tuple of float, shape (2 n,)
        Standard deviation of additive Gaussian measurement noise per state,
        in the state's order [rad, rad/s, ...; m, m/s for a prismatic
        joint], >= 0.
    noise_seed : int
        Seed of the noise (the same seed gives the same noise).
    delay_periods : int
        Actuation delay in control periods, in [0, `MAX_DELAY_PERIODS`]: the
        torque commanded at k reaches the joints at k + delay_periods (the
        nominal torque U_N,0 before that).
    dof : int, optional
        n, the number of joints the per-joint fields are for. Unset (None):
        2, the paper arm's, and the all-zero defaults of ``viscous``,
        ``coulomb`` and ``noise_std`` then fit an arm of any n (a Panda's
        plant with a payload alone needs no ``dof``). Set: those three must
        have n, n and 2 n entries, and a field left at its two-joint default
        means zeros of the right length. The plant checks n against its arm
        (`PlantSpec.per_joint`).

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
    dof: int | None = None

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
        if self.dof is None:
            n, hint = 2, " (the paper arm's 2 joints; set plant.dof for an arm of n joints)"
        else:
            v = self.dof
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"plant.dof must be an integer >= 1 (the arm's joint count), got {v!r}")
            n, hint = v, f" (plant.dof = {v})"
        for name, default, per in _PER_JOINT:
            value = getattr(self, name)
            if self.dof is not None and _is_default(value, default):
                value = (0.0,) * (per * n)
            object.__setattr__(self, name, _nonneg_vector(name, value, per * n, hint))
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
        return self == PlantSpec(engine=self.engine, dof=self.dof)

    def per_joint(self, n: int, what: str = "the arm") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``viscous``, ``coulomb`` and ``noise_std`` for an arm of ``n`` joints.

        Parameters
        ----------
        n : int
            The arm's joint count.
        what : str
            The arm, as the error names it.

        Returns
        -------
        viscous, coulomb : ndarray, shape (n,)
        noise_std : ndarray, shape (2 n,)
            Unset ``dof`` and an arm of n != 2 joints: zeros (the fields are
            then all zero, or this raises).

        Raises
        ------
        ValueError
            If ``dof`` is set and is not ``n``, or it is unset, ``n != 2`` and
            a per-joint field is not all zero (its 2 or 4 entries are the
            paper arm's).
        """
        if self.dof is not None and self.dof != n:
            raise ValueError(f"plant.dof = {self.dof} but {what} has {n} joints: set plant.dof = {n}")
        if self.dof is None and n != 2:
            for name, _, per in _PER_JOINT:
                value = getattr(self, name)
                if any(value):
                    raise ValueError(
                        f"plant.{name} has {len(value)} entries (the paper arm's 2 joints) but {what} has {n} "
                        f"joints: set plant.dof = {n} and give plant.{name} {per * n} entries"
                    )
            return np.zeros(n), np.zeros(n), np.zeros(2 * n)
        return np.asarray(self.viscous), np.asarray(self.coulomb), np.asarray(self.noise_std)

    def to_dict(self) -> dict:
        """Every field as a JSON-ready dict (lists for tuples; ``dof`` only when set)."""
        d = dataclasses.asdict(self)
        if d["dof"] is None:
            del d["dof"]  # records of the paper arm's plants stay as they were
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


def _robot_label(robot: Robot) -> str:
    return f"robot {robot.name!r}"


def plant_robot(spec: PlantSpec, robot: Robot) -> Robot:
    """The plant's `Robot` without the payload: ``robot`` itself.

    The paper arm's mass scales (``m1_scale``, ``m2_scale``) name its two
    links; for a `Robot` they are refused rather than guessed at.

    Raises
    ------
    ValueError
        If ``spec`` scales a link's mass.
    """
    if spec.m1_scale != 1.0 or spec.m2_scale != 1.0:
        raise ValueError(
            f"plant.m1_scale and plant.m2_scale scale the paper arm's two links; {_robot_label(robot)} "
            "takes none (leave them at 1: a different body is a different URDF)"
        )
    return robot


def lumped_tip_payload(robot: Robot, payload_kg: float, offset: float = 0.0) -> Robot:
    """``robot`` with a point mass rigidly on its tip link lumped into that link's body.

    The mass sits at ``(0, 0, offset)`` in the tip link's frame (the last
    chain joint's frame, in which its `Body` is given), and is merged with
    the body by the parallel-axis theorem (`robotmpc.model.robot.merge_bodies`):
    exact for a rigid point mass.

    Parameters
    ----------
    robot : Robot
    payload_kg : float
        [kg], >= 0; 0 returns ``robot`` itself.
    offset : float
        Along the tip frame's z axis [m].

    Returns
    -------
    Robot
        A new robot (its digest, so its build, differs from ``robot``'s).
    """
    if payload_kg == 0.0:
        return robot
    last = robot.joints[-1]
    body = last.body
    mass, com, inertia = merge_bodies(
        [
            (body.mass, np.asarray(body.com, dtype=float), inertia_matrix(body.inertia)),
            (float(payload_kg), np.array([0.0, 0.0, float(offset)]), np.zeros((3, 3))),
        ]
    )
    merged = Body(mass=float(mass), com=tuple(float(v) for v in com), inertia=inertia_six(inertia))
    return dataclasses.replace(robot, joints=robot.joints[:-1] + (dataclasses.replace(last, body=merged),))


class Plant:
    """One simulated arm: ``step(x, u)`` over T, ``measure(x)``.

    Parameters
    ----------
    spec : PlantSpec
    dt : float
        The control period T [s].
    n : int, optional
        The arm's joint count (2: the paper arm): the state has 2 n entries,
        the torque n.
    what : str, optional
        The arm, as an error names it.

    Raises
    ------
    ValueError
        If ``spec``'s per-joint fields do not fit n joints (`PlantSpec.per_joint`).
    """

    def __init__(self, spec: PlantSpec, dt: float, n: int = 2, what: str = "the arm"):
        self.spec, self.dt, self.n = spec, float(dt), int(n)
        self.viscous, self.coulomb, self._noise_std = spec.per_joint(self.n, what)
        self._queue: deque = deque()
        self.reset()

    def reset(self, u_initial=None) -> None:
        """Start a run: restart the noise sequence and fill the actuation
        delay line.

        Parameters
        ----------
        u_initial : ndarray (n,), optional
            The torque the delay line holds at the start [N m]; zeros if
            omitted.
        """
        self._rng = np.random.default_rng(self.spec.noise_seed)
        u0 = np.zeros(self.n) if u_initial is None else np.array(u_initial, dtype=float)
        self._queue = deque(u0.copy() for _ in range(self.spec.delay_periods))
        self._noise = np.asarray(self._noise_std, dtype=float)
        self._noisy = bool(self._noise.any())

    def step(self, x, u, external=None) -> np.ndarray:
        """The true state after one period T.

        Parameters
        ----------
        x : ndarray (2 n,)
            True state [q1, dq1, ..., qn, dqn] [rad, rad/s].
        u : ndarray (n,)
            Torque the actuator was commanded this period [N m]; it reaches
            the joints ``delay_periods`` later.
        external : ndarray (n,), optional
            Torque acting on the joints now, undelayed (a torque disturbance).
        """
        if self._queue:
            self._queue.append(np.array(u, dtype=float))
            u = self._queue.popleft()
        if external is not None:
            u = u + external
        return self._advance(np.asarray(x, dtype=float), np.asarray(u, dtype=float))

    def measure(self, x) -> np.ndarray:
        """What the sensors report for the true state ``x``.

        Parameters
        ----------
        x : ndarray (2 n,)
            True state [rad, rad/s].

        Returns
        -------
        ndarray (2 n,)
            ``x`` plus the seeded Gaussian noise (``x`` itself when
            ``noise_std`` is zero).
        """
        if not self._noisy:
            return x
        return x + self._noise * self._rng.standard_normal(2 * self.n)

    def _advance(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def to_dict(self) -> dict:
        raise NotImplementedError
