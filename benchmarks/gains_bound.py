"""The gains phase at every allowed mean-level factor: bounded work, measured against the deadline.

Usage: python benchmarks/gains_bound.py [--ml-factors 1e3,1e4,1e6] [--backend c] [--json FILE]

Flies the paper's LMT runs (lmt-late, lmt-early) with ``ml_factor`` set to each
value (the largest allowed is 1e6, where the mean-level closed loop is slowest
and its doubling solves take the most steps) and prints, per factor, the gains
phase (K_LQ warm or cold, and K_ML on the cycles whose LQ plan breaks a limit:
the cycle's own clock, ``result.times.gains``) at p50 / p99 / max, the whole
cycle's max, the cycles' statuses, the gains phase's p50 on the cycles that
end at the LQ check and on the others (the difference is K_ML's solve), and the deadline the phase is measured
against (``ControllerConfig.deadline_us``). Every solve in it is bounded in
steps (`robotmpc.model.linalg_algorithms.DOUBLING_STEPS`, ``NEWTON_STEPS``):
a solve that does not converge within them refuses the cycle instead of
running on. ``--json`` writes the table as a ``robotmpc.table/1`` record
(`robotmpc report` renders it).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import sys
from pathlib import Path

import numpy as np

from robotmpc import Arm
from robotmpc.bench.tables import rerun_command, table_record, write_table
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenarios import paper_scenarios


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ml-factors", default="1e3,1e4,1e6", help="comma-separated ml_factor values")
    ap.add_argument("--backend", default="c", choices=("c", "python"))
    ap.add_argument("--json", type=Path, help="also write the table (robotmpc.table/1)")
    args = ap.parse_args(argv)
    rows = []
    arm = Arm()
    runs = [s for s in paper_scenarios() if s.name in ("lmt-late", "lmt-early")]
    print(
        f"{'ml_factor':>9}  {'cycles':>6}  {'gains p50':>9}  {'p99':>7}  {'max':>7}  {'cycle max':>9}  [us]  statuses"
    )
    for text in args.ml_factors.split(","):
        factor = float(text)
        gains, totals, statuses, checked, deadline = [], [], collections.Counter(), [], None
        for sc in runs:
            cfg = dataclasses.replace(sc.controller_config, ml_factor=factor)
            res = run_scenario(dataclasses.replace(sc, controller_config=cfg).with_backend(args.backend), arm)
            gains.append(np.asarray(res.trace.phase_ns["gains"], dtype=float) / 1e3)
            totals.append(np.asarray(res.trace.cycle_ns, dtype=float) / 1e3)
            statuses.update(res.trace.status)
            checked.extend(s == "optimal-unconstrained" for s in res.trace.status)
            deadline = cfg.deadline_us
        g, t, lq = np.concatenate(gains), np.concatenate(totals), np.array(checked)
        print(
            f"{factor:>9.0e}  {g.size:>6}  {np.median(g):>9.1f}  {np.percentile(g, 99):>7.1f}  {g.max():>7.1f}  "
            f"{t.max():>9.1f}        {dict(statuses)}"
        )
        rows.append(
            [f"{factor:.0e}", str(g.size), f"{np.median(g):.1f} / {np.percentile(g, 99):.1f} / {g.max():.1f}"]
            + [f"{t.max():.0f}", ", ".join(f"{k} {v}" for k, v in sorted(statuses.items()))]
        )
        if (~lq).any():
            print(
                f"{'':>9}  gains p50 on the {lq.sum()} cycles ending at the LQ check {np.median(g[lq]):.1f} us, "
                f"on the {(~lq).sum()} others (K_ML too) {np.median(g[~lq]):.1f} us"
            )
    print(f"deadline: {deadline:g} us (ControllerConfig.deadline_us); backend {args.backend}")
    if args.json is not None:
        columns = ["ml_factor", "cycles", "gains p50 / p99 / max [us]", "the whole cycle's max [us]", "statuses"]
        notes = [f"The deadline: {deadline:g} us (`ControllerConfig.deadline_us`); backend {args.backend}."]
        write_table(args.json, table_record(rerun_command("benchmarks/gains_bound.py", argv), columns, rows, notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
