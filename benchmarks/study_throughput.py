"""Throughput of the study's executors, side by side: closed-loop runs per second.

Usage: python benchmarks/study_throughput.py [--samples 60] [--repeats 3] [--json OUT.json]

The same study (the bundled one, cut to ``--samples``) is run from scratch on
the local pool with 1 and 2 workers and on a Dask LocalCluster with 2
workers, ``--repeats`` times in rotation (so a slow spell of the shared
machine hits every executor alike). Reported per executor: the median
wall time and its spread, runs per second (the closed-loop runs the tasks
made) and samples per second, and the scaling efficiency of 2 workers over 1
(runs/s with 2 over twice runs/s with 1). Start-up (spawning the workers,
starting the cluster) is inside the wall time: it is what a user waits for.
The reports are checked to be identical across executors.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from robotmpc.bench.tables import rerun_command, table_record
from robotmpc.experiments.study import run_study
from robotmpc.experiments.study_file import load_study
from robotmpc.native.arm import Arm
from robotmpc.runtime.executors import DaskExecutor, LocalExecutor
from robotmpc.runtime.files import write_text

CONFIGS = {
    "local-1": lambda: LocalExecutor(1),
    "local-2": lambda: LocalExecutor(2),
    "dask-2": lambda: DaskExecutor(workers=2),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path, dest="json_out")
    args = ap.parse_args(argv)
    study = load_study().with_counts(samples=args.samples)
    arm = Arm()
    seconds = {k: [] for k in CONFIGS}
    reports = {}
    for _ in range(args.repeats):
        for name, make in CONFIGS.items():
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                with make() as ex:
                    r = run_study(study, Path(tmp) / "s", ex, arm=arm, show_progress=False)
                seconds[name].append(time.perf_counter() - t0)
            reports[name] = {k: v for k, v in r.items() if k != "run_info"}
    same = all(rep == reports["local-1"] for rep in reports.values())
    runs = reports["local-1"]["runs"]
    out = {"samples": args.samples, "runs": runs, "repeats": args.repeats, "identical_reports": same, "executors": {}}
    for name, s in seconds.items():
        med = statistics.median(s)
        out["executors"][name] = {
            "seconds_median": round(med, 2),
            "seconds_min": round(min(s), 2),
            "seconds_max": round(max(s), 2),
            "runs_per_second": round(runs / med, 1),
            "samples_per_second": round(args.samples / med, 2),
        }
    one = out["executors"]["local-1"]["runs_per_second"]
    for name in ("local-2", "dask-2"):
        out["executors"][name]["efficiency_vs_local_1"] = round(
            out["executors"][name]["runs_per_second"] / (2 * one), 3
        )
    print(
        f"study throughput: {args.samples} samples, {runs} closed-loop runs each, {args.repeats} repeats; "
        f"identical reports: {same}"
    )
    for name, e in out["executors"].items():
        eff = f", efficiency {e['efficiency_vs_local_1']:.2f}" if "efficiency_vs_local_1" in e else ""
        print(
            f"  {name}: {e['seconds_median']} s (min {e['seconds_min']}, max {e['seconds_max']}), "
            f"{e['runs_per_second']} runs/s, {e['samples_per_second']} samples/s{eff}"
        )
    if args.json_out:
        labels = {
            "local-1": "local, 1 worker",
            "local-2": "local, 2 workers",
            "dask-2": "Dask `LocalCluster`, 2 workers",
        }
        rows = [
            [
                labels.get(name, name),
                f"{e['seconds_median']} [{e['seconds_min']}, {e['seconds_max']}]",
                str(e["runs_per_second"]),
                str(e["samples_per_second"]),
                f"{e['efficiency_vs_local_1']:.2f}" if "efficiency_vs_local_1" in e else "-",
            ]
            for name, e in out["executors"].items()
        ]
        columns = ["executor", "wall time, median [min, max] [s]", "runs/s", "samples/s"]
        columns += ["scaling efficiency vs 1 local worker"]
        notes = [
            f"{args.samples} samples, {runs} closed-loop runs each, {args.repeats} repeats in rotation; "
            f"the reports identical on every executor: {same}."
        ]
        record = table_record(rerun_command("benchmarks/study_throughput.py", argv), columns, rows, notes, data=out)
        write_text(args.json_out, json.dumps(record, indent=1) + "\n")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
