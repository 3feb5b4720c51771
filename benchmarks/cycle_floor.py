"""The pure-C floor of the control cycle: record, compile, replay (`make bench-c`).

Usage: python benchmarks/cycle_floor.py [--passes 20] [--out-dir build] [--directory generated]

Prints the ``robotmpc.bench.latency-c/2`` record of `robotmpc.bench.floor.floor`
(JSON); exits 1 unless the C replay equals the Python calls bit for bit.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from robotmpc.bench.floor import floor
from robotmpc.native.manifest import REPO_ROOT, default_directory


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--passes", type=int, default=20, help="replays of the whole recording")
    ap.add_argument("--out-dir", type=Path, default=REPO_ROOT / "build")
    ap.add_argument("--directory", type=Path, default=default_directory(), help="generated-code directory")
    args = ap.parse_args(argv)
    result = floor(args.passes, args.out_dir, args.directory)
    print(json.dumps(result))
    ok = result["bit_identical_to_python_call"] and result["failures"] == 0 and result["tail_mismatches"] == 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
