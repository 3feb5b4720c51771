"""The plant interface and the rigid body a mismatched plant simulates.

A `Plant` advances the true state over one control period T with a torque
held constant, and says what a sensor measures. The closed loop never asks
how; engines (`ModelPlant`, `robotmpc.sim.plants.mujoco.MujocoPlant`) implement
`Plant._advance` and `Plant.to_dict`; this base class adds what every engine
shares: the actuation delay, the measurement noise and the joint friction it
was given. The rigid body: `plant_params` and `lumped_payload` (the paper
arm), `plant_robot` and `lumped_tip_payload` (a `Robot`). What differs from
the controller's model is `PlantSpec` (`robotmpc.sim.plants.spec`, importable
from here too).
"""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np

from ...model.params import ArmParams
from ...model.robot import Body, Robot, inertia_matrix, inertia_six, merge_bodies
from .spec import ENGINES, FRICTION_SOURCES, MAX_DELAY_PERIODS, PlantSpec

__all__ = [  # PlantSpec and its bounds live in .spec; kept importable from here
    "ENGINES",
    "FRICTION_SOURCES",
    "MAX_DELAY_PERIODS",
    "Plant",
    "PlantSpec",
    "lumped_payload",
    "lumped_tip_payload",
    "plant_params",
    "plant_robot",
]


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
    friction : (ndarray (n,), ndarray (n,)), optional
        The joint friction the engine applies, viscous [N m s/rad] and
        Coulomb [N m] (`robotmpc.sim.plants.friction.plant_friction`, which
        reads ``friction = "urdf"``); default the spec's own fields.

    Attributes
    ----------
    viscous, coulomb : ndarray, shape (n,)
        The joint friction this plant applies.

    Raises
    ------
    ValueError
        If ``spec``'s per-joint fields do not fit n joints (`PlantSpec.per_joint`).
    """

    def __init__(self, spec: PlantSpec, dt: float, n: int = 2, what: str = "the arm", friction=None):
        self.spec, self.dt, self.n = spec, float(dt), int(n)
        self.viscous, self.coulomb, self._noise_std = spec.per_joint(self.n, what)
        if friction is not None:
            self.viscous, self.coulomb = (np.asarray(v, dtype=float) for v in friction)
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
