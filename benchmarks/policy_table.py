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

import numpy as np


def rows(label: str, record: dict, reference: float) -> list[str]:
    out = []
    for channel, data in record["channels"].items():
        margins, brackets = data["margins"], data["brackets"]
        if "lq" not in margins:
            raise SystemExit(f"{label}: the map has no LQ margins to compare with")
        lq = np.asarray(margins["lq"], dtype=float)
        lq_width = np.asarray([hi - lo for lo, hi in brackets["lq"]])
        for name in (c for c in margins if c in ("lm", "lmt")):
            x = np.asarray(margins[name], dtype=float)
            width = np.maximum(lq_width, [hi - lo for lo, hi in brackets[name]])
            below = [i for i in range(x.size) if x[i] < lq[i] - width[i] - 1e-12]
            short = [f"{record['onsets'][i]:g} s ({x[i] - lq[i]:+.3f})" for i in below]
            if len(below) > 8:  # a summary: where, and by how much at most
                on = [record["onsets"][i] for i in below]
                short = [f"from {min(on):g} to {max(on):g} s, by up to {min(x[i] - lq[i] for i in below):+.3f}"]
            med = float(np.median(x))
            vs = f"{100 * (med / reference - 1):+.1f}%" if channel == "state" else ""
            out.append(
                f"| {label} | {channel} | {name.upper()} | {med:.4f} [{x.min():.4f}, {x.max():.4f}] | "
                f"{float(np.median(lq)):.4f} | {len(below)} of {x.size}"
                + (f": {', '.join(short)}" if short else "")
                + f" | {vs} |"
            )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("maps", nargs="+", metavar="LABEL=PATH")
    ap.add_argument("--reference", type=float, default=0.389, help="the state margin to compare the medians with")
    args = ap.parse_args(argv)
    print(
        "| policy | channel | controller | margin, median [min, max] | LQ, median | onsets below LQ | state vs reference |"
    )
    print("|---|---|---|---|---|---|---|")
    for item in args.maps:
        label, _, where = item.partition("=")
        if not where:
            raise SystemExit(f"expected LABEL=PATH, got {item!r}")
        path = Path(where) / "map.json" if Path(where).is_dir() else Path(where)
        for row in rows(label, json.loads(path.read_text()), args.reference):
            print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
