"""Time a closed-loop run with the model plant and with the MuJoCo plant.

Usage: python benchmarks/plants.py [--repeats 5] [--substeps 16 [32 ...]] [--scenario lmt-late]

The paper scenario (lmt-late by default: 600 control periods) is run with
the ``model`` plant (the generated RK4, 16 substeps) and with the nominal
``mujoco`` plant (`robotmpc.sim.plants.mujoco.MujocoPlant`, the given substeps
per period), interleaved (model, mujoco, model, mujoco, ...) so that machine
noise hits both alike; each run gets a fresh controller built outside the
timed region. Prints per engine the median wall time of a run, its spread
(min - max over the repetitions), the ratio of the medians to the model
plant's, the median (min - max) of the paired ratios (each run over the model
plant's run just before it: robust to slow drifts of the machine's load), and
J (the nominal MuJoCo plant must reproduce the model plant's). A second
table times the plants alone: ``plant.step`` over the (x, u) sequence of the
model plant's run, median over the repetitions, per period.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from robotmpc import Arm
from robotmpc.experiments.runs import make_controller
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.sim.plants import ModelPlant, PlantSpec
from robotmpc.sim.plants.mujoco import DEFAULT_SUBSTEPS, MujocoPlant, mujoco
from robotmpc.sim.simulation import simulate


def _run(sc, arm, plant):
    ctrl = make_controller(sc.controller, sc, arm)
    t0 = time.perf_counter()
    result = simulate(arm, ctrl, sc.trajectory, sc.disturbance, sc.duration, sc.stability, plant=plant)
    return time.perf_counter() - t0, result


def _time_plant(plant, xs, us) -> float:
    t0 = time.perf_counter()
    for x, u in zip(xs, us):
        plant.step(x, u)
    return (time.perf_counter() - t0) / len(xs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--substeps", type=int, nargs="+", default=[DEFAULT_SUBSTEPS])
    ap.add_argument("--scenario", default="lmt-late")
    args = ap.parse_args(argv)
    sc = {s.name: s for s in paper_scenarios()}[args.scenario]
    arm = Arm(sc.arm)
    plants = {"model": lambda: ModelPlant(PlantSpec(), arm.params, arm=arm)}
    for k in args.substeps:
        plants[f"mujoco/{k}"] = lambda k=k: MujocoPlant(PlantSpec(engine="mujoco"), arm.params, substeps=k)
    print(
        f"{args.scenario}: {int(round(sc.duration / arm.dt))} periods, {args.repeats} interleaved repetitions; "
        f"mujoco {mujoco.__version__}; {platform.processor() or platform.machine()} "
        f"({platform.python_implementation()} {platform.python_version()})"
    )
    print("shared machine: absolute times are noisy, the ratio (same run, interleaved) is the figure to compare")
    _run(sc, arm, plants["model"]())  # warm-up (imports, caches)
    times = {name: [] for name in plants}
    J = {}
    model_trace = None
    for _ in range(args.repeats):
        for name, make in plants.items():
            t, result = _run(sc, arm, make())
            times[name].append(t)
            J[name] = result.summary.J
            if name == "model":
                model_trace = result.trace
    base = float(np.median(times["model"]))
    print(f"{'plant':<12} {'median [s]':>10} {'min-max [s]':>15} {'ratio':>6} {'paired ratio (min-max)':>23}  J")
    for name, ts in times.items():
        med = float(np.median(ts))
        paired = np.array(ts) / np.array(times["model"])
        print(
            f"{name:<12} {med:10.3f} {min(ts):7.3f}-{max(ts):.3f} {med / base:6.2f} "
            f"{np.median(paired):8.2f} ({paired.min():.2f}-{paired.max():.2f})  {J[name]!r}"
        )
    # The plants alone, on the model run's states and applied torques.
    n = min(len(model_trace.x), len(model_trace.u))
    xs, us = np.ascontiguousarray(model_trace.x[:n]), np.ascontiguousarray(model_trace.u[:n])
    per = {name: [] for name in plants}
    for _ in range(args.repeats):
        for name, make in plants.items():
            per[name].append(_time_plant(make(), xs, us))
    print(f"plant.step alone over the run's {n} (x, u): median per period")
    pbase = float(np.median(per["model"]))
    for name, ts in per.items():
        med = float(np.median(ts))
        print(f"{name:<12} {med * 1e6:8.1f} us  ({med * n:.3f} s per run, {med / pbase:5.1f}x the model plant)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
