"""What a worker runs: margin bisections and study samples, on cached models.

`run_task` is the one task function the executors (`robotmpc.runtime.executors`)
call; a task is plain data (its ``kind`` says which runner takes it) and so
is its result. A scenario travels as the dict a scenario file's TOML parses
to (`robotmpc.experiments.scenarios.scenario_from_dict` reads it in the worker), so a
task is readable, storable and the same on every executor. `check_result`
says what a result can hold; a resumed run (`robotmpc.runtime.taskstore`) checks
every stored result with it.

Each worker process builds its compiled arm, linear algebra, plants and
controllers once, on first use, and reuses them across tasks (a controller
is reset before every run, and a reset controller is a fresh one bit for
bit), so a task costs its runs, not its set-up.

Margins: the largest rejected amplitude ``a`` of the disturbance
``d = a * shape`` (see `channel_shape`) is found by `largest_rejected`:
the run at ``a = 0`` first, then doubling from a start until a run is not
stable (or the cap, which gives a censored margin), then bisection. A
bisection finds *a* stability boundary; where stability is not monotone in
``a`` the margin is the boundary the bracket led to (the sweep's grid shows
such cases on the paper's windows).
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable

from ..sim.outcome import VERDICTS
from .scenarios import scenario_from_dict

CHANNELS = ("state", "torque")
# Bisection steps of a margin (a closed-loop run each), bounded where a map or
# a study reads them: after 40 steps the bracket is 1e-12 of the first one,
# far finer than any run resolves.
MAX_BISECTION_STEPS = 40
CHANNEL_UNITS = {
    "state": "rad/s per period on every joint's velocity: d = a [0, 1, 0, 1, ...]",
    "torque": "fraction of the torque limits: d = a u_max [N m]",
}


def channel_shape(channel: str, u_max) -> tuple[float, ...]:
    """The disturbance direction whose multiples a margin measures.

    ``state``: ``[0, 1, 0, 1]`` (a velocity kick on both joints each period,
    the paper's; ``[0, 1] * n`` on an arm of n joints); ``torque``: ``u_max`` (so ``a`` is the fraction of each
    joint's torque limit).
    """
    if channel == "state":
        return (0.0, 1.0) * len(u_max)
    if channel == "torque":
        return tuple(float(v) for v in u_max)
    raise ValueError(f"margin channel must be one of {CHANNELS}, got {channel!r}")


def largest_rejected(stable_at: Callable[[float], bool], start: float, cap: float, steps: int) -> dict:
    """The largest amplitude at which ``stable_at`` holds, by doubling and bisection.

    Parameters
    ----------
    stable_at : callable
        ``stable_at(a) -> bool`` (one closed-loop run).
    start : float
        First amplitude tried after 0 (> 0).
    cap : float
        Largest amplitude tried; stable there means a censored margin.
    steps : int
        Bisection steps after the bracket (the bracket shrinks 2**steps).

    Returns
    -------
    dict
        ``margin`` (the largest stable amplitude found; 0 when the run at 0
        is not stable), ``bracket`` [stable, unstable] (unstable None when
        censored), ``censored``, ``stable_at_zero`` and ``runs``.
    """
    if not (0 < start <= cap) or steps < 0:
        raise ValueError(f"need 0 < start <= cap and steps >= 0, got start={start}, cap={cap}, steps={steps}")
    runs = 1
    if not stable_at(0.0):
        return {"margin": 0.0, "bracket": [0.0, 0.0], "censored": False, "stable_at_zero": False, "runs": runs}
    lo, hi = 0.0, start
    while True:
        runs += 1
        if not stable_at(hi):
            break
        lo = hi
        if hi >= cap:
            return {"margin": lo, "bracket": [lo, None], "censored": True, "stable_at_zero": True, "runs": runs}
        hi = min(2.0 * hi, cap)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        runs += 1
        if stable_at(mid):
            lo = mid
        else:
            hi = mid
    return {"margin": lo, "bracket": [lo, hi], "censored": False, "stable_at_zero": True, "runs": runs}


class _Worker:
    """One process's models, built on first use (see the module docstring)."""

    def __init__(self):
        self.arms, self.plants, self.controllers = {}, {}, {}
        self.linalg = {}  # per state size

    def run(self, data: dict, controller: str, where: str):
        from ..control import CycleLinearAlgebra
        from ..native.arm import Arm
        from ..sim.plants import make_plant
        from ..sim.simulation import simulate
        from .runs import make_controller

        sc = scenario_from_dict(data, where)
        # The arm: the paper arm's [arm] parameters, or a [robot] (its own model).
        arm_key = _key({"arm": data.get("arm", {}), "robot": data.get("robot", {})})
        arm = self.arms.get(arm_key)
        if arm is None:
            arm = self.arms[arm_key] = Arm(sc.arm)
        linalg = self.linalg.get(arm.nx)
        if linalg is None:
            linalg = self.linalg[arm.nx] = CycleLinearAlgebra(nx=arm.nx, nu=arm.nu)
        plant_key = (arm_key, _key(data.get("plant", {})))
        plant = self.plants.get(plant_key)
        if plant is None:
            plant = self.plants[plant_key] = make_plant(sc.plant, sc.arm, arm=arm, urdf=sc.urdf)
        ctrl_key = (controller, arm_key, _key(data.get("controller", {})))
        ctrl = self.controllers.get(ctrl_key)
        if ctrl is None:
            with warnings.catch_warnings():
                # A layout without a C cycle runs on the Python pipeline; the result says which ran.
                warnings.simplefilter("ignore", RuntimeWarning)
                ctrl = self.controllers[ctrl_key] = make_controller(controller, sc, arm, linalg)
        return simulate(arm, ctrl, sc.trajectory, sc.disturbance, sc.duration, sc.stability, plant, sc.supervisor)


_WORKER: _Worker | None = None


def _worker() -> _Worker:
    global _WORKER
    if _WORKER is None:
        _WORKER = _Worker()
    return _WORKER


def _key(table: dict) -> str:
    return json.dumps(table, sort_keys=True)


def _finite(v):
    return v if isinstance(v, (int, float)) and math.isfinite(v) else None


def _with_amplitude(data: dict, amplitude: list[float]) -> dict:
    out = dict(data)
    out["disturbance"] = dict(data["disturbance"], amplitude=list(amplitude))
    return out


def run_summary(result) -> dict:
    """What a study keeps of a run (plain data; non-finite numbers as None)."""
    s = result.summary
    return {
        "verdict": s.verdict,
        "stable": bool(s.stable),
        "J": _finite(s.J),
        "max_tracking_error": _finite(s.max_tracking_error),
        "saturated_steps": s.saturated_steps,
        "infeasible_steps": s.infeasible_steps,
        "backend": result.backend or "python",
    }


def _margin(task: dict, data: dict, controller: str) -> dict:
    shape = task["shape"]
    m = task["margin"]
    worker = _worker()

    def stable_at(a: float) -> bool:
        res = worker.run(_with_amplitude(data, [a * s for s in shape]), controller, f"task {task['id']}")
        return bool(res.summary.stable)

    return largest_rejected(stable_at, m["start"], m["cap"], m["steps"])


def _margin_task(task: dict) -> dict:
    return _margin(task, task["scenario"], task["controller"])


def _sample_task(task: dict) -> dict:
    """LQ's margin for the sample's configuration, then every controller at
    ``amplitude_factor`` times it."""
    data = task["scenario"]
    lq = _margin(task, data, "lq")
    out = {"lq_margin": lq, "amplitude": None, "runs": {}}
    if lq["margin"] <= 0.0:
        return out  # LQ does not track this plan undisturbed: the sample is void
    a = task["amplitude_factor"] * lq["margin"]
    out["amplitude"] = a
    run_data = _with_amplitude(data, [a * s for s in task["shape"]])
    for name in task["controllers"]:
        out["runs"][name] = run_summary(_worker().run(run_data, name, f"task {task['id']}"))
    return out


_RUNNERS = {"margin": _margin_task, "sample": _sample_task}


def run_task(task: dict) -> dict:
    """The task function of the executors: ``task["kind"]`` picks the runner.

    Parameters
    ----------
    task : dict
        A margin or sample task (`robotmpc.experiments.margin_map`, `robotmpc.experiments.study`).

    Returns
    -------
    dict
        Its result (plain data; `check_result` says what it holds).
    """
    try:
        runner = _RUNNERS[task["kind"]]
    except KeyError:
        raise ValueError(
            f"task {task.get('id')}: unknown kind {task.get('kind')!r} (known: {sorted(_RUNNERS)})"
        ) from None
    return runner(task)


# ------------------------------------------------------------------ stored results
# A result read back from disk (robotmpc.runtime.taskstore) is checked against what
# its runner can return: the keys, the types and how the values hang together.
_MARGIN_KEYS = ("bracket", "censored", "margin", "runs", "stable_at_zero")
_RUN_KEYS = ("J", "backend", "infeasible_steps", "max_tracking_error", "saturated_steps", "stable", "verdict")


class ResultError(ValueError):
    """A stored result its task cannot have (see `check_result`)."""


def _real(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _keys(what: str, d, keys) -> None:
    if not isinstance(d, dict) or tuple(sorted(d)) != keys:
        got = sorted(d) if isinstance(d, dict) else type(d).__name__
        raise ResultError(f"{what} has keys {got}, expected {list(keys)}")


def _check_margin(what: str, r, m: dict) -> None:
    """``r`` is a result of `largest_rejected` with ``m``'s start, cap and steps."""
    _keys(what, r, _MARGIN_KEYS)
    margin, bracket, censored, at_zero, runs = (
        r[k] for k in ("margin", "bracket", "censored", "stable_at_zero", "runs")
    )
    if not (isinstance(bracket, list) and len(bracket) == 2 and _real(bracket[0])):
        raise ResultError(f"{what}: bracket must be [stable, unstable], got {bracket!r}")
    if not (isinstance(censored, bool) and isinstance(at_zero, bool) and _count(runs) and runs >= 1):
        raise ResultError(f"{what}: censored and stable_at_zero must be booleans, runs a count >= 1")
    lo, hi = bracket
    if not (_real(margin) and margin == lo and 0.0 <= lo <= m["cap"]):
        raise ResultError(f"{what}: margin {margin!r} is not the bracket's stable end in [0, cap]")
    if not at_zero:
        if (margin, hi, censored, runs) != (0.0, 0.0, False, 1):
            raise ResultError(f"{what}: a run unstable at 0 has margin 0, bracket [0, 0], one run")
    elif censored:
        if hi is not None or margin != m["cap"]:
            raise ResultError(f"{what}: a censored margin is the cap with no unstable end")
    elif not (_real(hi) and lo <= hi <= m["cap"] and runs >= 2 + m["steps"]):
        raise ResultError(f"{what}: bracket {bracket!r} with {runs} runs is not a bisected one")


def _check_run(what: str, s) -> None:
    """``s`` is a `run_summary`."""
    _keys(what, s, _RUN_KEYS)
    if s["verdict"] not in VERDICTS or s["stable"] is not (s["verdict"] == "stable"):
        raise ResultError(f"{what}: verdict {s['verdict']!r} and stable {s['stable']!r} disagree")
    for key in ("J", "max_tracking_error"):
        if s[key] is not None and not (_real(s[key]) and s[key] >= 0):
            raise ResultError(f"{what}: {key} must be a number >= 0 or null, got {s[key]!r}")
    if not (_count(s["saturated_steps"]) and _count(s["infeasible_steps"]) and isinstance(s["backend"], str)):
        raise ResultError(f"{what}: step counts must be counts >= 0 and the backend a name")


def _check_sample(task: dict, r) -> None:
    _keys("the sample", r, ("amplitude", "lq_margin", "runs"))
    _check_margin("lq_margin", r["lq_margin"], task["margin"])
    margin = r["lq_margin"]["margin"]
    if margin <= 0.0:
        if r["amplitude"] is not None or r["runs"] != {}:
            raise ResultError("a void sample (LQ margin 0) has no amplitude and no runs")
        return
    if r["amplitude"] != task["amplitude_factor"] * margin:
        raise ResultError(f"amplitude {r['amplitude']!r} is not amplitude_factor x the LQ margin")
    if not isinstance(r["runs"], dict) or sorted(r["runs"]) != sorted(task["controllers"]):
        raise ResultError(f"the runs must be those of {task['controllers']}")
    for name, s in r["runs"].items():
        _check_run(f"runs.{name}", s)


def check_result(task: dict, result) -> None:
    """Raise `ResultError` unless ``result`` is one ``task``'s runner can return.

    The check a resumed run applies to every stored record
    (`robotmpc.runtime.taskstore.TaskStore`): the result's keys and types, and that
    its values agree with each other and with the task (a margin is its
    bracket's stable end within the cap; a verdict and ``stable`` say the
    same; a sample ran every controller at its factor of LQ's margin).

    Parameters
    ----------
    task : dict
        A margin or sample task (as asked for now).
    result : object
        What a record holds as its result.

    Raises
    ------
    ResultError
        Naming what is wrong.
    """
    if task.get("kind") == "margin":
        _check_margin("the margin", result, task["margin"])
    elif task.get("kind") == "sample":
        _check_sample(task, result)
    else:
        raise ResultError(f"unknown task kind {task.get('kind')!r} (known: {sorted(_RUNNERS)})")
