"""Run a scenario and write its record (schema ``robotmpc.run/1``)."""

from __future__ import annotations

import contextlib
import contextvars
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control import CONTROLLERS, CycleLinearAlgebra
from ..native.arm import Arm
from ..runtime import files
from ..sim.plants import Plant, make_plant
from ..sim.simulation import RunResult, simulate
from .scenarios import Scenario

RUN_SCHEMA = "robotmpc.run/1"


def make_controller(
    name: str, scenario: Scenario, arm: Arm, linalg: CycleLinearAlgebra | None = None, backend: str | None = None
):
    """The controller ``name`` configured as the scenario says, on the
    scenario's backend (or ``backend``): wrapped in
    `robotmpc.control.OffsetFree` when ``controller_config.offset_free``
    is set, the plain controller otherwise (the full-MPC peer too; it has no
    state bounds). With backend "c" and no C cycle built for the arm and the
    config's layout (``make codegen`` builds the paper's), the run warns
    (RuntimeWarning, with how to build it) and uses the Python pipeline,
    which gives the same answers; the run record's ``config.backend`` says
    which ran."""
    cfg = scenario.controller_config
    backend = backend or scenario.backend
    if name == "mpc":
        from ..control.mpc import MPC  # the full-MPC peer (benchmark issue)

        cls = MPC
    else:
        try:
            cls = CONTROLLERS[name]
        except KeyError:
            raise ValueError(f"unknown controller {name!r}; known: {sorted(CONTROLLERS) + ['mpc']}") from None
    ctrl = cls(cfg, arm=arm, linalg=linalg, backend=backend)  # warns and runs Python when no C cycle is built
    if cfg.offset_free:
        from ..control.offset_free import OffsetFree

        return OffsetFree(ctrl, arm=arm)
    return ctrl


@dataclass(frozen=True)
class PreparedRun:
    """What a run needs, loaded: the compiled arm, the plant and the
    controller (`prepare_run`); `run_prepared` runs it."""

    scenario: Scenario
    arm: Arm
    plant: Plant
    controller: object


def prepare_run(
    scenario: Scenario,
    arm: Arm | None = None,
    linalg: CycleLinearAlgebra | None = None,
    controller: str | None = None,
    plant: Plant | None = None,
) -> PreparedRun:
    """Load everything a run of ``scenario`` needs -- building any compiled
    library on first use (`robotmpc.native.locate.load_or_build`) -- so that
    the run itself compiles nothing: time `run_prepared`, not this.

    Parameters
    ----------
    scenario : Scenario
    arm : Arm, optional
        The compiled ``[arm]`` model (loaded if omitted).
    linalg : CycleLinearAlgebra, optional
        Shared between runs to save loading it again.
    controller : str, optional
        Instead of the scenario's controller.
    plant : Plant, optional
        A plant already built for ``scenario.plant`` (reuse it across runs:
        building a MuJoCo model or loading a mismatched arm costs time); by
        default `make_plant` builds it.

    Returns
    -------
    PreparedRun
    """
    arm = arm if arm is not None else Arm(scenario.arm)
    if arm.params != scenario.arm:
        raise ValueError("the arm's parameters differ from the scenario's [arm]")
    if plant is None:
        plant = make_plant(scenario.plant, scenario.arm, arm=arm, urdf=scenario.urdf)
    elif plant.spec != scenario.plant:
        raise ValueError("the plant was built for another [plant] section than the scenario's")
    ctrl = make_controller(controller or scenario.controller, scenario, arm, linalg)
    return PreparedRun(scenario, arm, plant, ctrl)


# Callbacks told of each finished run (`each_run`), innermost last.
_EACH_RUN: contextvars.ContextVar = contextvars.ContextVar("robotmpc_each_run", default=())


@contextlib.contextmanager
def each_run(callback: Callable[[RunResult], None]) -> Iterator[None]:
    """``with each_run(f):``: ``f(result)`` after every run `run_prepared`
    (and so `run_scenario`) finishes in this thread meanwhile -- to count
    the runs of a study that draws no progress bar of its own.

    Parameters
    ----------
    callback : callable
        Called with each run's `RunResult`.
    """
    token = _EACH_RUN.set((*_EACH_RUN.get(), callback))
    try:
        yield
    finally:
        _EACH_RUN.reset(token)


