"""The LQ gain warm against cold in the C cycle, paired cycle by cycle.

Usage: python benchmarks/warm_gains.py [--robot paper,panda] [--repeats 5] [--json FILE]

Flies the robot's LQ late-kick run once to record its states and torques,
then replays every cycle on one LQ context of the C backend twice in a row:
warm (the context's P from the previous recorded cycle, as in the loop) and
cold (the warm start cleared, `<prefix>_set_warm_p(NULL)`), and prints the
gains phase's median of each (the cycle's own clock, result.ns[GAINS]), the
median of the paired ratios, the path counts and the Newton steps of the
warm cycles. Interleaving pairs the two under the same machine load. ``--robot``
takes several robots, comma-separated; ``--json`` writes the table as a
``robotmpc.table/1`` record (`robotmpc report` renders it).
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

import numpy as np

from robotmpc import Arm, robots
from robotmpc.bench.tables import rerun_command, table_record, write_table
from robotmpc.control import LQ
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenarios import load_scenario


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="paper", help="comma-separated: paper, panda, ur5")
    ap.add_argument("--repeats", type=int, default=5, help="passes over the run's cycles")
    ap.add_argument("--json", type=Path, help="also write the table (robotmpc.table/1)")
    args = ap.parse_args(argv)
    rows = []
    for robot in args.robot.split(","):
        if robot not in ("paper", "panda", "ur5"):
            ap.error(f"--robot: expected paper, panda or ur5, got {robot!r}")
        rows.append(_pairs(robot, args.repeats))
    if args.json is not None:
        columns = ["robot", "paired cycles", "warm gains p50 / p99 [us]", "cold p50 / p99 [us]"]
        columns += ["paired ratio warm / cold, p50", "paths", "Newton steps of the warm ones: cycles"]
        write_table(args.json, table_record(rerun_command("benchmarks/warm_gains.py", argv), columns, rows))
    return 0


def _pairs(robot: str, repeats: int) -> list[str]:
    """Pair warm and cold on every recorded cycle of the robot's LQ late-kick run; print them."""
    name = "lq-late" if robot == "paper" else f"{robot}-lq-late"
    sc = load_scenario(PAPER_SCENARIO_DIR / f"{name}.toml")
    arm = robots.load(robot) if robot != "paper" else Arm(sc.arm)
    res = run_scenario(sc, arm)
    xs, us = np.asarray(res.trace.x), np.asarray(res.trace.u)
    ctl = LQ(sc.controller_config, arm=arm, backend="c")
    cycle = ctl._cycle
    dx = np.full(xs.shape[1], 1e-3)
    warm_ns, cold_ns, paths, steps = [], [], collections.Counter(), collections.Counter()
    for _ in range(repeats):
        cycle.reset()
        cycle.cycle(dx, xs[0], us[0])
        for k in range(1, len(xs)):
            w = cycle.cycle(dx, xs[k], us[k - 1])
            kept = cycle.warm_p
            cycle.warm_p = None
            c = cycle.cycle(dx, xs[k], us[k - 1])
            cycle.warm_p = kept  # the loop goes on from the warm cycle's P
            warm_ns.append(w.times.gains)
            cold_ns.append(c.times.gains)
            paths[w.gains_path] += 1
            if w.gains_path == "warm":
                steps[w.newton_steps] += 1
    warm, cold = np.array(warm_ns) / 1e3, np.array(cold_ns) / 1e3
    print(f"{robot}, {name}: {warm.size} paired cycles")
    print(f"gains phase p50: warm {np.median(warm):.2f} us, cold {np.median(cold):.2f} us")
    print(f"paired ratio warm / cold: p50 {np.median(warm / cold):.3f}")
    print(f"p99: warm {np.percentile(warm, 99):.2f} us, cold {np.percentile(cold, 99):.2f} us")
    print(f"paths of the warm-started cycles: {dict(paths)}; Newton steps: {dict(sorted(steps.items()))}")
    return [
        robot,
        str(warm.size),
        f"{np.median(warm):.2f} / {np.percentile(warm, 99):.2f}",
        f"{np.median(cold):.2f} / {np.percentile(cold, 99):.2f}",
        f"{np.median(warm / cold):.3f}",
        ", ".join(f"{k} {v}" for k, v in sorted(paths.items())),
        ", ".join(f"{k}: {v}" for k, v in sorted(steps.items())),
    ]


if __name__ == "__main__":
    raise SystemExit(main())
