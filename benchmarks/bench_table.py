"""Markdown tables of several `robotmpc bench --json` records: medians across the runs.

Usage: python benchmarks/bench_table.py RUN1.json RUN2.json RUN3.json

Prints, for the records' robot, the latency table (per controller the
median over the runs of p50, p99, p99.9 and max, the misses of 1 ms per
run, J), the phases' p50 / p99 (medians over the runs), the LQ gain's
paths and Newton steps (summed over the runs), the ratios the records
carry (median, with each run's value), and the pure-C floor. The records
must come from one robot; they are read as written, nothing is measured.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

PHASES = ("model", "gains", "cost_matrix", "constraints", "qp")


def _median(values) -> float:
    return float(np.median(np.asarray(values, dtype=float)))


def _fmt(v: float) -> str:
    return f"{v:.0f}" if abs(v) >= 1000 else (f"{v:.1f}" if abs(v) >= 10 else f"{v:.2f}")


def tables(records: list[dict]) -> str:
    robots = {r.get("robot", "paper") for r in records}
    if len(robots) != 1:
        raise SystemExit(f"the records are of several robots: {sorted(robots)}")
    names = list(records[0]["controllers"])
    m = records[0]["machine"]
    out = [
        f"{len(records)} runs on {m['cpu']}, {m['cores']} cores, Python {m['python']}, robot {robots.pop()}",
        "",
        "| controller | cycles | p50 | p99 | p99.9 | max [us] | misses of 1 ms (per run) | J |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in names:
        rows = [r["controllers"][c] for r in records if c in r["controllers"]]
        t = {k: _median([row["total_us"][k] for row in rows]) for k in ("p50", "p99", "p999", "max")}
        misses = ", ".join(str(row["misses_1ms"]) for row in rows)
        J = rows[0]["J"]
        out.append(
            f"| {c} | {records[0]['cycles'][c]} | {_fmt(t['p50'])} | {_fmt(t['p99'])} | {_fmt(t['p999'])} | "
            f"{_fmt(t['max'])} | {misses} | {'-' if J is None else f'{J:.0f}'} |"
        )
    floor = [r["c_floor"] for r in records if r.get("c_floor")]
    for c in floor[0]["controllers"] if floor else ():
        s = [f["controllers"][c] for f in floor]
        t = {k: _median([x[f"{k}_us"] for x in s]) for k in ("p50", "p99", "p99.9", "max")}
        same = all(f["bit_identical_to_python_call"] for f in floor)
        out.append(
            f"| {c}, pure C | {s[0]['calls']} | {_fmt(t['p50'])} | {_fmt(t['p99'])} | {_fmt(t['p99.9'])} | "
            f"{_fmt(t['max'])} | | {'bit-identical' if same else 'NOT bit-identical'} |"
        )
    out += ["", "| controller | " + " | ".join(PHASES) + " |", "|---|" + "---|" * len(PHASES)]
    for c in names:
        rows = [r["controllers"][c] for r in records if c in r["controllers"]]
        cells = []
        for p in PHASES:
            p50 = _median([row["phases_us"][p]["p50"] for row in rows])
            p99 = _median([row["phases_us"][p]["p99"] for row in rows])
            cells.append(f"{_fmt(p50)} / {_fmt(p99)}")
        out.append(f"| {c} | " + " | ".join(cells) + " |")
    out += ["", "| controller | LQ gain: warm / cold cycles | Newton steps of the warm ones: cycles |"]
    out.append("|---|---|---|")
    for c in names:
        rows = [r["controllers"][c] for r in records if c in r["controllers"]]
        paths: dict[str, int] = {}
        steps: dict[int, int] = {}
        for row in rows:
            for k, v in (row.get("gains_paths") or {}).items():
                paths[k] = paths.get(k, 0) + v
            for k, v in (row.get("newton_steps") or {}).items():
                steps[int(k)] = steps.get(int(k), 0) + v
        if paths.get("warm") or paths.get("cold"):
            hist = ", ".join(f"{k}: {steps[k]}" for k in sorted(steps))
            out.append(f"| {c} | {paths.get('warm', 0)} / {paths.get('cold', 0)} | {hist} |")
    out += ["", "| ratio | median | runs |", "|---|---|---|"]
    for k in records[0].get("ratios", {}):
        vals = [r["ratios"][k] for r in records if isinstance(r.get("ratios", {}).get(k), (int, float))]
        if vals:
            out.append(f"| {k} | {_median(vals):.2f} | {', '.join(f'{v:.2f}' for v in vals)} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", nargs="+", type=Path, help="robotmpc.bench/1 JSON files")
    args = ap.parse_args(argv)
    print(tables([json.loads(p.read_text()) for p in args.records]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
