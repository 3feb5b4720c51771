"""The C kernels against the CasADi code they replace, paired call by call.

Usage: python benchmarks/kernels.py [--sizes 14x7,12x6] [--robots panda,ur5] [--calls 3000] [--json FILE]

For each size, builds the CasADi flat entry points of the eleven pieces of the
gains (`robotmpc.native.kernels.KERNEL_FUNCTIONS`) into a temporary directory,
loads the kernels from the linear algebra library the controllers use, and
times each piece on the same seeded inputs, one call of each in turn
(perf_counter_ns through ctypes, which adds the same ~1 us to both): the p50
of each, their ratio, and the largest difference of their outputs relative to
the larger of 1 and the output's size. For each robot, the same for its
``linearize`` (csrc/tangent.c in the robot's model against CasADi's MX code
of the same RK4 tangent) at points of its box. Prints Markdown tables;
``--json`` writes them as one ``robotmpc.table/1`` record (`robotmpc report`
renders it).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from robotmpc.bench.tables import rerun_command, table_record, write_table
from robotmpc.control.linalg import CycleLinearAlgebra
from robotmpc.model import linalg_symbolic as ls
from robotmpc.native.kernels import KERNEL_FUNCTIONS
from robotmpc.native.model_codegen import FunctionSpec, generate_library, linalg_prefix
from robotmpc.native.shared_object import GuardedLibrary, NativeFunction


def _inputs(nx: int, nu: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)

    def spd(n, scale=1.0):
        m = rng.standard_normal((n, n))
        return scale * (m @ m.T / n + np.eye(n))

    small = {name: 0.3 * rng.standard_normal((nx, nx)) / np.sqrt(nx) for name in ("M", "M1", "M2", "F1", "F2")}
    return {
        "A": np.eye(nx) + 0.05 * rng.standard_normal((nx, nx)),
        "B": rng.standard_normal((nx, nu)),
        "Q": spd(nx),
        "R": spd(nu, 0.1),
        "X": spd(nx, 10.0),
        "G": spd(nx, 0.5),
        "H": spd(nx, 2.0),
        "K": 0.1 * rng.standard_normal((nu, nx)),
        "K_LQ": 0.1 * rng.standard_normal((nu, nx)),
        "K_ML": 0.01 * rng.standard_normal((nu, nx)),
        "C12": spd(nx),
        "C22": spd(nx),
        "X12": rng.standard_normal((nx, nx)),
        "X22": spd(nx, 3.0),
        "P_LQ": spd(nx, 5.0),
        **small,
    }


def compare(nx: int, nu: int, calls: int, scratch: Path) -> list[dict]:
    la = CycleLinearAlgebra(nx=nx, nu=nu)
    prefix = linalg_prefix(nx, nu)
    described = {**ls.build_riccati_steps(prefix, nx, nu), **ls.cost_steps(prefix, nx, nu)}
    specs = {name: FunctionSpec.from_casadi(name, described[name]).to_dict() for name in KERNEL_FUNCTIONS}
    # CasADi's own code for the same pieces, under its own prefix, in a scratch directory.
    ref_prefix = "casadi_" + prefix
    ref_fns = {**ls.build_riccati_steps(ref_prefix, nx, nu), **ls.cost_steps(ref_prefix, nx, nu)}
    ref_fns = {name: ref_fns[name] for name in KERNEL_FUNCTIONS}
    entry = generate_library(ref_prefix, "linalg-reference", {"nx": nx, "nu": nu}, ref_fns, scratch)
    ref_lib = GuardedLibrary(str(scratch / entry["library"]), lambda name: RuntimeError(name))
    table = _inputs(nx, nu)
    rows = []
    for name in KERNEL_FUNCTIONS:
        ours = NativeFunction(la._lib, specs[name], name)
        ref = NativeFunction(ref_lib, entry["functions"][name], name)
        f = described[name]
        for fn in (ours, ref):
            for i in range(f.n_in()):
                fn.load(i, table[f.name_in(i)])
        kernel, casadi = _paired(ours, ref, calls)
        diff = max(
            float(np.max(np.abs(o - r))) / max(1.0, float(np.max(np.abs(r)))) for o, r in zip(ours.outs, ref.outs)
        )
        rows.append({"name": name, "kernel_us": kernel, "casadi_us": casadi, "ratio": kernel / casadi, "diff": diff})
    return rows


def _paired(ours: NativeFunction, ref: NativeFunction, calls: int) -> tuple[float, float]:
    samples = np.empty((2, calls))
    for k in range(calls + 100):
        t0 = time.perf_counter_ns()
        ours.call()
        t1 = time.perf_counter_ns()
        ref.call()
        t2 = time.perf_counter_ns()
        if k >= 100:
            samples[0, k - 100], samples[1, k - 100] = (t1 - t0) * 1e-3, (t2 - t1) * 1e-3
    p50 = np.median(samples, axis=1)
    return float(p50[0]), float(p50[1])


def compare_linearize(name: str, calls: int, scratch: Path) -> dict:
    """The robot's compiled linearize (the kernel) against CasADi's MX code of the same tangent."""
    from robotmpc import robots
    from robotmpc.model import discretisation
    from robotmpc.model.robot_functions import build_functions

    robot = robots.describe(name)
    arm = robots.load(name)
    ref_fns = {"linearize": build_functions(robot, "casadi_linearize")["linearize"]}
    entry = generate_library("casadi_linearize", "linearize-reference", {"name": name}, ref_fns, scratch)
    ref_lib = GuardedLibrary(str(scratch / entry["library"]), lambda symbol: RuntimeError(symbol))
    ref = NativeFunction(ref_lib, entry["functions"]["linearize"], "linearize")
    x, u = discretisation.sample_points(robot, count=16, seed=5)
    times, diff = [], 0.0
    for k in range(len(x)):
        for fn in (arm._lin, ref):
            fn.load(0, x[k])
            fn.load(1, u[k])
        times.append(_paired(arm._lin, ref, max(1, calls // len(x))))
        diff = max(diff, *(float(np.max(np.abs(o - r))) for o, r in zip(arm._lin.outs, ref.outs)))
    kernel, casadi = np.median(np.array(times), axis=0)
    return {"name": name, "substeps": robot.substeps, "kernel_us": kernel, "casadi_us": casadi, "diff": diff}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="14x7,12x6", help="comma-separated NXxNU")
    ap.add_argument("--robots", default="panda,ur5", help="comma-separated bundled robots (their linearize)")
    ap.add_argument("--calls", type=int, default=3000, help="timed calls of each piece")
    ap.add_argument("--json", type=Path, help="write the table as a robotmpc.table/1 record")
    args = ap.parse_args(argv)
    table = []
    for size in args.sizes.split(","):
        nx, nu = (int(v) for v in size.split("x"))
        with tempfile.TemporaryDirectory(prefix="robotmpc-kernels-") as scratch:
            rows = compare(nx, nu, args.calls, Path(scratch))
        print(f"\n## {nx} states, {nu} inputs\n")
        print("| piece | kernel p50 [us] | CasADi p50 [us] | ratio | largest difference |\n|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['name']} | {r['kernel_us']:.2f} | {r['casadi_us']:.2f} | {r['ratio']:.2f} | {r['diff']:.1e} |")
            table.append(
                [
                    size,
                    r["name"],
                    f"{r['kernel_us']:.2f}",
                    f"{r['casadi_us']:.2f}",
                    f"{r['ratio']:.2f}",
                    f"{r['diff']:.1e}",
                ]
            )
    if args.robots:
        print("\n## linearize\n")
        print("| robot | substeps | kernel p50 [us] | CasADi p50 [us] | ratio | largest difference |")
        print("|---|---|---|---|---|---|")
        for name in args.robots.split(","):
            with tempfile.TemporaryDirectory(prefix="robotmpc-kernels-") as scratch:
                r = compare_linearize(name, args.calls, Path(scratch))
            ratio = r["kernel_us"] / r["casadi_us"]
            print(
                f"| {name} | {r['substeps']} | {r['kernel_us']:.2f} | {r['casadi_us']:.2f} | {ratio:.2f} | "
                f"{r['diff']:.1e} |"
            )
            what = f"{name} ({r['substeps']} substeps)"
            table.append(
                [
                    what,
                    "linearize",
                    f"{r['kernel_us']:.2f}",
                    f"{r['casadi_us']:.2f}",
                    f"{ratio:.2f}",
                    f"{r['diff']:.1e}",
                ]
            )
    if args.json:
        columns = ["size", "piece", "kernel p50 [us]", "CasADi p50 [us]", "ratio", "largest difference"]
        notes = ["paired call by call through ctypes (about 1 us of each time is the call)"]
        write_table(args.json, table_record(rerun_command("benchmarks/kernels.py", argv), columns, table, notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
