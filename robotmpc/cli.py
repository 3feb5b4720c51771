"""Command line: ``robotmpc simulate | reproduce | map | study | bench | stress``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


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


def _executor(args):
    from .executors import make_executor

    return make_executor(args.executor, args.workers, args.scheduler)


def _map(args) -> int:
    from .margin_map import lmt_vs_lm, margin_map, onset_grid

    start, stop, step = args.onsets
    onsets = onset_grid(start, stop, step)
    with _executor(args) as ex:
        m = margin_map(args.out, ex, onsets, tuple(args.controllers), tuple(args.channels), args.window,
                       args.bisection_steps, args.base, args.resume)
    from .console import print_table

    rows = []
    for ch, e in m["channels"].items():
        for c in m["controllers"]:
            v = e["margins"][c]
            rows.append([ch, c.upper(), f"{min(v):.4f}", f"{np.median(v):.4f}", f"{max(v):.4f}"])
        if "lmt_minus_lm" in e:
            d = lmt_vs_lm(e, 1e-12)
            rows.append([ch, "LMT - LM", f"above at {d['above']}", f"below at {d['below']}", f"mean {d['mean']:+.4f}"])
    print_table(f"margin map: {len(onsets)} onsets, {m['run_info']['tasks']} tasks in {m['run_info']['seconds']} s "
                f"({m['run_info']['executor']}, {m['run_info']['workers']} workers)",
                ["channel", "controller", "min", "median", "max"], rows)
    print(f"wrote {Path(args.out) / 'map.json'}, map.md, map.png")
    return 0


def _study(args) -> int:
    from .console import print_table
    from .study import run_study
    from .study_file import load_study

    st = load_study(args.file).with_counts(args.samples, args.seed)
    with _executor(args) as ex:
        r = run_study(st, args.out, ex, resume=args.resume)
    rows = [[cid, "-" if v["holds"] is None else f"{100 * v['holds']:.1f}%",
             f"[{100 * v['ci_low']:.1f}, {100 * v['ci_high']:.1f}]", str(v["n"])] for cid, v in r["claims"].items()]
    info = r["run_info"]
    print_table(f"study {r['study']}: {r['samples']} samples (seed {r['seed']}), {r['valid_samples']} valid; "
                f"{info['samples_run_now']} run now in {info['seconds']} s ({info['executor']}, {info['workers']} workers)",
                ["claim", "holds", "95% Wilson", "n"], rows)
    print(f"wrote {Path(args.out) / 'study.json'}, study.md, samples/")
    return 0


def _executor_options(p) -> None:
    p.add_argument("--executor", choices=["local", "dask"], default="local",
                   help="local: a process pool (default); dask: dask.distributed (pip install 'robotmpc[dask]')")
    p.add_argument("--workers", type=int, help="worker processes (local: default the CPU count; dask: the "
                   "LocalCluster's, default 2)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (with --executor dask); without it a "
                   "LocalCluster is started")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in the same --out")


def _onsets(text: str):
    try:
        parts = [float(v) for v in text.split(":")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:STOP:STEP in seconds, got {text!r}") from None
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected START:STOP:STEP in seconds, got {text!r}")
    return parts


def _names(known):
    def parse(text: str):
        names = [v.strip() for v in text.split(",") if v.strip()]
        bad = [v for v in names if v not in known]
        if bad or not names:
            raise argparse.ArgumentTypeError(f"expected a comma-separated subset of {','.join(known)}, got {text!r}")
        return names
    return parse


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
    p = sub.add_parser("map", help="each controller's largest rejected disturbance against its onset",
                       epilog="example: robotmpc map --out results/map --workers 2\n"
                              "         robotmpc map --out m --onsets 3.0:3.4:0.2 --controllers lm,lmt --channels state",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="directory: map.json (robotmpc.map/1), map.md, map.png, tasks/")
    p.add_argument("--onsets", type=_onsets, default=[0.5, 5.0, 0.1], metavar="START:STOP:STEP",
                   help="disturbance onsets [s] (default 0.5:5.0:0.1)")
    p.add_argument("--controllers", type=_names(("lq", "lm", "lmt", "mpc")), default=["lq", "lm", "lmt", "mpc"],
                   help="comma-separated (default lq,lm,lmt,mpc)")
    p.add_argument("--channels", type=_names(("state", "torque")), default=["state", "torque"],
                   help="comma-separated (default state,torque)")
    p.add_argument("--window", type=float, default=0.2, help="disturbance window length [s] (default 0.2, the paper's)")
    p.add_argument("--bisection-steps", type=int, default=7, help="bisection steps per margin (default 7)")
    p.add_argument("--base", default="lmt-late", help="bundled scenario name or scenario file (default lmt-late)")
    _executor_options(p)
    p.set_defaults(func=_map)
    p = sub.add_parser("study", help="Monte-Carlo study of the paper's claims over its free choices",
                       epilog="example: robotmpc study --out results/study --samples 300 --seed 0\n"
                              "         robotmpc study my-study.toml --out s --executor dask --scheduler tcp://host:8786",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", nargs="?", type=Path, help="study file (TOML; default: the bundled free-choices.toml)")
    p.add_argument("--out", type=Path, required=True, help="directory: study.json (robotmpc.study/1), study.md, samples/")
    p.add_argument("--samples", type=int, help="samples (default: the study file's)")
    p.add_argument("--seed", type=int, help="seed (default: the study file's)")
    _executor_options(p)
    p.set_defaults(func=_study)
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
        kept = (f"; the finished tasks are kept in {args.out}: the same command with --resume continues"
                if args.command in ("map", "study") else "")
        print(f"robotmpc {args.command}: interrupted{kept}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
