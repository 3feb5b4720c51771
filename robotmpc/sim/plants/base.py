"""The plant interface and the rigid body a mismatched plant simulates.

A `Plant` advances the true state over one control period T with a torque
held constant, and says what a sensor measures. The closed loop never asks
how; engines (`ModelPlant`, `robotmpc.sim.plants.mujoco.MujocoPlant`) implement
`Plant._advance` and `Plant.to_dict`; this base class adds what every engine
shares: the actuation delay, the measurement noise and the joint friction it
was given. What differs from the controller's model is `PlantSpec`
(`robotmpc.sim.plants.spec`, importable from here too); the rigid body it
gives is `robotmpc.sim.plants.body` (the link mass scales) and
`robotmpc.model.payload` (a payload lumped into the last link).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from .spec import ENGINES, FRICTION_SOURCES, MAX_DELAY_PERIODS, PlantSpec

__all__ = [  # PlantSpec and its bounds live in .spec; kept importable from here
    "ENGINES",
    "FRICTION_SOURCES",
    "MAX_DELAY_PERIODS",
    "Plant",
    "PlantSpec",
]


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
