"""What the deadline costs: seeded random LM/LMT cycles with a deadline and without one.

Usage: python benchmarks/deadline_fallback.py [--cycles 4000] [--deadline-us 1000] [--seed 0]

Each case is two consecutive cycles (the second with the first's tail) at a
random arm state, torque and deviation, run through the C cycle once with
``deadline_us`` and once with 1e7 (OSQP to its own max_iter). Prints how many
cycles the deadline cut (deadline-fallback), and for those the predicted cost
of the fallback command over the uncut cycle's cost (its median, 90th
percentile and max).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from robotmpc import Arm
from robotmpc.control import LM, LMT, ControllerConfig, ControlStatus


def _case(rng):
    x = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi), rng.uniform(-2, 2)])
    u = np.array([rng.uniform(-85, 85), rng.uniform(-14, 14)])
    dx = [rng.normal(scale=[0.1, 1.5, 0.1, 1.5]) for _ in range(2)]
    U = [np.tile(u * rng.uniform(0.8, 1.2), (50, 1)) for _ in range(2)]
    return x, u, dx, U


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=4000, help="cases (two cycles each) per controller")
    ap.add_argument("--deadline-us", type=float, default=1000.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    arm = Arm()
    for cls in (LM, LMT):
        cut, ctl = (
            cls(ControllerConfig(deadline_us=args.deadline_us), arm=arm),
            cls(ControllerConfig(deadline_us=1e7), arm=arm),
        )
        rng = np.random.default_rng(args.seed)
        ratios, qp = [], 0
        for _ in range(args.cycles):
            x, u, dxs, Us = _case(rng)
            cut.reset()
            ctl.reset()
            for dx, U in zip(dxs, Us):
                a = cut.compute(dx, U, x=x, u_prev=u)
                b = ctl.compute(dx, U, x=x, u_prev=u)
                qp += b.qp_iterations > 0
                if a.status is ControlStatus.DEADLINE_FALLBACK and b.status is ControlStatus.OPTIMAL_CONSTRAINED:
                    ratios.append(a.cost / b.cost)
        r = np.array(ratios)
        line = f"{cls.name}: {2 * args.cycles} cycles, {qp} with a QP, {r.size} cut by the {args.deadline_us:g} us deadline"
        if r.size:
            line += (
                f"; fallback cost / optimum: median {np.median(r):.4f}, p90 {np.percentile(r, 90):.4f}, "
                f"max {r.max():.4f}"
            )
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
