"""Command line: ``robotmpc simulate | reproduce | bench | stress``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def _simulate(args) -> int:
    from .arm import Arm
    from .figures import plot_run
    from .runs import run_record, run_scenario, write_json
    from .scenarios import load_scenario

    sc = load_scenario(args.scenario)
    if args.controller:
        sc = sc.with_controller(args.controller)
    if args.backend:
        sc = sc.with_backend(args.backend)
    arm = Arm(sc.arm)
    t0 = time.perf_counter()
    res = run_scenario(sc, arm)
    elapsed = time.perf_counter() - t0
    rec = run_record(sc, res)
    write_json(args.out, rec)
    if args.plot:
        plot_run(rec, args.plot)
    s = res.summary
    print(f"{sc.name} ({sc.controller}, {res.backend or 'python'} backend): "
          f"{'stable' if s.stable else 'UNSTABLE'}, J = {s.J:.1f}, "
          f"max tracking error {s.max_tracking_error:.4f} rad, saturated {s.saturated_steps} steps, "
          f"infeasible {s.infeasible_steps} steps; {s.steps} periods simulated in {elapsed:.2f} s -> {args.out}")
    if s.stop_reason:
        print(f"  stopped ({s.verdict}) at t = {s.diverged_at:.2f} s: {s.stop_reason}")
    return 0


def _reproduce(args) -> int:
    from .reproduce import reproduce

    res = reproduce(args.out, with_sweep=not args.no_sweep, with_robustness=not args.no_robustness)
    for c in res["claims"]:
        print(f"{'HOLDS ' if c['holds'] else 'FAILS '} {c['id']}: {c['evidence']}")
    print(f"wrote {Path(args.out) / 'results.md'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="robotmpc", description="Fast constrained predictive control for robot arms")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("simulate", help="run one scenario file")
    p.add_argument("scenario", type=Path)
    p.add_argument("--controller", choices=["lq", "lm", "lmt", "mpc"])
    p.add_argument("--backend", choices=["c", "python"],
                   help="where the cycle runs: the generated C (the scenario default) or the Python reference")
    p.add_argument("--out", type=Path, required=True, help="run record (JSON, schema robotmpc.run/1)")
    p.add_argument("--plot", type=Path, help="figure (PNG)")
    p.set_defaults(func=_simulate)
    p = sub.add_parser("reproduce", help="run every paper scenario, the claims and the sweep")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--no-sweep", action="store_true", help="skip the disturbance sweep")
    p.add_argument("--no-robustness", action="store_true",
                   help="skip the robustness study on mismatched plants (it needs MuJoCo)")
    p.set_defaults(func=_reproduce)
    sub.add_parser("bench", help="real-time latency benchmark (robotmpc bench --help)", add_help=False)
    sub.add_parser("stress", help="seeded closed loops with injected faults, counted (robotmpc stress --help)",
                   add_help=False)
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["bench"]:
        # The benchmark owns its options (shared with benchmarks/latency.py).
        from .bench import main as bench_main

        return bench_main(argv[1:])
    if argv[:1] == ["stress"]:
        from .stress import main as stress_main  # its options are shared with benchmarks/stress.py

        return stress_main(argv[1:])
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, RuntimeError, ArithmeticError, OSError) as exc:
        # Bad input (robotmpc.contract.InputError is a ValueError), a missing
        # build, a file that cannot be read or written: one line, exit code 2.
        print(f"robotmpc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"robotmpc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
