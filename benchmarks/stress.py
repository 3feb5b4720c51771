"""Seeded closed loops with injected faults, counted: the controller's reliability figures.

Usage: python benchmarks/stress.py [--cycles N] [--seed S] [--json OUT.json]
(the same as `robotmpc stress` and `make stress`; see robotmpc/bench/stress.py for what it injects and counts).
"""

import sys

from robotmpc.bench.stress import main

if __name__ == "__main__":
    sys.exit(main())
