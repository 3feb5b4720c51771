"""What the deadline's clock buys on a real arm: every phase paid from it, or the QP only.

Usage::

    python benchmarks/deadline_phases.py [--robot panda] [--deadline-us 1000,300] [--passes 3]
                                         [--controllers lq,lm,lmt] [--policies saturate] [--json PATH]

A robot's two bench runs (`robotmpc.bench.latency.robot_scenarios`: LMT's
late kick and torque push; a bundled robot or a URDF path; ``--robot paper``:
the paper's six scenarios) are flown in closed loop on the C backend by each
controller under each infeasibility policy (LQ: saturate only, it has none)
at each deadline, once with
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
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from robotmpc import Arm
from robotmpc.bench.latency import robot_scenarios
from robotmpc.bench.tables import rerun_command, table_markdown, table_record, write_table
from robotmpc.control import CycleLinearAlgebra
from robotmpc.experiments.runs import make_controller
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.problem.settings import InfeasibilityPolicy
from robotmpc.sim.simulation import ClosedLoop


def _fly(name, scenario, arm, linalg, deadline_us, clock, policy):
    cfg = dataclasses.replace(
        scenario.controller_config, deadline_us=deadline_us, deadline_clock=clock, policy=InfeasibilityPolicy(policy)
    )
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
        "stopped": None if lp.k == lp.K else f"{scenario.name} at step {lp.k} of {lp.K}: {lp.stop_reason}",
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
        "stopped": [r["stopped"] for r in runs if r["stopped"]],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="panda", help="a bundled robot (panda, ur5) or a URDF path (default panda)")
    ap.add_argument("--deadline-us", default="1000,300", help="comma-separated deadlines [us] (>= 150)")
    ap.add_argument("--controllers", default="lq,lm,lmt")
    ap.add_argument("--policies", default="saturate", help="comma-separated infeasibility policies (default saturate)")
    ap.add_argument("--passes", type=int, default=3, help="passes over the runs (default 3)")
    ap.add_argument("--json", type=Path, dest="json_out", help="write the record here")
    args = ap.parse_args(argv)
    deadlines = [float(v) for v in args.deadline_us.split(",")]
    names = args.controllers.split(",")
    policies = args.policies.split(",")
    scenarios = paper_scenarios() if args.robot == "paper" else robot_scenarios(args.robot)
    arm = Arm(scenarios[0].arm)
    linalg = CycleLinearAlgebra(nx=arm.nx, nu=arm.nu)
    kinds = [(c, p) for c in names for p in (policies if c != "lq" else policies[:1])]
    runs = {(c, p, d, k): [] for c, p in kinds for d in deadlines for k in (False, True)}
    J, turn = {}, 0
    for p in range(args.passes):
        for sc in scenarios:
            for c, pol in kinds:
                for d in deadlines:
                    turn += 1  # which of the two flies first alternates
                    for clock in (False, True) if turn % 2 else (True, False):
                        r = _fly(c, sc, arm, linalg, d, clock, pol)
                        runs[(c, pol, d, clock)].append(r)
                        if p == 0:
                            J[(c, pol, d, clock, sc.name)] = r["J"]
        print(f"pass {p + 1}/{args.passes} done", file=sys.stderr)
    columns = [
        "controller",
        "policy",
        "deadline [us]",
        "clock",
        "cycles",
        "CPU > deadline",
        "wall > deadline",
        "CPU p99 [us]",
        "CPU max [us]",
        "wall max [us]",
        "fallbacks by phase",
        "J per run",
    ]
    rows, data = [], []
    for (c, pol, d, clock), rs in runs.items():
        s = _summary(rs, d)
        js = [J[(c, pol, d, clock, sc.name)] for sc in scenarios]
        data.append({"controller": c, "policy": pol, "deadline_us": d, "deadline_clock": clock, **s, "J": js})
        phases = ", ".join(f"{k} {v}" for k, v in s["fallbacks_by_phase"].items()) or "-"
        rows.append(
            [
                c,
                pol if c != "lq" else "-",
                f"{d:.0f}",
                "on" if clock else "off",
                str(s["cycles"]),
                str(s["cpu_over_deadline"]),
                str(s["wall_over_deadline"]),
                f"{s['cpu_us']['p99']:.0f}",
                f"{s['cpu_us']['max']:.0f}",
                f"{s['wall_us']['max']:.0f}",
                phases,
                ", ".join(f"{v:.4g}" for v in js),
            ]
        )
    stops = [
        f"{c} ({pol}) at {d:.0f} us, clock {'on' if k else 'off'}: {why}"
        for (c, pol, d, k), rs in runs.items()
        for why in _summary(rs, d)["stopped"]
    ]
    notes = [
        f"{args.robot}: the runs {', '.join(sc.name for sc in scenarios)} ({args.passes} passes; J of the first), "
        "C backend, warmed up; clock off: the deterministic budget pays for the QP only; on: the clock pays for "
        "every phase (robotmpc.control.deadline). CPU: the thread's clock; wall: CLOCK_MONOTONIC, what the "
        "guard reads, and what the machine's other load lengthens.",
        *(f"Stopped early: {s}" for s in stops),
    ]
    record = table_record(rerun_command("benchmarks/deadline_phases.py", argv), columns, rows, notes, {"rows": data})
    print(table_markdown(record))
    if args.json_out:
        write_table(args.json_out, record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
