"""`PlantSpec`: how the simulated arm differs from the controller's model.

A scenario's ``[plant]`` section, checked field by field: the engine, a
payload, joint friction (given per joint, or the URDF's own), the paper
arm's mass scales, measurement noise and actuation delay. The plants
(`robotmpc.sim.plants.base.Plant` and its engines) read it; it holds no arm.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ...model.contract import InputError

ENGINES = ("model", "mujoco")
# Where the plant's joint friction comes from: "given", the spec's own
# ``viscous`` and ``coulomb`` (zeros unless set: the controller's friction-free
# model); "urdf", each chain joint's ``<dynamics damping friction>`` as read
# into ``Robot.joints[i].damping`` and ``.friction``.
FRICTION_SOURCES = ("given", "urdf")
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
        (effort ``-b dq``), >= 0. Both engines integrate it
        (`robotmpc.sim.plants.friction`); the controller's model never has it.
    coulomb : tuple of float, shape (n,)
        Coulomb friction per joint [N m; N] (magnitude, opposing motion), >= 0;
        both engines, each with its own stick model
        (`robotmpc.sim.plants.friction`).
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
    friction : {"given", "urdf"}
        Where the joint friction comes from. ``"given"`` (the default):
        ``viscous`` and ``coulomb`` above, zeros unless set, so the nominal
        plant is the controller's own friction-free model (every scenario
        and pinned result before this option). ``"urdf"``: a `Robot`'s own
        ``<dynamics damping friction>`` per chain joint (``Robot.joints[i]
        .damping`` and ``.friction``; 0 where the file has none), on either
        engine; ``viscous`` and ``coulomb`` must then be left at zero, and
        ``dof`` is not needed. The paper arm's `ArmParams` has no URDF: its
        plants refuse ``"urdf"``.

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
    friction: str = "given"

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
                f"must be <= MAX_DELAY_PERIODS = {MAX_DELAY_PERIODS} (robotmpc.sim.plants.spec), got {self.delay_periods}",
                bound=MAX_DELAY_PERIODS,
            )
        if self.friction not in FRICTION_SOURCES:
            raise ValueError(f"plant.friction must be one of {list(FRICTION_SOURCES)}, got {self.friction!r}")
        if self.friction == "urdf" and (any(self.viscous) or any(self.coulomb)):
            raise ValueError(
                'plant.friction = "urdf" takes each joint\'s damping and friction from the URDF: leave '
                'plant.viscous and plant.coulomb unset, or give them with plant.friction = "given"'
            )

    @property
    def nominal(self) -> bool:
        """True when the plant is exactly the controller's model (``friction = "urdf"`` is not,
        whatever the file holds)."""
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
        """Every field as a JSON-ready dict (lists for tuples; ``dof`` only when set,
        ``friction`` only when not ``"given"``)."""
        d = dataclasses.asdict(self)
        if d["dof"] is None:
            del d["dof"]  # records of the paper arm's plants stay as they were
        if d["friction"] == "given":
            del d["friction"]  # and so do those of every plant before the option
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
