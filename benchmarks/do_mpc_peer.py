"""Time the do-mpc peer (`robotmpc.control.do_mpc_peer.DoMPC`) in the closed loop.

Usage: python benchmarks/do_mpc_peer.py [--cycles 200] [--start 0] [--scenario lmt-late] [--compare lmt]

Flies the paper scenario with the do-mpc NMPC from t = 0 (after
``warm_up()``, garbage collector paused) and reports the wall time of
``DoMPC.compute`` (the loop's own per-cycle clock, `ClosedLoop.cycle_ns`) over
the cycles ``start .. start + cycles - 1``: min, median, p99 and max, the
median of the solve (the ``qp`` phase: do-mpc's make_step, i.e. IPOPT), the
largest tracking error over those cycles and the statuses. ``--start 300`` covers lmt-late's
disturbance (3.2-3.4 s). ``--compare`` flies the same cycles with a robotmpc
controller for scale (``none`` to skip). Needs do-mpc (``pip install robotmpc[peers]``).
"""

from __future__ import annotations

import argparse
import gc
import platform
from collections import Counter

import numpy as np

from robotmpc import Arm
from robotmpc.control.do_mpc_peer import DoMPC, _import_do_mpc
from robotmpc.experiments.runs import make_controller
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.sim.simulation import ClosedLoop, tracking_error


def _fly(ctrl, sc, arm, start: int, cycles: int):
    ctrl.warm_up()
    loop = ClosedLoop(arm, ctrl, sc.trajectory, sc.disturbance, sc.duration, sc.stability)
    gc.disable()
    try:
        while not loop.done and loop.k < start + cycles:
            loop.step()
    finally:
        gc.enable()
    sl = slice(start, loop.k)
    err = tracking_error(loop.xs[sl], loop.nom.x[sl])
    return loop.cycle_ns[sl] / 1e3, loop.phase_ns["qp"][sl] / 1e3, Counter(loop.status[sl]), float(err.max())


def _row(name, us, qp, statuses, err):
    p = lambda q: float(np.percentile(us, q))  # noqa: E731
    print(
        f"{name:>8} {len(us):6d} {us.min():9.0f} {p(50):9.0f} {p(99):9.0f} {us.max():9.0f} "
        f"{float(np.median(qp)):9.0f} {err:10.4f}  {dict(statuses)}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--start", type=int, default=0, help="first timed cycle (the loop flies from t = 0)")
    ap.add_argument("--scenario", default="lmt-late")
    ap.add_argument("--compare", default="lmt", help="a robotmpc controller (lq, lm, lmt, mpc) or none")
    args = ap.parse_args(argv)
    if args.cycles < 1 or args.start < 0:
        ap.error("--cycles must be >= 1 and --start >= 0")
    sc = {s.name: s for s in paper_scenarios()}[args.scenario]
    arm = Arm(sc.arm)
    K = int(round(sc.duration / arm.dt))
    if args.start + args.cycles > K:
        ap.error(f"{args.scenario} has {K} cycles; --start + --cycles must not exceed it")
    import casadi

    do_mpc = _import_do_mpc()  # quietly (do-mpc warns about its optional extras on import)
    print(
        f"{args.scenario}, cycles {args.start}..{args.start + args.cycles - 1}; python {platform.python_version()}, "
        f"do-mpc {do_mpc.__version__}, casadi {casadi.__version__} (IPOPT, MUMPS)"
    )
    print(
        f"{'':>8} {'cycles':>6} {'min':>9} {'p50':>9} {'p99':>9} {'max':>9} {'solve p50':>9} {'max error':>10}"
        "  statuses   [us; rad]"
    )
    peer = DoMPC(sc.controller_config, arm=arm)
    _row(peer.name, *_fly(peer, sc, arm, args.start, args.cycles))
    if args.compare != "none":
        other = make_controller(args.compare, sc, arm)
        _row(args.compare, *_fly(other, sc, arm, args.start, args.cycles))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
