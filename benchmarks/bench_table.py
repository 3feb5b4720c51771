"""Markdown tables of several `robotmpc bench --json` records: medians across the runs.

Usage: python benchmarks/bench_table.py RUN1.json RUN2.json RUN3.json

The tables are `robotmpc.bench.tables.markdown`'s (what `robotmpc report`
and the docs use); the records must come from one robot.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from robotmpc.bench.tables import markdown


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", nargs="+", type=Path, help="robotmpc.bench/1 JSON files")
    args = ap.parse_args(argv)
    print(markdown([json.loads(p.read_text()) for p in args.records]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
