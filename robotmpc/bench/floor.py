"""The pure-C floor of the control cycle: record, compile, replay.

``make bench-c`` (benchmarks/cycle_floor.py) and ``robotmpc bench`` (its
``c_floor`` entry) call `floor`:

1. Runs the six paper scenarios with the C backend and records every
   cycle's inputs (dx, x, u_prev, the U_N window, the tail before the
   cycle) and outputs (du, alpha, beta, status) into ``cycles.bin``.
2. Compiles robotmpc/native/csrc/cycle_bench.c against the generated header and shared
   object of the paper layout's cycle library (gcc, no Python at run time).
3. Replays the recording through the C cycle ``--passes`` times and prints
   the percentiles per controller (JSON, schema ``robotmpc.bench.latency-c/2``),
   whether the replay's outputs equal the Python calls' bit for bit, and
   the same cycles called from Python through the C backend (one pass).
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np

from ..control.interpolation import CONTROLLERS
from ..experiments.scenarios import paper_scenarios
from ..model import contract
from ..native.arm import Arm
from ..native.cycle_codegen import cycle_prefix
from ..native.manifest import REPO_ROOT, default_directory
from ..sim.simulation import simulate

BENCH_C = Path(__file__).resolve().parents[1] / "native" / "csrc" / "cycle_bench.c"
IDS = {"lq": 0, "lm": 1, "lmt": 2}
STATUS_IDS = {
    "optimal-unconstrained": 0,
    "optimal-constrained": 1,
    "infeasible-recovered": 2,
    "solver-failed-recovered": 3,
}


class Recorder:
    """Wraps a C-backend controller; records each cycle's inputs and outputs."""

    def __init__(self, inner):
        self.inner, self.config, self.name = inner, inner.config, inner.name
        self.rows, self.outputs, self.calls = [], [], []

    def reset(self):
        self.inner.reset()

    def compute(self, dx, u_nominal=None, **kw):
        tail = self.inner._cycle.tail
        res = self.inner.compute(dx, u_nominal, **kw)
        head = [IDS[self.name], 1.0 if not self.rows else 0.0, 0.0 if tail is None else 1.0]
        self.rows.append(
            np.concatenate(
                [head, np.zeros(len(dx)) if tail is None else tail, dx, kw["x"], kw["u_prev"], np.ravel(u_nominal)]
            )
        )
        self.outputs.append(np.concatenate([res.du, [res.alpha, res.beta, STATUS_IDS[res.status.value]]]))
        self.calls.append((np.array(dx), np.array(u_nominal), dict(kw)))
        return res


def record(arm: Arm, scenarios=None):
    """The runs of ``scenarios`` (default: the six paper runs) through the C backend:
    (rows, outputs, recorders)."""
    rows, outputs, recs = [], [], []
    for sc in scenarios if scenarios is not None else paper_scenarios():
        rec = Recorder(CONTROLLERS[sc.controller](sc.controller_config, arm=arm, backend="c"))
        simulate(arm, rec, sc.trajectory, sc.disturbance, sc.duration, sc.stability)
        rows += rec.rows
        outputs += rec.outputs
        recs.append(rec)
    return np.array(rows), np.array(outputs), recs


def write_cycles(path: Path, rows: np.ndarray, config) -> None:
    head = np.array([4, len(rows), config.nx, config.nu, config.horizon], dtype="<i8")
    settings = np.concatenate(
        [
            np.ravel(config.Q),
            np.ravel(config.R),
            config.u_max,
            [config.ml_factor, config.riccati_tol, config.osqp.simplex_tol, config.osqp.constraint_tol],
            contract.state_bound(config.nu),
            contract.deviation_bound(config.nu),
            [contract.TORQUE_BOUND, contract.MODEL_BOUND, config.deadline_us],
        ]
    )
    with open(path, "wb") as f:
        f.write(head.tobytes())
        f.write(np.ascontiguousarray(settings, dtype="<f8").tobytes())
        f.write(np.ascontiguousarray(rows, dtype="<f8").tobytes())


def compile_bench(out: Path, directory: Path, prefix: str) -> Path:
    exe = out / "cycle_bench"
    cmd = [
        "gcc",
        "-O2",
        "-std=c99",
        "-Wall",
        "-Wextra",
        f"-I{directory}",
        f'-DCYCLE_HEADER="{prefix}_cycle.h"',
        f"-DPFX={prefix}",
        str(BENCH_C),
        f"-L{directory}",
        f"-l:lib{prefix}.so",
        f"-Wl,-rpath,{directory.resolve()}",
        "-o",
        str(exe),
    ]
    subprocess.run(cmd, check=True)
    return exe


def python_calls(recs, arm, backend: str) -> dict:
    """The recorded calls again from Python (fresh controllers, as recorded)."""
    out = {}
    for rec in recs:
        ctrl = CONTROLLERS[rec.name](rec.config, arm=arm, backend=backend)
        ctrl.warm_up()
        ts = out.setdefault(rec.name, [])
        for dx, U, kw in rec.calls:
            t0 = time.perf_counter_ns()
            ctrl.compute(dx, U, **kw)
            ts.append(time.perf_counter_ns() - t0)
    return {
        k: {"p50_us": round(float(np.median(v)) / 1e3, 3), "p99_us": round(float(np.percentile(v, 99)) / 1e3, 3)}
        for k, v in out.items()
    }


def floor(passes: int = 20, out_dir: Path | None = None, directory: Path | None = None, scenarios=None) -> dict:
    """Record, compile, replay; the ``robotmpc.bench.latency-c/2`` record.

    ``scenarios`` (default: the paper's six) must share one arm and one
    controller configuration apart from the controller (a robot's bench runs).
    """
    out_dir = Path(out_dir) if out_dir is not None else REPO_ROOT / "build"
    directory = Path(directory) if directory is not None else default_directory()
    out_dir.mkdir(parents=True, exist_ok=True)
    scenarios = scenarios if scenarios is not None else paper_scenarios()
    arm = Arm(scenarios[0].arm, directory=directory)
    rows, outputs, recs = record(arm, scenarios)
    cycles = out_dir / "cycles.bin"
    write_cycles(cycles, rows, scenarios[0].controller_config)
    exe = compile_bench(out_dir, directory, cycle_prefix(arm.params))
    replayed = out_dir / "cycles_out.bin"
    proc = subprocess.run([str(exe), str(cycles), str(passes), str(replayed)], capture_output=True, text=True)
    if proc.returncode not in (0, 1) or not proc.stdout.strip():
        raise RuntimeError(f"cycle_bench failed ({proc.returncode}): {proc.stderr}")
    result = json.loads(proc.stdout)
    got = np.fromfile(replayed, dtype="<f8").reshape(outputs.shape)
    result["bit_identical_to_python_call"] = bool(np.array_equal(got, outputs))
    result["python_call_c_backend"] = python_calls(recs, arm, "c")
    return result
