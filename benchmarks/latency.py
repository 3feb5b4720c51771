"""Per-cycle latency of LQ, LM, LMT and the mpc/naive peers against the 10 ms budget.

Usage: python benchmarks/latency.py [--cycles N] [--controllers lq,lm,lmt,mpc,naive] [--json OUT.json]
(the same as `robotmpc bench` and `make bench`; see robotmpc/bench/latency.py for the method).
"""

import sys

from robotmpc.bench.bench_command import main

if __name__ == "__main__":
    sys.exit(main())
