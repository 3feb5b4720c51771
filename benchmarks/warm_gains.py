"""The LQ gain warm against cold in the C cycle, paired cycle by cycle.

Usage: python benchmarks/warm_gains.py [--robot paper|panda] [--repeats 5]

Flies the robot's LQ late-kick run once to record its states and torques,
then replays every cycle on one LQ context of the C backend twice in a row:
warm (the context's P from the previous recorded cycle, as in the loop) and
cold (the warm start cleared, `<prefix>_set_warm_p(NULL)`), and prints the
gains phase's median of each (the cycle's own clock, result.ns[GAINS]), the
median of the paired ratios, the path counts and the Newton steps of the
warm cycles. Interleaving pairs the two under the same machine load.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from robotmpc import Arm, robots
from robotmpc.control import LQ
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenarios import PAPER_SCENARIO_DIR, load_scenario


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="paper", choices=("paper", "panda", "ur5"))
    ap.add_argument("--repeats", type=int, default=5, help="passes over the run's cycles")
    args = ap.parse_args(argv)
    name = "lq-late" if args.robot == "paper" else f"{args.robot}-lq-late"
    sc = load_scenario(PAPER_SCENARIO_DIR / f"{name}.toml")
    arm = robots.load(args.robot) if args.robot != "paper" else Arm(sc.arm)
    res = run_scenario(sc, arm)
    xs, us = np.asarray(res.trace.x), np.asarray(res.trace.u)
    ctl = LQ(sc.controller_config, arm=arm, backend="c")
    cycle = ctl._cycle
    dx = np.full(xs.shape[1], 1e-3)
    warm_ns, cold_ns, paths, steps = [], [], collections.Counter(), collections.Counter()
    for _ in range(args.repeats):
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
    print(f"{args.robot}, {name}: {warm.size} paired cycles")
    print(f"gains phase p50: warm {np.median(warm):.2f} us, cold {np.median(cold):.2f} us")
    print(f"paired ratio warm / cold: p50 {np.median(warm / cold):.3f}")
    print(f"p99: warm {np.percentile(warm, 99):.2f} us, cold {np.percentile(cold, 99):.2f} us")
    print(f"paths of the warm-started cycles: {dict(paths)}; Newton steps: {dict(sorted(steps.items()))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