def run_prepared(prepared: PreparedRun) -> RunResult:
    """Simulate a run `prepare_run` loaded.

    Parameters
    ----------
    prepared : PreparedRun
    """
    sc = prepared.scenario
    result = simulate(
        prepared.arm,
        prepared.controller,
        sc.trajectory,
        sc.disturbance,
        sc.duration,
        sc.stability,
        prepared.plant,
        sc.supervisor,
    )
    for callback in _EACH_RUN.get():
        callback(result)
    return result


def run_scenario(
    scenario: Scenario,
    arm: Arm | None = None,
    linalg: CycleLinearAlgebra | None = None,
    controller: str | None = None,
    plant: Plant | None = None,
) -> RunResult:
    """Simulate ``scenario`` (optionally with another controller):
    `prepare_run`, then `run_prepared`.

    Parameters
    ----------
    scenario : Scenario
    arm : Arm, optional
        The compiled ``[arm]`` model (loaded if omitted).
    linalg : CycleLinearAlgebra, optional
        Shared between runs to save loading it again.
    controller : str, optional
        Instead of the scenario's controller.
    plant : Plant, optional
        A plant already built for ``scenario.plant`` (reuse it across runs:
        building a MuJoCo model or loading a mismatched arm costs time); by
        default `make_plant` builds it.
    """
    return run_prepared(prepare_run(scenario, arm, linalg, controller, plant))


def run_record(scenario: Scenario, result: RunResult, controller: str | None = None) -> dict:
    """The JSON-ready record of one run (keys are the schema; keep them)."""
    cfg = scenario.controller_config
    tr = result.trace
    return {
        "schema": RUN_SCHEMA,
        "scenario": scenario.name,
        "figure": scenario.figure,
        "robot": getattr(scenario.arm, "name", "paper"),
        "joints": list(getattr(scenario.arm, "joint_names", ("q1", "q2"))),
        "config": {
            "controller": controller or scenario.controller,
            "backend": result.backend or "python",
            "dt": scenario.arm.dt,
            "horizon": cfg.horizon,
            "Q": cfg.Q.tolist(),
            "R": cfg.R.tolist(),
            "u_max": cfg.u_max.tolist(),
            "ml_factor": cfg.ml_factor,
            "policy": cfg.policy.value,
            "rollout_scope": cfg.rollout_scope.value,
            "deadline_us": cfg.deadline_us,
            "deadline_clock": cfg.deadline_clock,
            "supervisor": scenario.supervisor.to_dict(),
            "arm": scenario.arm.to_dict(),
            "plant": result.plant if result.plant is not None else {"spec": scenario.plant.to_dict()},
            "trajectory": scenario.trajectory.to_dict(),
            "disturbance": scenario.disturbance.to_dict(),
            "stability": scenario.stability.to_dict(),
            "duration": scenario.duration,
        },
        "summary": result.summary.to_dict(),
        "trace": {
            "t": tr.t.tolist(),
            "x": tr.x.tolist(),
            "x_nominal": tr.x_nominal.tolist(),
            "u": tr.u.tolist(),
            "u_nominal": tr.u_nominal.tolist(),
            "u_command": tr.u_command.tolist(),
            "alpha": tr.alpha.tolist(),
            "beta": tr.beta.tolist(),
            "status": list(tr.status),
            "cycle_us": (tr.cycle_ns / 1e3).round(3).tolist(),
            **({} if tr.torque_offset is None else {"torque_offset": tr.torque_offset.tolist()}),
        },
    }


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _array(what: str, v, shape: tuple) -> str | None:
    """What is wrong with ``v`` as a numeric array of ``shape`` (None: any length), or None."""
    try:
        a = np.asarray(v)
    except ValueError:  # ragged
        return f"{what} has rows of different lengths"
    if a.dtype.kind not in "iuf":
        return f"{what} must hold only numbers" if isinstance(v, list) else f"{what} must be numbers, got {v!r:.40}"
    if a.ndim != len(shape) or any(n is not None and a.shape[i] != n for i, n in enumerate(shape)):
        want = " x ".join("n" if n is None else str(n) for n in shape)
        return f"{what} has shape {' x '.join(map(str, a.shape)) or 'scalar'}, expected {want}"
    return None


