"""Where the Python call of the C cycle spends its time, piece by piece.

Usage: python benchmarks/call_overhead.py [--number 20000] [--json FILE]

For one LMT and one LQ controller on the C backend at a fixed, feasible
point, times every piece once per round, interleaved round after round (so
that the machine's load hits all alike), and prints each piece's median
over ``--number`` rounds in microseconds:

* `Controller.compute` with the horizon window and ``x_nominal`` (what a
  closed loop hands it), and with the window only;
* the wrapper's own call, `CCycle.cycle` (inputs loaded, the C called, the
  result read);
* the foreign call alone;
* the Python pieces around it: loading one input array, the window,
  reading the C result, building the result (`fast_result`, `fast_times`;
  the dataclass constructors beside them for comparison).

The ratio of the first row to the wrapper's call is the cost of what
`compute` adds around the C cycle. ``--json`` writes the table as a
``robotmpc.table/1`` record (`robotmpc report` renders it).
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
from pathlib import Path

import numpy as np

from robotmpc import Arm
from robotmpc.bench.tables import rerun_command, table_record, write_table
from robotmpc.control import LMT, LQ
from robotmpc.control.result import ControlResult, ControlStatus, PhaseTimes, fast_result, fast_times


def pieces(ctrl) -> dict:
    cy = ctrl._cycle
    # The foreign call's arguments (one tuple per window given; a list before the C checked the window).
    raw = cy._args[(True, True)] if isinstance(cy._args, dict) else cy._args
    x, u, dx = np.array([0.3, 0.1, -0.4, 0.2]), np.array([30.0, 5.0]), np.array([0.001, 0.01, -0.001, 0.01])
    U, X = np.tile([30.0, 5.0], (50, 1)), np.zeros((50, 4))
    return {
        "compute, window and x_nominal": lambda: ctrl.compute(dx, U, x=x, u_prev=u, x_nominal=X),
        "compute, window only": lambda: ctrl.compute(dx, U, x=x, u_prev=u),
        "CCycle.cycle (the wrapper's call)": lambda: cy.cycle(dx, x, u, U, X),
        "the foreign call alone": lambda: cy._cycle(*raw),
        "loading one input array": lambda: cy._load("dx", cy._dx, dx),
        "loading the window": lambda: cy._window(U, X),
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--number", type=int, default=20000, help="rounds (one call of every piece each)")
    ap.add_argument("--json", type=Path, help="also write the table (robotmpc.table/1)")
    args = ap.parse_args(argv)
    meds, ratios = {}, {}
    arm = Arm()
    clock = time.perf_counter_ns
    for cls in (LMT, LQ):
        todo = pieces(cls(arm=arm, backend="c"))
        times = {name: np.empty(args.number) for name in todo}
        for f in todo.values():  # warm
            f()
        gc.disable()
        try:
            for k in range(args.number):
                for name, f in todo.items():
                    t = clock()
                    f()
                    times[name][k] = clock() - t
        finally:
            gc.enable()
        med = {name: float(np.median(v)) / 1e3 for name, v in times.items()}
        print(f"{cls.__name__}: {'piece':<34} {'us per call (median)':>20}")
        for name, v in med.items():
            print(f"     {name:<34} {v:>20.3f}")
        ratio = med["compute, window and x_nominal"] / med["CCycle.cycle (the wrapper's call)"]
        print(f"     compute (window and x_nominal) / the wrapper's call: {ratio:.2f}")
        meds[cls.__name__], ratios[cls.__name__] = med, ratio
    if args.json is not None:
        rows = [[name, f"{meds['LMT'][name]:.3f}", f"{meds['LQ'][name]:.3f}"] for name in meds["LMT"]]
        rows.append(
            ["compute (window and x_nominal) / the wrapper's call", f"{ratios['LMT']:.2f}", f"{ratios['LQ']:.2f}"]
        )
        columns = ["piece", "LMT [us per call, median]", "LQ [us per call, median]"]
        notes = [f"{args.number} rounds, every piece once per round, interleaved; C backend, the paper arm."]
        write_table(args.json, table_record(rerun_command("benchmarks/call_overhead.py", argv), columns, rows, notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
