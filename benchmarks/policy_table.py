"""A markdown table of several margin maps side by side: each controller's margins and where it falls below LQ.

Usage: python benchmarks/policy_table.py LABEL=PATH [LABEL=PATH ...] [--reference 0.389]

Each PATH is a ``map.json`` (``robotmpc map --out DIR`` writes ``DIR/map.json``)
or a directory holding one, with LQ among its controllers. Prints one row per map, channel and interpolating controller:
the median [min, max] margin, LQ's median on the same onsets, the onsets
where it is below LQ by more than the bisection's resolution there (the
wider of the two brackets), and on the state channel the median's distance
from ``--reference`` (the paper's LMT under saturate, 0.389). The maps are
read as written, nothing is run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from robotmpc.experiments.map_tables import policy_markdown


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("maps", nargs="+", metavar="LABEL=PATH")
    ap.add_argument("--reference", type=float, default=0.389, help="the state margin to compare the medians with")
    args = ap.parse_args(argv)
    maps = []
    for item in args.maps:
        label, _, where = item.partition("=")
        if not where:
            raise SystemExit(f"expected LABEL=PATH, got {item!r}")
        path = Path(where) / "map.json" if Path(where).is_dir() else Path(where)
        maps.append((label, json.loads(path.read_text())))
    print(policy_markdown(maps, args.reference))
    return 0


if __name__ == "__main__":
    sys.exit(main())
