"""The pure-C floor of the control cycle: record, compile, replay (`make bench-c`).

Usage: python benchmarks/cycle_floor.py [--repeats 20] [--out-dir build] [--directory generated]

1. Runs the paper's LQ scenarios (lq-late, lq-early) with the C backend and
   records every cycle's inputs (dx, x, u_prev) into ``cycles.bin``.
2. Compiles benchmarks/cycle_bench.c against the generated header and shared
   object of the cycle library (gcc, no Python at run time).
3. Replays the recording through the C cycle ``--repeats`` times per cycle
   and prints the percentiles (JSON, schema ``robotmpc.bench-c/1``), beside
   the same cycles called from Python through the C backend.

So far the C cycle runs LQ only (issue 10, step 1).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from robotmpc import Arm
from robotmpc.controllers import LQ
from robotmpc.cycle_codegen import cycle_prefix
from robotmpc.manifest import default_directory
from robotmpc.scenarios import paper_scenarios

ROOT = Path(__file__).resolve().parents[1]


class Recorder:
    """Wraps a controller; records each cycle's (dx, x, u_prev) and du."""

    def __init__(self, inner):
        self.inner, self.config, self.name = inner, inner.config, inner.name
        self.inputs, self.du = [], []

    def reset(self):
        self.inner.reset()

    def compute(self, dx, u_nominal=None, **kw):
        res = self.inner.compute(dx, u_nominal, **kw)
        self.inputs.append(np.concatenate([dx, kw["x"], kw["u_prev"]]))
        self.du.append(res.du.copy())
        return res


def record(arm: Arm, scenarios=("lq-late", "lq-early")) -> tuple[np.ndarray, np.ndarray]:
    """Inputs (K, 10) and the C backend's du (K, 2) of the paper's LQ runs."""
    from robotmpc.simulation import simulate

    inputs, du = [], []
    for sc in paper_scenarios():
        if sc.name not in scenarios:
            continue
        rec = Recorder(LQ(sc.controller_config, arm=arm, backend="c"))
        simulate(arm, rec, sc.trajectory, sc.disturbance, sc.duration, sc.stability)
        inputs += rec.inputs
        du += rec.du
    return np.array(inputs), np.array(du)


def write_cycles(path: Path, inputs: np.ndarray, controller: int = 0) -> None:
    head = np.array([len(inputs), 4, 2, controller], dtype="<i8")
    with open(path, "wb") as f:
        f.write(head.tobytes())
        f.write(np.ascontiguousarray(inputs, dtype="<f8").tobytes())


def compile_bench(out: Path, directory: Path, prefix: str) -> Path:
    exe = out / "cycle_bench"
    cmd = ["gcc", "-O2", "-std=c99", "-Wall", "-Wextra", f"-I{directory}", f'-DCYCLE_HEADER="{prefix}_cycle.h"',
           f"-DPFX={prefix}", str(ROOT / "benchmarks" / "cycle_bench.c"), f"-L{directory}", f"-l:lib{prefix}.so",
           f"-Wl,-rpath,{directory.resolve()}", "-o", str(exe)]
    subprocess.run(cmd, check=True)
    return exe


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="replays of each recorded cycle")
    ap.add_argument("--out-dir", type=Path, default=ROOT / "build")
    ap.add_argument("--directory", type=Path, default=default_directory(), help="generated-code directory")
    args = ap.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    arm = Arm(directory=args.directory)
    inputs, du_python = record(arm)
    cycles = args.out_dir / "cycles.bin"
    write_cycles(cycles, inputs)
    exe = compile_bench(args.out_dir, args.directory, cycle_prefix(arm.params))
    outputs = args.out_dir / "cycles_du.bin"
    proc = subprocess.run([str(exe), str(cycles), str(args.repeats), str(outputs)], capture_output=True, text=True,
                          check=True)
    floor = json.loads(proc.stdout)
    du_c = np.fromfile(outputs, dtype="<f8").reshape(-1, 2)
    floor["bit_identical_to_python_call"] = bool(np.array_equal(du_c, du_python))
    # The same cycles through Python (C backend and Python backend), for the ratio.
    for backend in ("c", "python"):
        ctrl = LQ(arm=arm, backend=backend)
        ts = []
        for _ in range(max(1, args.repeats // 4)):
            for row in inputs:
                t0 = time.perf_counter_ns()
                ctrl.compute(row[:4], x=row[4:8], u_prev=row[8:10])
                ts.append(time.perf_counter_ns() - t0)
        ts = np.array(ts) / 1e3
        floor[f"python_{backend}_backend_p50_us"] = round(float(np.median(ts)), 3)
        floor[f"python_{backend}_backend_p99_us"] = round(float(np.percentile(ts, 99)), 3)
    print(json.dumps(floor))
    return 0 if floor["bit_identical_to_python_call"] and floor["failures"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
