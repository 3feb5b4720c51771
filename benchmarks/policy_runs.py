"""The paper's LM and LMT runs under each infeasibility policy: J, verdict, infeasible cycles.

Usage: python benchmarks/policy_runs.py [--policies saturate,rollout] [--rollout-scope constrained] [--backend c] [--json FILE]

Flies lm-late, lmt-late, lm-early and lmt-early with ``[controller] policy``
set to each policy (and ``rollout_scope`` for the rollout policy) and prints
each run's J, its verdict and its count of infeasible-recovered cycles, one
line per run; ``--json`` writes the table as a ``robotmpc.table/1`` record
(`robotmpc report` renders it).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from robotmpc import Arm
from robotmpc.bench.tables import rerun_command, table_record, write_table
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.problem.settings import InfeasibilityPolicy

RUNS = ("lm-late", "lmt-late", "lm-early", "lmt-early")


def _label(policy: str, scope: str) -> str:
    name, _, own = policy.partition(":")
    return f"{name}, {own or scope} scope" if name == "rollout" else name


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--policies",
        default="saturate,rollout",
        help="comma-separated InfeasibilityPolicy values; rollout:constrained or rollout:infeasible sets that one's scope",
    )
    ap.add_argument("--rollout-scope", default="infeasible", choices=("infeasible", "constrained"))
    ap.add_argument("--backend", default="c", choices=("python", "c"))
    ap.add_argument("--json", type=Path, help="also write the table (robotmpc.table/1)")
    args = ap.parse_args(argv)
    arm = Arm()
    policies = args.policies.split(",")
    rows = []
    for sc in (s for s in paper_scenarios() if s.name in RUNS):
        cells = []
        for policy in policies:
            name, _, scope = policy.partition(":")
            scope = scope or (args.rollout_scope if name == "rollout" else "infeasible")
            cfg = dataclasses.replace(sc.controller_config, policy=InfeasibilityPolicy(name), rollout_scope=scope)
            run = dataclasses.replace(sc, controller_config=cfg).with_backend(args.backend)
            s = run_scenario(run, arm).summary
            cells.append(f"J {s.J:.0f}, {s.verdict}, {s.infeasible_steps} infeasible")
        print(f"{sc.name:<10} " + " | ".join(f"{p}: {c}" for p, c in zip(policies, cells, strict=True)))
        rows.append([sc.name, *cells])
    if args.json is not None:
        label = [_label(p, args.rollout_scope) for p in policies]
        write_table(args.json, table_record(rerun_command("benchmarks/policy_runs.py", argv), ["run", *label], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
