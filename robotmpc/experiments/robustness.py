"""The robustness study: the controllers on plants they were not designed for.

Beside the paper's claims, `robotmpc reproduce` runs LQ, LM, LMT and the full
MPC, each with and without offset-free tracking
(`robotmpc.control.offset_free`), on mismatched plants (`CASES`: payloads,
link-2 mass errors, joint friction, measurement noise, an actuation delay),
undisturbed and under the paper's late and early disturbances. The
controller keeps the nominal ``[arm]`` model throughout; only the plant
changes. Two follow-up questions are answered by bisection:

- the largest payload each controller tracks within ``bound`` (0.02 rad)
  over the whole undisturbed run (`largest_tracked_payload`);
- the largest late-window disturbance each controller rejects with a 1 kg
  payload, without and with the estimator, beside the ideal any estimator
  can reach: the payload known exactly, lumped into link 2 of both the
  controller's model and the plant (`payload_rejection`).

Every run is a plain `run_scenario` call; plants are built once per case
and reused (`Plant.reset` starts each run afresh).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..native.arm import Arm
from ..native.manifest import GeneratedCodeError
from ..runtime.console import progress as progress_bar
from ..sim.disturbance import Disturbance
from ..sim.outcome import tracking_error
from ..sim.plants import PlantSpec, lumped_payload, make_plant
from .runs import run_scenario
from .scenarios import Scenario
from .sweep import sweep

SCHEMA = "robotmpc.robustness/1"
CONTROLLERS = ("lq", "lm", "lmt", "mpc")
STEADY_WINDOW = 0.5  # s: the steady tracking error is the largest error over the run's last 0.5 s

# name -> (what it models, PlantSpec fields). Friction and noise levels are
# our choices (the paper gives none): Coulomb friction of ~1-2% of each
# joint's torque limit, viscous damping as in the issue, encoder-grade noise
# on the angles and a differentiated-encoder level on the rates.
CASES: dict[str, tuple[str, dict]] = {
    "nominal": ("the plant is the model (MuJoCo)", {}),
    "payload-0.5kg": ("0.5 kg point mass at the tip of link 2", {"payload_kg": 0.5}),
    "payload-1kg": ("1 kg point mass at the tip of link 2", {"payload_kg": 1.0}),
    "payload-2kg": ("2 kg point mass at the tip of link 2", {"payload_kg": 2.0}),
    "m2+20%": ("link 2 mass and inertia +20%", {"m2_scale": 1.2}),
    "m2-20%": ("link 2 mass and inertia -20%", {"m2_scale": 0.8}),
    "friction": (
        "viscous 0.5 N m s/rad and Coulomb 1.0 / 0.3 N m on the joints",
        {"viscous": (0.5, 0.5), "coulomb": (1.0, 0.3)},
    ),
    "noise": (
        "measurement noise 1e-3 rad, 1e-2 rad/s (std, seeded)",
        {"noise_std": (1e-3, 1e-2, 1e-3, 1e-2), "noise_seed": 1},
    ),
    "delay-1": ("one-period actuation delay", {"delay_periods": 1}),
}


def case_spec(name: str, engine: str = "mujoco") -> PlantSpec:
    """The plant of case ``name`` (see `CASES`)."""
    try:
        fields = CASES[name][1]
    except KeyError:
        raise ValueError(f"unknown robustness case {name!r}; known: {list(CASES)}") from None
    return PlantSpec(engine=engine, **fields)


def with_offset_free(scenario: Scenario, on: bool) -> Scenario:
    """``scenario`` with offset-free tracking switched on or off."""
    return dataclasses.replace(
        scenario, controller_config=dataclasses.replace(scenario.controller_config, offset_free=on)
    )


def _row(result, dt: float) -> dict:
    s = result.summary
    t, x, xn = result.trace.t, result.trace.x, result.trace.x_nominal
    last = t >= t[-1] - STEADY_WINDOW + 0.5 * dt if s.steps else np.zeros(0, bool)
    err = tracking_error(x, xn)
    return {
        "J": s.J,
        "verdict": s.verdict,
        "max_tracking_error": s.max_tracking_error,
        "final_tracking_error": s.final_tracking_error,
        "steady_error": float(err[last].max()) if last.any() else float("nan"),
        "saturated_steps": s.saturated_steps,
        "infeasible_steps": s.infeasible_steps,
    }


def study(
    windows: dict[str, Scenario],
    arm: Arm,
    linalg,
    controllers=CONTROLLERS,
    cases=None,
    engine: str = "mujoco",
    progress: bool = True,
) -> dict:
    """Every controller, with and without offset-free tracking, on every case.

    Parameters
    ----------
    windows : dict
        ``{"late": scenario, "early": scenario}``: the disturbed scenarios
        (their trajectory and duration also make the undisturbed run).
    arm : Arm
        The controller's (nominal) model.
    linalg : CycleLinearAlgebra
    controllers : sequence of str
    cases : sequence of str, optional
        Names from `CASES` (all by default).
    engine : {"mujoco", "model"}
        What simulates the plant. ``model`` refuses friction, and needs a
        compiled arm for a payload or a mass error.

    Returns
    -------
    dict
        ``{"rows": [...], "cases": {...}, ...}``; one row per run with the
        case, disturbance, controller, offset_free flag and the run's
        J, verdict, max / final / steady tracking errors [rad].
    """
    cases = list(CASES) if cases is None else list(cases)
    base = next(iter(windows.values()))
    disturbances = {"none": Disturbance(), **{w: sc.disturbance for w, sc in windows.items()}}
    rows = []
    total = len(cases) * len(disturbances) * len(controllers) * 2
    with progress_bar(total, "robustness", progress) as bar:
        for case in cases:
            spec = case_spec(case, engine)
            plant = make_plant(spec, arm.params, arm=arm)
            for dname, dist in disturbances.items():
                sc = dataclasses.replace(windows.get(dname, base), disturbance=dist, plant=spec)
                for ctrl in controllers:
                    for on in (False, True):
                        res = run_scenario(with_offset_free(sc, on), arm, linalg, ctrl, plant=plant)
                        rows.append(
                            {
                                "case": case,
                                "disturbance": dname,
                                "controller": ctrl,
                                "offset_free": on,
                                **_row(res, arm.dt),
                            }
                        )
                        bar.advance(note=f"{case} {dname} {ctrl}{' +of' if on else ''}")
    return {
        "schema": SCHEMA,
        "engine": engine,
        "steady_window": STEADY_WINDOW,
        "cases": {c: {"description": CASES[c][0], "plant": case_spec(c, engine).to_dict()} for c in cases},
        "disturbances": {k: v.to_dict() for k, v in disturbances.items()},
        "rows": rows,
    }


def largest_tracked_payload(
    scenario: Scenario,
    arm: Arm,
    linalg,
    controllers=CONTROLLERS,
    bound: float = 0.02,
    hi: float = 4.0,
    steps: int = 8,
    engine: str = "mujoco",
) -> dict:
    """Largest payload [kg] each controller keeps within ``bound`` [rad] of
    the plan over the whole undisturbed run, without and with offset-free
    tracking: bisection on [0, hi] kg (``hi`` itself is tried first).

    Returns ``{controller: {"off": [lo, hi], "on": [lo, hi]}}``: tracked at
    lo, not at hi (``[hi, None]`` when even ``hi`` is tracked).
    """
    sc = dataclasses.replace(scenario, disturbance=Disturbance())

    def tracks(ctrl, on, mp):
        spec = PlantSpec(engine=engine, payload_kg=mp)
        res = run_scenario(with_offset_free(sc, on).with_plant(spec), arm, linalg, ctrl)
        return res.summary.verdict != "diverged" and res.summary.max_tracking_error <= bound

    out = {}
    for ctrl in controllers:
        out[ctrl] = {}
        for on in (False, True):
            if tracks(ctrl, on, hi):
                out[ctrl]["on" if on else "off"] = [hi, None]
                continue
            lo, top = 0.0, hi
            for _ in range(steps):
                mid = 0.5 * (lo + top)
                lo, top = (mid, top) if tracks(ctrl, on, mid) else (lo, mid)
            out[ctrl]["on" if on else "off"] = [lo, top]
    return {"bound": bound, "disturbance": "none", "resolution_kg": hi / 2**steps, "limits": out}


def ideal_arm(params, payload_kg: float, directory=None) -> Arm:
    """The arm that knows the payload: ``params`` with it lumped into link 2
    (built with `robotmpc.native.model_codegen.build_arm` when no build exists yet), and
    its controllers' C cycle in the paper's layout (built likewise)."""
    from ..native import cycle_codegen, model_codegen  # the generators: only run when a build is missing
    from ..native.manifest import load_library

    lumped = lumped_payload(params, payload_kg)

    def built(load, build):
        try:
            return load()
        except GeneratedCodeError:
            build()
            return load()

    built(
        lambda: load_library(
            cycle_codegen.cycle_prefix(lumped), "cycle", cycle_codegen.cycle_parameters(lumped), directory
        ),
        lambda: cycle_codegen.build_cycle(lumped, directory=directory),
    )
    return built(lambda: Arm(lumped, directory=directory), lambda: model_codegen.build_arm(lumped, directory))


def payload_rejection(
    late: Scenario,
    arm: Arm,
    linalg,
    payload_kg: float = 1.0,
    controllers=("lq", "lmt"),
    grid=None,
    bisection_steps: int = 8,
    engine: str = "mujoco",
    progress: bool = True,
    directory=None,
) -> dict:
    """Largest late-window amplitude each controller rejects with the payload.

    Modes: ``without`` (nominal model, offset-free off), ``with``
    (offset-free on), ``ideal`` (the payload lumped into both the
    controller's model and the plant: what a perfect estimator reaches).
    Each is an amplitude sweep (`robotmpc.experiments.sweep.sweep`) on ``grid``.
    ``directory`` is where the ideal arm is built if it is not yet
    (the default generated-code directory by default).
    """
    grid = np.round(np.arange(0.0, 0.401, 0.05), 4) if grid is None else grid
    spec = PlantSpec(engine=engine, payload_kg=payload_kg)
    lumped_arm = ideal_arm(arm.params, payload_kg, directory)
    modes = {
        "without": (with_offset_free(late, False).with_plant(spec), arm),
        "with": (with_offset_free(late, True).with_plant(spec), arm),
        "ideal": (
            dataclasses.replace(with_offset_free(late, False), arm=lumped_arm.params, plant=PlantSpec()),
            lumped_arm,
        ),
    }
    out = {"payload_kg": payload_kg, "window": [late.disturbance.t_on, late.disturbance.t_off], "modes": {}}
    for mode, (sc, a) in modes.items():
        sw = sweep(
            {"late": sc},
            a,
            linalg,
            controllers=controllers,
            grid=grid,
            bisection_steps=bisection_steps,
            progress=progress,
        )
        w = sw["windows"]["late"]
        out["modes"][mode] = {
            "limits": w["limits"],
            "brackets": w["brackets"],
            "grid": {
                c: {"amplitude": g["amplitude"], "verdict": g["verdict"], "max_tracking_error": g["max_tracking_error"]}
                for c, g in w["grid"].items()
            },
        }
    return out


def robustness_markdown(result: dict) -> str:
    """Tables of the study, the payload limits and the payload rejection."""
    st = result["study"]
    rows = st["rows"]
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    lines = [
        "| case | disturbance | " + " | ".join(f"{c.upper()} | {c.upper()} + offset-free" for c in ctrls) + " |",
        "|---|---|" + "---|---|" * len(ctrls),
    ]
    index = {(r["case"], r["disturbance"], r["controller"], r["offset_free"]): r for r in rows}
    for case in st["cases"]:
        for d in st["disturbances"]:
            cells = []
            for c in ctrls:
                for on in (False, True):
                    r = index.get((case, d, c, on))
                    cells.append("-" if r is None else _cell(r))
            lines.append(f"| {case} | {d} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Each cell: verdict, max tracking error / steady error (largest over the last "
        f"{st['steady_window']:g} s) [rad], J. Plant engine: {st['engine']}; the controllers keep the "
        "nominal model.",
        "",
    ]
    if "payload_limits" in result:
        pl = result["payload_limits"]
        lines += [
            f"Largest payload tracked within {pl['bound']:g} rad over the whole undisturbed run "
            f"(bisection, resolution {pl['resolution_kg']:.3g} kg):",
            "",
            "| controller | without offset-free [kg] | with offset-free [kg] |",
            "|---|---|---|",
        ]
        for c, lim in pl["limits"].items():
            lines.append(f"| {c.upper()} | {_limit(lim['off'])} | {_limit(lim['on'])} |")
        lines.append("")
    if "payload_rejection" in result:
        pr = result["payload_rejection"]
        lines += [
            f"Largest late-window amplitude rejected (stable verdict) with a {pr['payload_kg']:g} kg payload "
            "(a in rad/s per period, d = [0, a, 0, a]):",
            "",
            "| controller | without estimator | with offset-free | ideal (payload known exactly) |",
            "|---|---|---|---|",
        ]
        for c in pr["modes"]["without"]["limits"]:
            lines.append(
                f"| {c.upper()} | "
                + " | ".join(f"{pr['modes'][m]['limits'][c]:.4f}" for m in ("without", "with", "ideal"))
                + " |"
            )
        lines.append("")
    return "\n".join(lines)


def _cell(r: dict) -> str:
    return f"{r['verdict']}, {r['max_tracking_error']:.3g} / {r['steady_error']:.2g}, J {r['J']:.0f}"


def _limit(bracket) -> str:
    lo, hi = bracket
    return f">= {lo:g}" if hi is None else f"{lo:.3f}"
