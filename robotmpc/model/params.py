"""Constant model data of the two-link arm.

The parameters are a frozen dataclass, kept apart from any per-call workspace
(pinocchio's Model/Data split): one `ArmParams` describes one physical arm and
one generated shared object.

Defaults follow the paper (PUMA 560 links 2 and 3) and the project's reading
notes: uniform slender rods, centre of mass at mid-length, inertia about the
centre of mass ``m l**2 / 12``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
from dataclasses import dataclass


@dataclass(frozen=True)
class ArmParams:
    """Physical and discretisation parameters of the planar two-link arm.

    Parameters
    ----------
    m1, m2 : float
        Link masses [kg]. Paper: 5.0 and 4.5.
    l1, l2 : float
        Link lengths [m]. Paper: 0.43 both.
    lc1, lc2 : float or None
        Distance from the joint to the link's centre of mass [m].
        ``None`` means mid-length (uniform rod), ``l / 2``.
    I1, I2 : float or None
        Inertia of each link about its centre of mass, axis normal to the
        plane [kg m^2]. ``None`` means a uniform slender rod, ``m l**2 / 12``.
    g : float
        Gravity [m/s^2], pulling along -y.
    dt : float
        Controller sampling period T [s] of the discrete model. Paper: 0.01.
    substeps : int
        Number of classical Runge-Kutta 4 substeps over ``dt`` in the
        controller's discrete model (zero-order-hold input).
    plant_substeps : int
        RK4 substeps over ``dt`` of the finer map used as the simulated plant.

    Raises
    ------
    ValueError
        If any mass, length, inertia, ``g`` or ``dt`` is non-positive or not
        finite, a centre of mass lies outside its link, or a substep count is
        not a positive integer. The message names the field.
    """

    m1: float = 5.0
    m2: float = 4.5
    l1: float = 0.43
    l2: float = 0.43
    lc1: float | None = None
    lc2: float | None = None
    I1: float | None = None
    I2: float | None = None
    g: float = 9.81
    dt: float = 0.01
    substeps: int = 8
    plant_substeps: int = 16

    def __post_init__(self) -> None:
        for name in ("m1", "m2", "l1", "l2", "g", "dt"):
            _check_positive(name, getattr(self, name))
        # Derived defaults: uniform slender rods (reading notes, "Plant").
        for i in (1, 2):
            m, l = getattr(self, f"m{i}"), getattr(self, f"l{i}")
            if getattr(self, f"lc{i}") is None:
                object.__setattr__(self, f"lc{i}", l / 2.0)
            if getattr(self, f"I{i}") is None:
                object.__setattr__(self, f"I{i}", m * l * l / 12.0)
            lc = getattr(self, f"lc{i}")
            _check_positive(f"lc{i}", lc)
            if lc > l:
                raise ValueError(f"lc{i} = {lc} m lies beyond the link (l{i} = {l} m)")
            _check_positive(f"I{i}", getattr(self, f"I{i}"))
        for name in ("substeps", "plant_substeps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        # Store every float as a Python float so hashing and JSON are stable.
        for name in _FLOAT_FIELDS:
            object.__setattr__(self, name, float(getattr(self, name)))

    def to_dict(self) -> dict:
        """All parameters, derived ones resolved, as a JSON-ready dict."""
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """SHA-256 of the resolved parameters (canonical JSON, full float repr)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


_FLOAT_FIELDS = ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2", "g", "dt")


def _check_positive(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
