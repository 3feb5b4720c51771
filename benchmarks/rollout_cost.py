"""What the rollout policy's ranking costs in the C cycle, against the deadline's budget for it.

Usage: python benchmarks/rollout_cost.py [--robots paper,ur5,panda] [--repeats 3] [--json FILE]

Runs each robot's LMT torque-disturbance scenario (the paper arm: lmt-late with
a torque push of 1.2 times the limits from 3.2 to 3.4 s) on the C backend with
``policy = "rollout"`` and ``rollout_scope = "constrained"`` and a deadline
large enough to pay for every candidate. On those cycles the QP phase is the
ranking: the saturate vertex, the 66 clipped rollouts and the result's
bookkeeping. Prints, per robot, the QP phase's p50 / p99 / max over the ranked
cycles of all repeats, that p50 per candidate, the budgeted cost per candidate
(`robotmpc.problem.layout.rollout_candidate_ns`) and their ratio, which must
stay below 1 for the budget to bound the time. The same runs with
``policy = "saturate"`` give the QP phase of the constrained cycles beside it.
``--json`` writes the table as a ``robotmpc.table/1`` record (`robotmpc report`
renders it).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from robotmpc import Arm
from robotmpc.bench.tables import rerun_command, table_record, write_table
from robotmpc.control import ControlStatus
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenarios import load_scenario, paper_scenarios
from robotmpc.problem.layout import rollout_candidate_ns, rollout_grid
from robotmpc.sim.disturbance import Disturbance


def _scenario(robot: str):
    if robot == "paper":
        sc = next(s for s in paper_scenarios() if s.name == "lmt-late")
        push = Disturbance("torque", 3.2, 3.4, tuple(1.2 * np.asarray(sc.controller_config.u_max)))
        return dataclasses.replace(sc, disturbance=push)
    return load_scenario(PAPER_SCENARIO_DIR / f"{robot}-lmt-torque.toml")


def _qp_ns(run, wanted) -> list:
    qp = np.asarray(run.trace.phase_ns["qp"])
    return [int(qp[k]) for k, s in enumerate(run.trace.status) if s in wanted]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="paper,ur5,panda")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path, help="also write the table (robotmpc.table/1)")
    args = ap.parse_args(argv)
    rows = []
    print("robot  ranked  qp p50/p99/max [us]  per candidate p50 [ns]  budgeted [ns]  ratio  saturate qp p50 [us]")
    for robot in args.robots.split(","):
        sc = _scenario(robot).with_backend("c")
        arm = Arm(sc.arm)
        ranked = dataclasses.replace(
            sc.controller_config, policy="rollout", rollout_scope="constrained", deadline_us=1e6
        )
        saturate = dataclasses.replace(sc.controller_config, policy="saturate", deadline_us=1e6)
        rk, st = [], []
        for _ in range(args.repeats):
            run = run_scenario(dataclasses.replace(sc, controller_config=ranked), arm)
            rk += _qp_ns(run, {ControlStatus.ROLLOUT_RANKED.value})
            run = run_scenario(dataclasses.replace(sc, controller_config=saturate), arm)
            st += _qp_ns(run, {s.value for s in ControlStatus if s is not ControlStatus.OPTIMAL_UNCONSTRAINED})
        if not rk:
            print(f"{robot:<6} no ranked cycle")
            continue
        nx, nu, N = sc.controller_config.nx, sc.controller_config.nu, sc.controller_config.horizon
        per = float(np.median(rk)) / len(rollout_grid(2))
        budget = rollout_candidate_ns(nx, nu, N)
        p50, p99, mx = (float(np.percentile(rk, q)) / 1e3 for q in (50, 99, 100))
        sat = float(np.median(st)) / 1e3 if st else float("nan")
        print(
            f"{robot:<6} {len(rk):>6}  {p50:7.1f} / {p99:7.1f} / {mx:7.1f}  {per:22.0f}  {budget:13d}  "
            f"{per / budget:5.2f}  {sat:20.1f}"
        )
        rows.append(
            [f"{robot} ({nu} joints)", str(len(rk)), f"{p50:,.0f} / {p99:,.0f} / {mx:,.0f}", f"{per:,.0f}"]
            + [f"{budget:,}", f"{per / budget:.2f}", f"{sat:.1f}"]
        )
    if args.json is not None:
        columns = ["robot", "ranked cycles", "ranking p50 / p99 / max [us]", "per candidate, p50 [ns]"]
        columns += ["budgeted [ns]", "measured / budgeted", "saturate's QP phase, p50 [us]"]
        write_table(args.json, table_record(rerun_command("benchmarks/rollout_cost.py", argv), columns, rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
