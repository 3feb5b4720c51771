"""Run a scenario and write its record (schema ``robotmpc.run/1``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import files
from .arm import Arm
from .controllers import CONTROLLERS, CycleLinearAlgebra
from .plants import Plant, make_plant
from .scenarios import Scenario
from .simulation import RunResult, simulate

RUN_SCHEMA = "robotmpc.run/1"


def make_controller(
    name: str, scenario: Scenario, arm: Arm, linalg: CycleLinearAlgebra | None = None, backend: str | None = None
):
    """The controller ``name`` configured as the scenario says, on the
    scenario's backend (or ``backend``): wrapped in
    `robotmpc.controllers.OffsetFree` when ``controller_config.offset_free``
    is set, the plain controller otherwise (the full-MPC peer too; it has no
    state bounds). With backend "c" and no C cycle built for the arm and the
    config's layout (``make codegen`` builds the paper's), the run warns
    (RuntimeWarning, with how to build it) and uses the Python pipeline,
    which gives the same answers; the run record's ``config.backend`` says
    which ran."""
    cfg = scenario.controller_config
    backend = backend or scenario.backend
    if name == "mpc":
        from .controllers.mpc import MPC  # the full-MPC peer (benchmark issue)

        cls = MPC
    else:
        try:
            cls = CONTROLLERS[name]
        except KeyError:
            raise ValueError(f"unknown controller {name!r}; known: {sorted(CONTROLLERS) + ['mpc']}") from None
    ctrl = cls(cfg, arm=arm, linalg=linalg, backend=backend)  # warns and runs Python when no C cycle is built
    if cfg.offset_free:
        from .controllers.offset_free import OffsetFree

        return OffsetFree(ctrl, arm=arm)
    return ctrl


def run_scenario(
    scenario: Scenario,
    arm: Arm | None = None,
    linalg: CycleLinearAlgebra | None = None,
    controller: str | None = None,
    plant: Plant | None = None,
) -> RunResult:
    """Simulate ``scenario`` (optionally with another controller).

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
    arm = arm if arm is not None else Arm(scenario.arm)
    if arm.params != scenario.arm:
        raise ValueError("the arm's parameters differ from the scenario's [arm]")
    if plant is None:
        plant = make_plant(scenario.plant, scenario.arm, arm=arm)
    elif plant.spec != scenario.plant:
        raise ValueError("the plant was built for another [plant] section than the scenario's")
    ctrl = make_controller(controller or scenario.controller, scenario, arm, linalg)
    return simulate(
        arm,
        ctrl,
        scenario.trajectory,
        scenario.disturbance,
        scenario.duration,
        scenario.stability,
        plant,
        scenario.supervisor,
    )


def run_record(scenario: Scenario, result: RunResult, controller: str | None = None) -> dict:
    """The JSON-ready record of one run (keys are the schema; keep them)."""
    cfg = scenario.controller_config
    tr = result.trace
    return {
        "schema": RUN_SCHEMA,
        "scenario": scenario.name,
        "figure": scenario.figure,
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


def write_json(path: str | Path, data: dict) -> Path:
    return files.write_text(path, json.dumps(data, indent=1, allow_nan=False, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")
