"""The paper's LM and LMT runs under each infeasibility policy: J, verdict, infeasible cycles.

Usage: python benchmarks/policy_runs.py [--policies saturate,rollout] [--rollout-scope constrained] [--backend c]

Flies lm-late, lmt-late, lm-early and lmt-early with ``[controller] policy``
set to each policy (and ``rollout_scope`` for the rollout policy) and prints
each run's J, its verdict and its count of infeasible-recovered cycles, one
line per run.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from robotmpc import Arm
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.problem.config import InfeasibilityPolicy

RUNS = ("lm-late", "lmt-late", "lm-early", "lmt-early")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policies", default="saturate,rollout", help="comma-separated InfeasibilityPolicy values")
    ap.add_argument("--rollout-scope", default="infeasible", choices=("infeasible", "constrained"))
    ap.add_argument("--backend", default="c", choices=("python", "c"))
    args = ap.parse_args(argv)
    arm = Arm()
    for sc in (s for s in paper_scenarios() if s.name in RUNS):
        cells = []
        for policy in args.policies.split(","):
            scope = args.rollout_scope if policy == "rollout" else "infeasible"
            cfg = dataclasses.replace(sc.controller_config, policy=InfeasibilityPolicy(policy), rollout_scope=scope)
            run = dataclasses.replace(sc, controller_config=cfg).with_backend(args.backend)
            s = run_scenario(run, arm).summary
            cells.append(f"{policy}: J {s.J:.0f}, {s.verdict}, {s.infeasible_steps} infeasible")
        print(f"{sc.name:<10} " + " | ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