def _record_problem(record) -> str | None:
    """The first thing wrong with ``record`` as a run record for `robotmpc.experiments.figures.plot_run`, or None."""
    if not isinstance(record, dict) or record.get("schema") != RUN_SCHEMA:
        return f"not a run record (schema {RUN_SCHEMA}, from robotmpc simulate --out)"
    for key in ("scenario", "config", "summary", "trace"):
        if key not in record:
            return f"the key {key!r} is missing"
    for key in ("config", "summary", "trace"):
        if not isinstance(record[key], dict):
            return f"{key} must be an object, got {type(record[key]).__name__}"
    cfg, summ, tr = record["config"], record["summary"], record["trace"]
    for sect, keys in (
        ("config", ("controller", "u_max", "disturbance")),
        ("summary", ("stable", "J", "saturated_steps")),
        ("trace", ("t", "x", "x_nominal", "u", "u_nominal", "alpha", "beta")),
    ):
        for key in keys:
            if key not in record[sect]:
                return f"the key {sect}.{key} is missing"
    if not isinstance(cfg["controller"], str):
        return f"config.controller must be a string, got {type(cfg['controller']).__name__}"
    d = cfg["disturbance"]
    if not isinstance(d, dict):
        return f"config.disturbance must be an object, got {type(d).__name__}"
    for key in ("channel", "t_on", "t_off"):
        if key not in d:
            return f"the key config.disturbance.{key} is missing"
    if not _number(d["t_on"]) or not _number(d["t_off"]):
        return "config.disturbance.t_on and t_off must be numbers"
    if not isinstance(summ["stable"], bool):
        return f"summary.stable must be true or false, got {summ['stable']!r}"
    for key in ("J", "saturated_steps"):
        if not _number(summ[key]):
            return f"summary.{key} must be a number, got {summ[key]!r}"
    problem = _array("config.u_max", cfg["u_max"], (None,))
    if problem:
        return problem
    nq = len(cfg["u_max"])
    if nq < 1:
        return "config.u_max is empty"
    n = None
    for key, cols in (
        ("t", ()),
        ("x", (2 * nq,)),
        ("x_nominal", (2 * nq,)),
        ("u", (nq,)),
        ("u_nominal", (nq,)),
        ("alpha", ()),
        ("beta", ()),
    ):
        problem = _array(f"trace.{key}", tr[key], (n,) + cols)
        if problem:
            return problem + ("" if n is None else f" (trace.t has {n} samples)")
        n = len(tr["t"]) if n is None else n
    if n == 0:
        return "the trace is empty"
    return None


def check_run_record(record, source: str | Path = "run record") -> None:
    """Check that ``record`` is a ``robotmpc.run/1`` record that can be drawn.

    Parameters
    ----------
    record : object
        The parsed JSON (see `run_record`).
    source : str or path, optional
        The file it came from, named in the error.

    Raises
    ------
    ValueError
        Naming ``source`` and the first thing wrong (a missing key, a wrong
        type, a trace whose arrays disagree in length or width).
    """
    problem = _record_problem(record)
    if problem is not None:
        raise ValueError(f"{source}: {problem}")


def write_json(path: str | Path, data: dict) -> Path:
    """Write ``data`` as indented JSON (no NaN), whole or not at all.

    Parameters
    ----------
    path : str or path
        The output file (`robotmpc.runtime.files.write_text`'s rules).
    data : dict
        JSON-ready, numpy scalars and arrays allowed.

    Returns
    -------
    Path
        ``path``.
    """
    return files.write_text(path, json.dumps(data, indent=1, allow_nan=False, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")
