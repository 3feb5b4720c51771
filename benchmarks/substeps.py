"""What a robot's RK4 substep count costs and changes: (A, B) error, linearisation time and J.

Usage: python benchmarks/substeps.py [--robots panda,ur5,paper] [--calls 3000] [--json PATH]

Per bundled robot:

- the relative errors of (A - I) and B of each candidate substep count
  against the 64-substep reference (`robotmpc.model.discretisation`), and the
  fewest within the tolerance;
- the compiled ``linearize`` at 8 substeps and at the robot's own, timed
  interleaved (one call of each in turn, perf_counter_ns) so machine noise
  hits both alike: the p50 of each and their ratio;
- J of every bundled scenario of the robot at 8 substeps and at its own
  (Python pipeline, the same plant), and the relative change.

Prints a Markdown table per part; ``--json`` writes the summary as a
``robotmpc.table/1`` record (`robotmpc report` renders it) with every number
in its ``data``.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
import time
from pathlib import Path

import numpy as np

from robotmpc import robots
from robotmpc.bench.tables import rerun_command, table_record, write_table
from robotmpc.experiments.bundled_scenarios import bundled_names, bundled_path
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenarios import load_scenario
from robotmpc.model import discretisation as d
from robotmpc.native.arm import Arm

BASELINE = 8  # every robot's substeps before they were chosen per robot


def errors(robot) -> dict:
    errors = d.reference_errors(robot)
    return {s: errors(s) for s in d.CANDIDATES}


def timing(robot, calls: int) -> dict:
    arms = {s: Arm(dataclasses.replace(robot, substeps=s)) for s in sorted({BASELINE, robot.substeps})}
    x, u = d.sample_points(robot, count=64, seed=1)
    outs = {s: (np.empty((robot.nx, robot.nx)), np.empty((robot.nx, robot.nu))) for s in arms}
    samples = {s: np.empty(calls) for s in arms}
    for k in range(calls + 200):
        for s, arm in arms.items():
            i = k % len(x)
            t0 = time.perf_counter_ns()
            arm.linearize(x[i], u[i], out=outs[s])
            t1 = time.perf_counter_ns()
            if k >= 200:
                samples[s][k - 200] = (t1 - t0) * 1e-3
    p50 = {s: float(np.median(v)) for s, v in samples.items()}
    return {"p50_us": p50, "ratio": p50[robot.substeps] / p50[BASELINE]}


def costs(name: str, robot) -> list[dict]:
    rows = []
    for scenario in bundled_names():
        sc = load_scenario(bundled_path(scenario))
        if sc.urdf is None or Path(sc.urdf).resolve() != robots.path(name).resolve():
            continue
        J = {}
        for s in sorted({BASELINE, robot.substeps}):
            run = dataclasses.replace(sc, arm=dataclasses.replace(sc.arm, substeps=s)).with_backend("python")
            J[s] = float(run_scenario(run).summary.J)
        rows.append({"scenario": scenario, "J": J, "change": J[robot.substeps] / J[BASELINE] - 1.0})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="panda,ur5,paper", help="comma-separated bundled robots")
    ap.add_argument("--calls", type=int, default=3000, help="timed linearize calls per substep count")
    ap.add_argument("--json", type=Path, help="write the numbers here")
    args = ap.parse_args(argv)
    record = {"machine": platform.processor() or platform.machine(), "tolerance": d.DISCRETISATION_TOL, "robots": {}}
    for name in args.robots.split(","):
        robot = robots.describe(name)
        err = errors(robot)
        print(
            f"\n## {name}: {robot.substeps} substeps (fewest within {d.DISCRETISATION_TOL:g}: "
            f"{d.fewest_substeps(robot)})\n"
        )
        print("| substeps | A - I | B |\n|---|---|---|")
        for s, (ea, eb) in err.items():
            print(f"| {s} | {ea:.2e} | {eb:.2e} |")
        t = timing(robot, args.calls)
        print(
            f"\nlinearize p50: {BASELINE} substeps {t['p50_us'][BASELINE]:.1f} us, "
            f"{robot.substeps} substeps {t['p50_us'][robot.substeps]:.1f} us (ratio {t['ratio']:.3f})"
        )
        rows = costs(name, robot) if robot.substeps != BASELINE else []
        if rows:
            print(f"\n| scenario | J at {BASELINE} | J at {robot.substeps} | change |\n|---|---|---|---|")
            for r in rows:
                print(
                    f"| {r['scenario']} | {r['J'][BASELINE]:.6g} | {r['J'][robot.substeps]:.6g} | {r['change']:+.2e} |"
                )
        record["robots"][name] = {
            "substeps": robot.substeps,
            "errors": {str(s): list(e) for s, e in err.items()},
            "timing": {"p50_us": {str(s): v for s, v in t["p50_us"].items()}, "ratio": t["ratio"]},
            "scenarios": [{**r, "J": {str(s): v for s, v in r["J"].items()}} for r in rows],
        }
    if args.json:
        columns = [
            "robot",
            "substeps",
            "A - I",
            "B",
            "one fewer: A - I",
            "linearize at 8 [us]",
            "at its own [us]",
            "ratio",
            "J change: median, largest",
        ]
        rows = []
        for name, r in record["robots"].items():
            own = str(r["substeps"])
            below = [s for s in d.CANDIDATES if s < r["substeps"]]
            fewer = f"{r['errors'][str(below[-1])][0]:.1e}" if below else "-"
            changes = [abs(s["change"]) for s in r["scenarios"]]
            jc = f"{np.median(changes):.1e}, {max(changes):.1e}" if changes else "-"
            t = r["timing"]["p50_us"]
            rows.append(
                [
                    name,
                    own,
                    f"{r['errors'][own][0]:.1e}",
                    f"{r['errors'][own][1]:.1e}",
                    fewer,
                    f"{t[str(BASELINE)]:.1f}",
                    f"{t[own]:.1f}",
                    f"{r['timing']['ratio']:.2f}",
                    jc,
                ]
            )
        notes = [
            f"errors against {d.REFERENCE_SUBSTEPS} substeps at {d.POINTS} seeded points of the robot's box; "
            f"tolerance {d.DISCRETISATION_TOL:g}; J of every bundled scenario of the robot (Python pipeline)"
        ]
        write_table(
            args.json, table_record(rerun_command("benchmarks/substeps.py", argv), columns, rows, notes, record)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
