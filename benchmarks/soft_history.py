"""Does a cut soft-policy solve depend on an unrelated earlier cycle? (issue 19, item 3)

Two LMT controllers of the soft policy with a deadline: ``twin`` flies seeded
ordinary cycles near the torque limits; ``touched`` flies the same cycles
plus, every tenth cycle, one in-contract extreme cycle (|q| = 3 pi,
|dq| = 50), and before every cycle it is given the twin's tail and gain warm start, so the only
difference left between them is OSQP's state. The script counts the cycles
whose command differs by more than 1e-9 N m, and by how much.
``--warm`` keeps the soft solve warm-started from the last soft solve (the
behaviour before issue 19; Python pipeline only: the C cycle's start is
compiled in).

    .venv/bin/python benchmarks/soft_history.py [--cycles 2000] [--seed 0] [--deadline-us 400] [--warm]
"""

from __future__ import annotations

import argparse

import numpy as np

from robotmpc.control import LMT, ControllerConfig
from robotmpc.native.arm import Arm

U_MAX = np.array([90.0, 15.0])


def _cycle(rng, N):
    x = np.array([rng.uniform(-np.pi, np.pi), rng.normal(scale=1.0), rng.uniform(-2.5, 2.5), rng.normal(scale=1.0)])
    u = rng.uniform(-0.9, 0.9, 2) * U_MAX
    dx = rng.normal(scale=[0.1, 2.0, 0.1, 2.0])
    U = np.clip(rng.uniform(-1, 1, 2) * U_MAX + rng.normal(scale=3.0, size=(N, 2)), -0.99 * U_MAX, 0.99 * U_MAX)
    return dx, U, x, u


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--deadline-us", type=float, default=400.0)
    ap.add_argument("--warm", action="store_true", help="the soft solve warm-started (Python pipeline only)")
    args = ap.parse_args(argv)
    if args.warm:
        from robotmpc.problem.qp import SimplexQP

        SimplexQP.cold_start = lambda self: None  # the old behaviour, for this process only
    arm = Arm()
    cfg = ControllerConfig(policy="soft", deadline_us=args.deadline_us)
    N = cfg.horizon
    for backend in ("python",) if args.warm else ("python", "c"):
        rng = np.random.default_rng(args.seed)
        twin, touched = LMT(cfg, arm=arm, backend=backend), LMT(cfg, arm=arm, backend=backend)
        differ, worst, cut, soft = 0, 0.0, 0, 0
        for k in range(args.cycles):
            dx, U, x, u = _cycle(rng, N)
            if k % 10 == 0:  # the extreme cycle
                xe = np.array([3 * np.pi, 50.0, -3 * np.pi, -50.0])
                touched.compute(np.array([0.5, 40.0, -0.5, -40.0]), np.tile(0.99 * U_MAX, (N, 1)), x=xe, u_prev=u)
            if backend == "c":  # the twin's tail and gain warm start, every cycle
                touched._cycle.tail = twin._cycle.tail
                touched._cycle.warm_p = twin._cycle.warm_p
            else:
                touched._tail = None if twin._tail is None else twin._tail.copy()
                touched._P_warm = None if twin._P_warm is None else twin._P_warm.copy()
            a, b = twin.compute(dx, U, x=x, u_prev=u), touched.compute(dx, U, x=x, u_prev=u)
            cut += a.status.value == "deadline-fallback"
            soft += "soft" in a.solver_status
            d = float(np.max(np.abs(a.du - b.du)))
            if d > 1e-9:
                differ += 1
                worst = max(worst, d)
        print(
            f"{backend}: {args.cycles} cycles, soft solves {soft}, deadline cut {cut}; "
            f"command differs (> 1e-9 N m) in {differ} ({100 * differ / args.cycles:.2f}%), worst {worst:.3g} N m"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
