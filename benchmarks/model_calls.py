"""Time the compiled arm calls against CasADi's own Function call.

Usage: python benchmarks/model_calls.py [--calls N]

For each exposed function: median and p99 of N timed calls (perf_counter_ns,
after a warm-up) through `robotmpc.Arm` (ctypes into the generated C with
preallocated buffers) and through the in-process casadi.Function on the same
inputs, and the ratio of the medians. Calls are interleaved (one of each in
turn) so that machine noise hits both alike: compare the ratios. A second
table times the compiled calls alone, back to back, as a control loop makes
them (no CasADi call in between to evict them from the caches).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from robotmpc import Arm
from robotmpc.model.symbolic import build_functions


def _time_interleaved(fns, calls: int, warmup: int = 500):
    for _ in range(warmup):
        for f in fns:
            f()
    samples = np.empty((len(fns), calls))
    clock = time.perf_counter_ns
    for i in range(calls):
        for j, f in enumerate(fns):
            t0 = clock()
            f()
            samples[j, i] = clock() - t0
    return samples / 1e3  # microseconds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000)
    args = ap.parse_args(argv)
    arm = Arm()
    sym = build_functions(arm.params, prefix="casadi")
    x = np.array([0.3, 0.1, 0.2, -0.1])
    u = np.array([10.0, 2.0])
    q, dq, ddq = x[[0, 2]], x[[1, 3]], np.array([1.0, -1.0])
    A_out, B_out = np.empty((4, 4)), np.empty((4, 2))
    cases = {
        "linearize": (lambda: arm.linearize(x, u), lambda: sym["linearize"](x, u)),
        "linearize(out=)": (lambda: arm.linearize(x, u, out=(A_out, B_out)), lambda: sym["linearize"](x, u)),
        "step": (lambda: arm.step(x, u), lambda: sym["step"](x, u)),
        "plant_step": (lambda: arm.plant_step(x, u), lambda: sym["plant_step"](x, u)),
        "forward_dynamics": (lambda: arm.forward_dynamics(x, u), lambda: sym["forward_dynamics"](x, u)),
        "inverse_dynamics": (lambda: arm.inverse_dynamics(q, dq, ddq), lambda: sym["inverse_dynamics"](q, dq, ddq)),
    }
    print(
        f"robotmpc model calls, {args.calls} interleaved calls each, on {platform.processor() or platform.machine()}"
        f" ({platform.python_implementation()} {platform.python_version()})"
    )
    print("shared machine: absolute times are noisy, the ratio (same run, interleaved) is the figure to compare")
    print(f"{'function':<18} {'compiled p50':>12} {'p99':>8} {'casadi p50':>11} {'p99':>8} {'speed-up':>9}  [us]")
    for name, (fast, ref) in cases.items():
        s = _time_interleaved([fast, ref], args.calls)
        p50 = np.median(s, axis=1)
        p99 = np.percentile(s, 99, axis=1)
        print(f"{name:<18} {p50[0]:>12.2f} {p99[0]:>8.2f} {p50[1]:>11.2f} {p99[1]:>8.2f} {p50[1] / p50[0]:>8.1f}x")
    # Interleaving evicts each side's code and data from the caches for the
    # other; a control loop calls the compiled functions back to back, so
    # time them that way too.
    print("\ncompiled calls alone (back to back, as a control loop makes them):")
    print(f"{'function':<18} {'p50':>8} {'p99':>8}  [us]")
    for name, (fast, _) in cases.items():
        s = _time_interleaved([fast], args.calls)[0]
        print(f"{name:<18} {np.median(s):>8.2f} {np.percentile(s, 99):>8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
