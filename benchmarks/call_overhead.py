"""Where the Python call of the C cycle spends its time, piece by piece.

Usage: python benchmarks/call_overhead.py [--number 100000]

Times (timeit, microseconds per call, one LMT controller on the C backend at
a fixed, feasible point) the whole `compute`, the foreign call alone, and
the Python pieces around it: loading one input array, the horizon window,
building the result (`fast_result`, `fast_times`; the dataclass constructors
beside them for comparison), reading the C result.
"""

from __future__ import annotations

import argparse
import sys
import timeit

import numpy as np

from robotmpc import Arm
from robotmpc.control import LMT
from robotmpc.control.result import ControlResult, ControlStatus, PhaseTimes, fast_result, fast_times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--number", type=int, default=100000, help="calls per piece")
    args = ap.parse_args(argv)
    ctrl = LMT(arm=Arm(), backend="c")
    cy = ctrl._cycle
    x, u, dx = np.array([0.3, 0.1, -0.4, 0.2]), np.array([30.0, 5.0]), np.array([0.001, 0.01, -0.001, 0.01])
    U, X = np.tile([30.0, 5.0], (50, 1)), np.zeros((50, 4))
    pieces = {
        "compute (all of it)": lambda: ctrl.compute(dx, U, x=x, u_prev=u, x_nominal=X),
        "the foreign call alone": lambda: cy._cycle(*cy._args),
        "loading one input array": lambda: cy._load("dx", cy._dx, dx),
        "loading the U_N window": lambda: cy._window(U, X),
        "reading the C result": lambda: cy._answer(0),
        "  of which fast_result(...)": lambda: fast_result(
            dx, 0.0, 0.0, ControlStatus.OPTIMAL_CONSTRAINED, 1.0, 0.0, "s", 3, None
        ),
        "  of which fast_times(...)": lambda: fast_times(1, 2, 3, 4, 5),
        "(ControlResult(...) instead)": lambda: ControlResult(
            dx, 0.0, 0.0, ControlStatus.OPTIMAL_CONSTRAINED, 1.0, 0.0, "s", 3, None
        ),
        "(PhaseTimes(...) instead)": lambda: PhaseTimes(1, 2, 3, 4, 5),
    }
    for f in pieces.values():  # warm
        f()
    print(f"{'piece':<34} {'us per call':>12}")
    for name, f in pieces.items():
        print(f"{name:<34} {timeit.timeit(f, number=args.number) / args.number * 1e6:>12.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
