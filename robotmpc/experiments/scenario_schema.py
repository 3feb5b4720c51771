"""What keys a scenario file has: the sections, their keys and types, the required ones.

`check_types` validates a parsed file against `SCHEMA` (unknown sections and
keys, missing required keys, wrong types, non-finite numbers), naming the
file, the section and the key; `robotmpc.experiments.scenarios` then builds
the `Scenario` from the sections (and the study files reuse the keys).
`ScenarioError` is what a scenario file that cannot be used raises (a value
past its bound: `ScenarioInputError`, also a `BoundError`).
"""

from __future__ import annotations

import math

from ..model.contract import InputError


class ScenarioError(ValueError):
    """A scenario file that cannot be used, with the reason."""


class BoundError(InputError):
    """An `robotmpc.model.contract.InputError` (``argument``, ``bound``) whose
    message is given whole: it names the file, section and key as well.

    Parameters
    ----------
    message : str
        The whole message.
    argument : str
        The argument's name (``"arm.dt"``, ``"plant.delay_periods"``).
    bound : float
        The bound it broke.
    """

    def __init__(self, message: str, argument: str, bound: float):
        ValueError.__init__(self, message)
        self.argument, self.bound = argument, bound
        self._init = (message, argument, bound)  # what pickling rebuilds it from (InputError.__reduce__)


class ScenarioInputError(ScenarioError, BoundError):
    """A scenario value outside its bound: a `ScenarioError` and a `BoundError`."""


SCHEMA = {
    "scenario": {"name": str, "figure": str, "description": str, "controller": str, "duration": float},
    "trajectory": {"kind": str, "q_start": list, "q_end": list, "t_start": float, "duration": float},
    "disturbance": {"channel": str, "t_on": float, "t_off": float, "amplitude": list},
    "controller": {
        "horizon": int,
        "ml_factor": float,
        "policy": str,
        "rollout_scope": str,
        "Q": list,
        "R": list,
        "u_max": list,
        "soft_penalty": float,
        "x_min": list,
        "x_max": list,
        "offset_free": bool,
        "backend": str,
        "observer_gain": float,
        "deadline_us": float,
        "deadline_clock": bool,
    },
    "supervisor": {"jump_bound": list, "max_consecutive": int, "joint_limits": bool},
    "robot": {
        "name": str,
        "urdf": str,
        "joints": list,
        "locked": dict,
        "dt": float,
        "substeps": int,
        "plant_substeps": int,
        "position_weight": float,
        "rate_weight": float,
        "input_weight": float,
    },
    "stability": {"settle_time": float, "settle_bound": float, "diverge_bound": float, "abort_bound": float},
    "arm": {
        "m1": float,
        "m2": float,
        "l1": float,
        "l2": float,
        "lc1": float,
        "lc2": float,
        "I1": float,
        "I2": float,
        "g": float,
        "dt": float,
        "substeps": int,
        "plant_substeps": int,
    },
    "plant": {
        "engine": str,
        "payload_kg": float,
        "payload_offset": float,
        "viscous": list,
        "coulomb": list,
        "m1_scale": float,
        "m2_scale": float,
        "noise_std": list,
        "noise_seed": int,
        "delay_periods": int,
        "dof": int,
    },
}
REQUIRED = {
    "scenario": ("name", "controller", "duration"),
    "trajectory": ("q_start", "q_end", "duration"),
    "disturbance": ("channel",),
}


def check_types(data: dict, where: str, error: type[ValueError]) -> None:
    """Raise ``error`` (naming ``where``, the section and the key) if ``data`` breaks `SCHEMA`."""
    unknown = sorted(set(data) - set(SCHEMA))
    if unknown:
        raise error(f"{where}: unknown section(s) {unknown} (known: {sorted(SCHEMA)})")
    for section, keys in SCHEMA.items():
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise error(f"{where}: [{section}] must be a table")
        for key in sorted(set(table) - set(keys)):
            raise error(f"{where}: unknown key {key!r} in [{section}] (known: {sorted(keys)})")
        for key in REQUIRED.get(section, ()):
            if key not in table:
                raise error(f"{where}: [{section}] needs {key!r}")
        for key, value in table.items():
            want = keys[key]
            ok = (
                (isinstance(value, (int, float)) and not isinstance(value, bool))
                if want is float
                else (isinstance(value, int) and not isinstance(value, bool))
                if want is int
                else isinstance(value, want)
            )
            if not ok:
                raise error(f"{where}: [{section}] {key} must be {want.__name__}, got {value!r}")
            if want is float and not math.isfinite(value):
                raise error(f"{where}: [{section}] {key} must be finite, got {value!r}")
