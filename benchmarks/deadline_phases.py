"""What the deadline's clock buys on a real arm: every phase paid from it, or the QP only.

Usage::

    python benchmarks/deadline_phases.py [--robot panda] [--deadline-us 1000,300] [--passes 3]
                                         [--controllers lq,lm,lmt] [--json PATH]

A robot's two bench runs (`robotmpc.bench.latency.robot_scenarios`: LMT's
late kick and torque push; a bundled robot or a URDF path) are flown in
closed loop on the C backend by each controller at each deadline, once with
``deadline_clock`` off (the deterministic budget: the QP's iterations only)
and once on (the clock pays for every phase, `robotmpc.control.deadline`),
interleaved by run so that the machine's load hits both alike. Per
controller, deadline and clock it reports the cycles whose CPU time (the
thread's clock) and whose wall time went past the deadline, the largest and
the p99 of each, the deadline-fallbacks by the phase named, and J of the
first pass's runs. The controller was warmed up (`Controller.warm_up`)
before each run, as a real-time loop would.

On a shared machine the wall time carries the other load; the CPU time is
the cycle's own work. The clock the guard reads is the wall clock
(CLOCK_MONOTONIC).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from robotmpc import Arm
from robotmpc.bench.latency import robot_scenarios
from robotmpc.control import CycleLinearAlgebra
from robotmpc.experiments.runs import make_controller
from robotmpc.report import machine_record
from robotmpc.sim.simulation import ClosedLoop

SCHEMA = "robotmpc.deadline-phases/1"


def _fly(name, scenario, arm, linalg, deadline_us, clock):
    cfg = dataclasses.replace(scenario.controller_config, deadline_us=deadline_us, deadline_clock=clock)
    sc = dataclasses.replace(scenario, controller_config=cfg)
    ctrl = make_controller(name, sc, arm, linalg, backend="c")
    if ctrl.backend != "c":
        raise SystemExit(f"{name}: no C cycle built for {scenario.name} (run `make codegen`)")
    ctrl.warm_up()
    lp = ClosedLoop(arm, ctrl, sc.trajectory, sc.disturbance, sc.duration, sc.stability)
    while not lp.done:
        lp.step()
    n = lp.k
    return {
        "wall_ns": lp.cycle_ns[:n].tolist(),
        "cpu_ns": lp.cycle_cpu_ns[:n].tolist(),
        "phase": lp.deadline_phase[:n],
        "status": lp.status[:n],
        "J": lp.result().summary.J,
    }


def _summary(runs: list, deadline_us: float) -> dict:
    wall = np.concatenate([r["wall_ns"] for r in runs]) / 1e3
    cpu = np.concatenate([r["cpu_ns"] for r in runs]) / 1e3
    phases = Counter(p for r in runs for p in r["phase"] if p)
    return {
        "cycles": int(wall.size),
        "cpu_over_deadline": int((cpu > deadline_us).sum()),
        "wall_over_deadline": int((wall > deadline_us).sum()),
        "cpu_us": {"p50": float(np.median(cpu)), "p99": float(np.percentile(cpu, 99)), "max": float(cpu.max())},
        "wall_us": {"p50": float(np.median(wall)), "p99": float(np.percentile(wall, 99)), "max": float(wall.max())},
        "fallbacks_by_phase": dict(sorted(phases.items())),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="panda", help="a bundled robot (panda, ur5) or a URDF path (default panda)")
    ap.add_argument("--deadline-us", default="1000,300", help="comma-separated deadlines [us] (>= 150)")
    ap.add_argument("--controllers", default="lq,lm,lmt")
    ap.add_argument("--passes", type=int, default=3, help="passes over the runs (default 3)")
    ap.add_argument("--json", type=Path, dest="json_out", help="write the record here")
    args = ap.parse_args(argv)
    deadlines = [float(v) for v in args.deadline_us.split(",")]
    names = args.controllers.split(",")
    scenarios = robot_scenarios(args.robot)
    arm = Arm(scenarios[0].arm)
    linalg = CycleLinearAlgebra(nx=arm.nx, nu=arm.nu)
    runs = {(c, d, k): [] for c in names for d in deadlines for k in (False, True)}
    J, turn = {}, 0
    for p in range(args.passes):
        for sc in scenarios:
            for c in names:
                for d in deadlines:
                    turn += 1  # which of the two flies first alternates
                    for clock in (False, True) if turn % 2 else (True, False):
                        r = _fly(c, sc, arm, linalg, d, clock)
                        runs[(c, d, clock)].append(r)
                        if p == 0:
                            J[(c, d, clock, sc.name)] = r["J"]
        print(f"pass {p + 1}/{args.passes} done", file=sys.stderr)
    record = {
        "schema": SCHEMA,
        "machine": machine_record(),
        "command": "python benchmarks/deadline_phases.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "robot": args.robot,
        "scenarios": [s.name for s in scenarios],
        "rows": [],
    }
    print(
        f"{'controller':<10} {'deadline':>8} {'clock':>5} {'cycles':>6} {'cpu>D':>6} {'wall>D':>6} "
        f"{'cpu p99':>8} {'cpu max':>8} {'wall max':>9}  fallbacks by phase; J per run"
    )
    for (c, d, clock), rs in runs.items():
        s = _summary(rs, d)
        js = {sc.name: J[(c, d, clock, sc.name)] for sc in scenarios}
        record["rows"].append({"controller": c, "deadline_us": d, "deadline_clock": clock, **s, "J": js})
        print(
            f"{c:<10} {d:>8.0f} {('on' if clock else 'off'):>5} {s['cycles']:>6} {s['cpu_over_deadline']:>6} "
            f"{s['wall_over_deadline']:>6} {s['cpu_us']['p99']:>8.1f} {s['cpu_us']['max']:>8.1f} "
            f"{s['wall_us']['max']:>9.1f}  {s['fallbacks_by_phase'] or '-'}; "
            + ", ".join(f"{v:.4g}" for v in js.values())
        )
    if args.json_out:
        args.json_out.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
