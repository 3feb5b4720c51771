"""Study files (TOML): the free choices of an experiment, as declared distributions.

A study file says what the Monte-Carlo study (`robotmpc.experiments.study`) samples:

- ``[study]``: ``name``, ``description``, ``samples`` (count), ``seed``,
  ``base`` (a bundled scenario name or a scenario file: whatever is not
  sampled comes from it), ``controllers`` (must include lq, lm and lmt; mpc
  optional), ``early_onset_fraction`` (windows starting in this first part
  of the motion count as "early").
- ``[margin]``: how each sample's LQ margin is bisected (``bisection_steps``,
  ``start``, ``cap``; see `robotmpc.experiments.tasks.largest_rejected`).
- ``[trajectory]``: ``q1_start``, ``q2_start``, ``q1_end``, ``q2_end`` [rad]
  (one start and one end per joint of the base's arm: ``q1_start`` ..
  ``q7_start`` for a Panda base such as ``panda-lmt-late``),
  ``duration`` [s] of the quintic motion, ``t_start`` [s]; a plan is redrawn
  (up to ``max_tries`` times) until its nominal torques stay within
  ``torque_margin`` times the limits.
- ``[disturbance]``: ``channel`` (state, torque), ``onset`` (where the window
  starts, as a fraction of the motion), ``window`` [s], ``amplitude_factor``
  (the amplitude in units of the sample's own LQ margin).
- ``[controller]`` and ``[plant]``: any key of a scenario file's sections of
  the same name (e.g. ``horizon``, ``ml_factor``, ``payload_kg``).

A value is a constant or a one-key table naming a distribution:
``{uniform = [lo, hi]}``, ``{log_uniform = [lo, hi]}`` (0 < lo) or
``{choice = [a, b, ...]}``. Sample ``i`` is drawn from its own generator,
``numpy.random.default_rng([seed, i])``, so a sample does not depend on the
others, on their order or on the executor. Loading validates everything: an
unknown key, an empty distribution or a bad count fails with a message
naming the file and the key (a count past its bound, `MAX_SAMPLES`,
`MAX_TRIES`, also as an `robotmpc.model.contract.InputError`).

Kept whole (issue 34): loading draws samples (`_check_extremes`) and sampling
raises the loader's `StudyError`, so a loader and a sampler would import each other.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.contract import InputError
from .scenario_schema import BoundError, ScenarioError
from .scenarios import _SCHEMA as SCENARIO_KEYS
from .scenarios import read_toml, scenario_data, scenario_from_dict
from .tasks import CHANNELS, MAX_BISECTION_STEPS

STUDY_DIR = Path(__file__).resolve().parent / "study_files"
DEFAULT_STUDY = STUDY_DIR / "free-choices.toml"
DISTRIBUTIONS = ("uniform", "log_uniform", "choice")
_STUDY_KEYS = {
    "name": str,
    "description": str,
    "samples": int,
    "seed": int,
    "base": str,
    "controllers": list,
    "early_onset_fraction": float,
}
_MARGIN_KEYS = {"bisection_steps": int, "start": float, "cap": float}
_TRAJ_SAMPLED = ("q1_start", "q2_start", "q1_end", "q2_end", "duration", "t_start")
_TRAJ_FIXED = {"torque_margin": float, "max_tries": int}
_DIST_SAMPLED = ("channel", "onset", "window", "amplitude_factor")
_SAMPLED = {
    "trajectory": _TRAJ_SAMPLED,
    "disturbance": _DIST_SAMPLED,
    "controller": tuple(k for k in SCENARIO_KEYS["controller"] if k != "backend"),
    "plant": tuple(SCENARIO_KEYS["plant"]),
}
_DEFAULTS = {"trajectory": {"t_start": 0.5}, "disturbance": {"window": 0.2}}
_REQUIRED = {
    "trajectory": ("q1_start", "q2_start", "q1_end", "q2_end", "duration"),
    "disturbance": ("channel", "onset", "amplitude_factor"),
}


# Counts that set how much work a study is, bounded before any is done:
# - MAX_SAMPLES: every sample's task is drawn before the first run (~2 kB and
#   a plan's nominal torques each) and costs a bisection (300 samples took 94 s
#   on two workers): 1e5 are ~9 hours on two cores, 1e9 would never end.
# - MAX_TRIES: each try computes a plan's nominal torques (~1 ms); 10_000
#   tries (50x the default 200) are ~10 s for one sample.
# (and robotmpc.experiments.tasks.MAX_BISECTION_STEPS for [margin] bisection_steps).
MAX_SAMPLES = 100_000
MAX_TRIES = 10_000


class StudyError(ValueError):
    """A study file that cannot be used, naming the file and the key."""


class StudyInputError(StudyError, BoundError):
    """A study value past its bound: a `StudyError` and a `robotmpc.experiments.scenario_schema.BoundError`."""


@dataclass(frozen=True)
class Study:
    """A validated study file (see the module docstring)."""

    name: str
    source: str
    samples: int
    seed: int
    base: str
    controllers: tuple[str, ...]
    early_onset_fraction: float
    margin: dict
    torque_margin: float
    max_tries: int
    distributions: dict = field(repr=False)  # section -> key -> spec
    description: str = ""
    base_data: dict = field(default_factory=dict, repr=False)
    nq: int = 2  # the base's joints
    u_max: tuple = (90.0, 15.0)  # the base's torque limits [N m]

    def with_counts(self, samples: int | None = None, seed: int | None = None) -> Study:
        """This study with another sample count or seed (the command line's).

        Parameters
        ----------
        samples : int, optional
            In [1, `MAX_SAMPLES`].
        seed : int, optional
            >= 0.
        """
        import dataclasses

        where = f"{self.source} (command line)"
        samples = self.samples if samples is None else _count(samples, where, "--samples", 1, MAX_SAMPLES)
        seed = self.seed if seed is None else _count(seed, where, "--seed", minimum=0)
        return dataclasses.replace(self, samples=samples, seed=seed)


def _count(v, where: str, key: str, minimum: int, maximum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise StudyError(f"{where}: {key} must be an integer >= {minimum}, got {v!r}")
    if maximum is not None and v > maximum:
        name = key.split()[-1].lstrip("-")
        raise StudyInputError(
            f"{where}: {key} must be <= {maximum} (a bound of robotmpc.experiments.study_file), got {v}", name, maximum
        )
    return v


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_dist(spec, where: str, key: str):
    """A constant, or a validated one-key distribution table."""
    if not isinstance(spec, dict):
        return spec
    if len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise StudyError(
            f"{where}: {key} must be a constant or one of {{{' | '.join(DISTRIBUTIONS)} = ...}}, got {spec!r}"
        )
    kind, arg = next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise StudyError(
                f"{where}: {key} = {{choice = ...}} needs a non-empty list (an empty distribution), got {arg!r}"
            )
        return spec
    if not (isinstance(arg, list) and len(arg) == 2 and all(_number(a) for a in arg)):
        raise StudyError(f"{where}: {key} = {{{kind} = [lo, hi]}} needs two finite numbers, got {arg!r}")
    lo, hi = arg
    if lo > hi:
        raise StudyError(f"{where}: {key} = {{{kind} = [{lo}, {hi}]}} is empty (lo > hi)")
    if kind == "log_uniform" and lo <= 0:
        raise StudyError(f"{where}: {key} = {{log_uniform = [{lo}, {hi}]}} needs 0 < lo")
    return spec


def _draw(spec, rng: np.random.Generator):
    if not isinstance(spec, dict):
        return copy.deepcopy(spec)
    kind, arg = next(iter(spec.items()))
    if kind == "choice":
        return copy.deepcopy(arg[int(rng.integers(len(arg)))])
    lo, hi = float(arg[0]), float(arg[1])
    if kind == "uniform":
        return float(rng.uniform(lo, hi))
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def load_study(path: str | Path | None = None) -> Study:
    """Read and validate a study file (the bundled one by default).

    Parameters
    ----------
    path : path, optional
        A TOML study file (default: the bundled ``free-choices.toml``).

    Raises
    ------
    StudyError
        With the file and key at fault.
    """
    path = Path(path) if path is not None else DEFAULT_STUDY
    return study_from_dict(read_toml(path, "study file", StudyError), str(path))


def study_from_dict(data: dict, where: str = "<study>") -> Study:
    known = {"study", "margin", *_SAMPLED}
    for section in sorted(set(data) - known):
        raise StudyError(f"{where}: unknown section [{section}] (known: {sorted(known)})")
    st = data.get("study", {})
    for key in sorted(set(st) - set(_STUDY_KEYS)):
        raise StudyError(f"{where}: unknown key {key!r} in [study] (known: {sorted(_STUDY_KEYS)})")
    for key in ("name", "samples"):
        if key not in st:
            raise StudyError(f"{where}: [study] needs {key!r}")
    for key, v in st.items():
        want = _STUDY_KEYS[key]
        if want is int:
            _count(v, where, f"[study] {key}", *((1, MAX_SAMPLES) if key == "samples" else (0,)))
        elif want is float and not _number(v):
            raise StudyError(f"{where}: [study] {key} must be a finite number, got {v!r}")
        elif want not in (int, float) and not isinstance(v, want):
            raise StudyError(f"{where}: [study] {key} must be {want.__name__}, got {v!r}")
    controllers = tuple(st.get("controllers", ["lq", "lm", "lmt", "mpc"]))
    for c in controllers:
        if c not in ("lq", "lm", "lmt", "mpc"):
            raise StudyError(f"{where}: [study] controllers: unknown controller {c!r} (known: lq, lm, lmt, mpc)")
    if not {"lq", "lm", "lmt"} <= set(controllers) or len(set(controllers)) != len(controllers):
        raise StudyError(f"{where}: [study] controllers must include lq, lm and lmt once each, got {list(controllers)}")
    early = float(st.get("early_onset_fraction", 0.25))
    if not 0 < early < 1:
        raise StudyError(f"{where}: [study] early_onset_fraction must be in (0, 1), got {early}")
    mg = data.get("margin", {})
    for key in sorted(set(mg) - set(_MARGIN_KEYS)):
        raise StudyError(f"{where}: unknown key {key!r} in [margin] (known: {sorted(_MARGIN_KEYS)})")
    margin = {
        "steps": _count(mg.get("bisection_steps", 6), where, "[margin] bisection_steps", 0, MAX_BISECTION_STEPS),
        "start": mg.get("start", 0.1),
        "cap": mg.get("cap", 12.8),
    }
    if not (_number(margin["start"]) and _number(margin["cap"]) and 0 < margin["start"] <= margin["cap"]):
        raise StudyError(
            f"{where}: [margin] needs 0 < start <= cap, got start = {margin['start']!r}, cap = {margin['cap']!r}"
        )
    base = st.get("base", "lmt-late")
    try:
        base_data = scenario_data(base)
        base_config = scenario_from_dict(base_data, str(base)).controller_config
    except ScenarioError as exc:
        if isinstance(exc, InputError):
            raise StudyInputError(f"{where}: [study] base: {exc}", exc.argument, exc.bound) from None
        raise StudyError(f"{where}: [study] base: {exc}") from None
    nq = base_config.nu
    joints = tuple(f"q{i}_{end}" for end in ("start", "end") for i in range(1, nq + 1))
    sampled = {**_SAMPLED, "trajectory": joints + ("duration", "t_start")}
    required = {**_REQUIRED, "trajectory": joints + ("duration",)}
    dists: dict[str, dict] = {}
    fixed = dict(torque_margin=0.8, max_tries=200)
    for section, allowed in sampled.items():
        table = dict(data.get(section, {}))
        if section == "trajectory":
            for key, want in _TRAJ_FIXED.items():
                if key in table:
                    v = table.pop(key)
                    if want is int:
                        fixed[key] = _count(v, where, f"[trajectory] {key}", 1, MAX_TRIES)
                    elif not (_number(v) and 0 < v <= 1):
                        raise StudyError(f"{where}: [trajectory] {key} must be in (0, 1], got {v!r}")
                    else:
                        fixed[key] = float(v)
        for key in sorted(set(table) - set(allowed)):
            raise StudyError(f"{where}: unknown key {key!r} in [{section}] (known: {sorted(allowed)})")
        for key in required.get(section, ()):
            if key not in table:
                raise StudyError(f"{where}: [{section}] needs {key!r} (the base's arm has {nq} joints)")
        merged = {**_DEFAULTS.get(section, {}), **table}
        dists[section] = {k: _check_dist(v, where, f"[{section}] {k}") for k, v in sorted(merged.items())}
    for v in _values(dists["disturbance"]["channel"]):
        if v not in CHANNELS:
            raise StudyError(f"{where}: [disturbance] channel: {v!r} is not one of {list(CHANNELS)}")
    for key in ("onset",):
        for v in _values(dists["disturbance"][key]):
            if not (_number(v) and 0 <= v < 1):
                raise StudyError(f"{where}: [disturbance] {key} is a fraction of the motion in [0, 1), got {v!r}")
    for key in ("window", "amplitude_factor"):
        for v in _values(dists["disturbance"][key]):
            if not (_number(v) and v > 0):
                raise StudyError(f"{where}: [disturbance] {key} must be > 0, got {v!r}")
    study = Study(
        name=st["name"],
        source=where,
        samples=st["samples"],
        seed=st.get("seed", 0),
        base=base,
        controllers=controllers,
        early_onset_fraction=early,
        margin=margin,
        torque_margin=fixed["torque_margin"],
        max_tries=fixed["max_tries"],
        distributions=dists,
        description=st.get("description", ""),
        base_data=base_data,
        nq=nq,
        u_max=tuple(base_config.u_max.tolist()),
    )
    _check_extremes(study)
    return study


def _values(spec) -> list:
    """The values a spec can take at its ends (for range checks)."""
    if not isinstance(spec, dict):
        return [spec]
    kind, arg = next(iter(spec.items()))
    return list(arg)


def _check_extremes(study: Study) -> None:
    """Build the scenario at every end of every distribution (each choice,
    each bound; one key at a time from the first sample's values), so a bad
    [controller] or [plant] value fails at load time with the file's name,
    not in a worker."""
    rng = np.random.default_rng([study.seed, 0])
    first = {s: {k: _draw(v, rng) for k, v in d.items()} for s, d in study.distributions.items()}
    variants = [first]
    for section, d in study.distributions.items():
        for key, spec in d.items():
            for v in _values(spec) if isinstance(spec, dict) else ():
                variants.append({**first, section: {**first[section], key: copy.deepcopy(v)}})
    for values in variants:
        try:
            scenario_from_dict(_scenario(study, values), study.source)
        except (ScenarioError, ValueError, TypeError) as exc:
            message = f"{study.source}: a sampled scenario is not valid: {exc}"
            if isinstance(exc, InputError):
                raise StudyInputError(message, exc.argument, exc.bound) from None
            raise StudyError(message) from None


def _scenario(study: Study, v: dict) -> dict:
    """The scenario data (TOML form) of one sample's drawn values ``v``."""
    data = copy.deepcopy(study.base_data)
    tr, di = v["trajectory"], v["disturbance"]
    t0, T = float(tr["t_start"]), float(tr["duration"])
    data["trajectory"] = {
        "kind": "quintic",
        "q_start": [tr[f"q{i}_start"] for i in range(1, study.nq + 1)],
        "q_end": [tr[f"q{i}_end"] for i in range(1, study.nq + 1)],
        "t_start": t0,
        "duration": T,
    }
    t_on = round(t0 + di["onset"] * T, 9)
    t_off = round(t_on + di["window"], 9)
    n = 2 * study.nq if di["channel"] == "state" else study.nq
    data["disturbance"] = {"channel": di["channel"], "t_on": t_on, "t_off": t_off, "amplitude": [0.0] * n}
    settle = float(data.get("stability", {}).get("settle_time", 1.0))
    data["scenario"]["duration"] = round(max(t0 + T + 1.0, t_off + settle + 0.5), 9)
    data["controller"] = {**data.get("controller", {}), **v["controller"]}
    if v["plant"]:
        data["plant"] = {**data.get("plant", {}), **v["plant"]}
    return data


def draw_sample(study: Study, i: int, arm) -> dict:
    """Sample ``i``: its drawn values (``free``), the tries its plan took and
    its scenario data.

    Parameters
    ----------
    arm : robotmpc.Arm
        The base scenario's arm, for the plan's nominal torques.

    Raises
    ------
    StudyError
        No plan within the torque margin in ``max_tries`` draws.
    """
    from ..sim.trajectory import nominal
    from .scenarios import scenario_from_dict as build

    rng = np.random.default_rng([study.seed, i])
    d = study.distributions
    u_max = np.asarray(study.u_max, float)
    for tries in range(1, study.max_tries + 1):  # noqa: B007 (the count is returned)
        traj = {k: _draw(spec, rng) for k, spec in d["trajectory"].items()}
        probe = _scenario(
            study,
            {
                "trajectory": traj,
                "disturbance": {"channel": "state", "onset": 0.0, "window": 0.2},
                "controller": {},
                "plant": {},
            },
        )
        sc = build(probe, study.source)
        steps = int(round((traj["t_start"] + traj["duration"]) / arm.dt)) + 1
        u = nominal(arm, sc.trajectory, steps).u
        if np.all(np.abs(u) <= study.torque_margin * u_max):
            break
    else:
        raise StudyError(
            f"{study.source}: sample {i}: no plan within {study.torque_margin:g} of the torque limits "
            f"in {study.max_tries} draws ([trajectory] max_tries, torque_margin)"
        )
    values = {"trajectory": traj}
    for section in ("disturbance", "controller", "plant"):
        values[section] = {k: _draw(spec, rng) for k, spec in d[section].items()}
    free = {
        **traj,
        **values["disturbance"],
        **values["controller"],
        **{f"plant.{k}": x for k, x in values["plant"].items()},
    }
    return {"free": free, "tries": tries, "scenario": _scenario(study, values)}
