"""Command line: ``robotmpc simulate | scenarios | robots | plot | reproduce | map | study | report | codegen | bench | stress``.

This module parses; `robotmpc.commands` does. Every command's ``--help``
ends with an example; every user-facing error is one line on stderr and exit
code 2, an interrupt exit code 130.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import commands
from ._version import __version__
from .experiments.robot_option import CYCLE_POLICIES, parse_joints, parse_locked
from .runtime.console import HelpFormatter, Parser


def _executor_options(p) -> None:
    p.add_argument(
        "--executor",
        choices=["local", "dask"],
        default="local",
        help="local: a process pool (default); dask: dask.distributed (pip install 'robotmpc[dask]')",
    )
    p.add_argument(
        "--workers",
        type=int,
        help="worker processes (local: default the CPU count; dask: the LocalCluster's, default 2)",
    )
    p.add_argument(
        "--scheduler",
        help="address of a running Dask scheduler (with --executor dask); without it a LocalCluster is started",
    )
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


def _command(sub, name: str, help: str, examples: list[str]):
    return sub.add_parser(
        name,
        help=help,
        description=help[:1].upper() + help[1:] + ".",
        epilog="example" + ("s" if len(examples) > 1 else "") + ":\n" + "\n".join(f"  {e}" for e in examples),
        formatter_class=HelpFormatter,
    )


def parser() -> argparse.ArgumentParser:
    """The command line (`main` runs it)."""
    ap = Parser(
        prog="robotmpc",
        description="Fast constrained predictive control for robot arms, on generated C.",
        epilog="example:\n  robotmpc scenarios\n  robotmpc simulate lmt-late\n\n`robotmpc COMMAND --help` for each command.",
        formatter_class=HelpFormatter,
    )
    ap.add_argument("--version", action="version", version=f"robotmpc {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = _command(
        sub,
        "simulate",
        "run one scenario file and print its summary",
        [
            "robotmpc simulate lmt-late",
            "robotmpc simulate my-scenario.toml --controller lq --out run.json --plot run.png",
        ],
    )
    p.add_argument(
        "scenario",
        type=Path,
        help="scenario file (TOML), or the name of a bundled one (`robotmpc scenarios` lists them)",
    )
    p.add_argument("--controller", choices=["lq", "lm", "lmt", "mpc"], help="instead of the file's")
    p.add_argument(
        "--backend",
        choices=["c", "python"],
        help="where the cycle runs: the generated C (the scenario default) or the Python reference",
    )
    p.add_argument("--out", type=Path, help="also write the run record (JSON, schema robotmpc.run/1)")
    p.add_argument("--plot", type=Path, help="also draw the run (PNG)")
    p.set_defaults(func=commands.simulate)
    p = _command(sub, "scenarios", "list the bundled scenario files", ["robotmpc scenarios"])
    p.set_defaults(func=commands.scenarios)
    p = _command(sub, "robots", "list the bundled robots", ["robotmpc robots", "robotmpc robots --json"])
    p.add_argument(
        "--json", action="store_true", help="print JSON (schema robotmpc.robots/1): name, dof, urdf, joints, limits"
    )
    p.set_defaults(func=commands.robots)
    p = _command(
        sub, "plot", "redraw a saved run record", ["robotmpc plot run.json", "robotmpc plot run.json --out fig.png"]
    )
    p.add_argument("run", type=Path, help="run record (from robotmpc simulate --out)")
    p.add_argument("--out", type=Path, help="figure (PNG; default: the run record's name with .png)")
    p.set_defaults(func=commands.plot)
    p = _command(
        sub,
        "reproduce",
        "run every paper scenario, the claims and the sweep",
        [
            "robotmpc reproduce --out results",
            "robotmpc reproduce --no-sweep --no-robustness --out quick",
            "robotmpc reproduce --robot panda --out results/panda",
        ],
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        help="directory: results.md, results.json, runs/, figures (default results)",
    )
    p.add_argument("--no-sweep", action="store_true", help="skip the disturbance sweep")
    p.add_argument(
        "--no-robustness", action="store_true", help="skip the robustness study on mismatched plants (it needs MuJoCo)"
    )
    p.add_argument(
        "--robot",
        choices=["panda", "ur5"],
        help="instead of the paper's runs: a bundled robot's table (LQ, LM, LMT, MPC; a sweep; a coarse margin map)",
    )
    p.add_argument("--no-map", action="store_true", help="with --robot: skip the margin map")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr (the claims still print)")
    p.set_defaults(func=commands.reproduce)
    p = _command(
        sub,
        "codegen",
        "describe, generate and build every compiled library (what `make codegen` runs), or one robot's",
        [
            "robotmpc codegen",
            "robotmpc codegen --dir /opt/robotmpc/generated",
            "robotmpc codegen --robot panda",
            "robotmpc codegen --robot my_arm.urdf --joints shoulder,elbow,wrist --locked grip=0 --policies saturate,soft",
        ],
    )
    p.add_argument(
        "--dir",
        type=Path,
        help="generated-code directory (default: $ROBOTMPC_GENERATED_DIR, the "
        "checkout's generated/, or the per-user cache)",
    )
    p.add_argument("--cc", default="gcc", help="C compiler (default gcc)")
    p.add_argument(
        "--robot",
        help="only this robot's libraries (its model, the linear algebra of its size, its C cycle): "
        "a bundled robot (robotmpc robots lists them) or a URDF file",
    )
    p.add_argument(
        "--joints", type=parse_joints, help="with a URDF: the chain, base to tip (default: every movable joint)"
    )
    p.add_argument("--locked", type=parse_locked, help="with a URDF: JOINT=POSITION,... for the other movable joints")
    p.add_argument(
        "--policies",
        type=_names(tuple(CYCLE_POLICIES)),
        help=f"with --robot: the C cycle's infeasibility policies, comma-separated subset of "
        f"{','.join(CYCLE_POLICIES)} (default saturate)",
    )
    for flag, kind, default, unit in (
        ("--dt", float, "0.01", "the controller's sampling period [s]"),
        ("--substeps", int, "a bundled robot's own, 8 for a URDF", "RK4 substeps per period of the controller's model"),
        ("--plant-substeps", int, "16", "RK4 substeps per period of the simulated plant"),
    ):
        p.add_argument(flag, type=kind, help=f"with --robot: {unit} (default {default})")
    p.set_defaults(func=commands.codegen)
    p = _command(
        sub,
        "map",
        "each controller's largest rejected disturbance against its onset",
        [
            "robotmpc map --out results/map --workers 2",
            "robotmpc map --out m --onsets 3.0:3.4:0.2 --controllers lm,lmt --channels state",
        ],
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results/map"),
        help="directory: map.json (robotmpc.map/1), map.md, map.png, tasks/ (default results/map)",
    )
    p.add_argument(
        "--onsets",
        type=_onsets,
        default=[0.5, 5.0, 0.1],
        metavar="START:STOP:STEP",
        help="disturbance onsets [s] (default 0.5:5.0:0.1)",
    )
    p.add_argument(
        "--controllers",
        type=_names(("lq", "lm", "lmt", "mpc")),
        default=["lq", "lm", "lmt", "mpc"],
        help="comma-separated (default lq,lm,lmt,mpc)",
    )
    p.add_argument(
        "--channels",
        type=_names(("state", "torque")),
        default=["state", "torque"],
        help="comma-separated (default state,torque)",
    )
    p.add_argument("--window", type=float, default=0.2, help="disturbance window length [s] (default 0.2, the paper's)")
    p.add_argument("--bisection-steps", type=int, default=7, help="bisection steps per margin (default 7)")
    p.add_argument("--base", default="lmt-late", help="bundled scenario name or scenario file (default lmt-late)")
    _executor_options(p)
    p.set_defaults(func=commands.margin_map)
    p = _command(
        sub,
        "study",
        "Monte-Carlo study of the paper's claims over its free choices",
        [
            "robotmpc study --out results/study --samples 300 --seed 0",
            "robotmpc study my-study.toml --out s --executor dask --scheduler tcp://host:8786",
        ],
    )
    p.add_argument("file", nargs="?", type=Path, help="study file (TOML; default: the bundled free-choices.toml)")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results/study"),
        help="directory: study.json (robotmpc.study/1), study.md, samples/ (default results/study)",
    )
    p.add_argument("--samples", type=int, help="samples (default: the study file's)")
    p.add_argument("--seed", type=int, help="seed (default: the study file's)")
    _executor_options(p)
    p.set_defaults(func=commands.study)
    p = _command(
        sub,
        "report",
        "Markdown tables from the results' JSON records (reproduce, map, study, bench, stress, mutation)",
        [
            "robotmpc report results",
            "robotmpc report results/map/map.json bench-*.json --out report.md",
        ],
    )
    p.add_argument("paths", nargs="+", type=Path, help="JSON records, or directories searched for them")
    p.add_argument("--out", type=Path, help="write the report here (default: print it)")
    p.set_defaults(func=commands.report)
    sub.add_parser("bench", help="real-time latency benchmark (robotmpc bench --help)", add_help=False)
    sub.add_parser(
        "stress", help="seeded closed loops with injected faults, counted (robotmpc stress --help)", add_help=False
    )
    return ap


def _stress(argv: list[str]) -> int:
    """``robotmpc stress``: its own options (shared with benchmarks/stress.py),
    the ``--json`` target checked before the run, errors one line."""
    from .bench.stress import main as stress_main
    from .runtime import files

    class Lenient(argparse.ArgumentParser):
        def error(self, message):
            raise LookupError(message)  # stress's own parser will say what is wrong

    pre = Lenient(add_help=False)  # only --json, as stress's parser reads it
    pre.add_argument("--json", type=Path, dest="json_out")
    try:
        json_out = pre.parse_known_args(argv)[0].json_out
    except LookupError:
        json_out = None
    try:
        if json_out is not None:
            files.check_target(json_out)
        return stress_main(argv)
    except (ValueError, OSError) as exc:
        print(f"robotmpc stress: error: {exc}", file=sys.stderr)
        return 2


def main(argv: list[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``robotmpc`` (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0, 1 for a benchmark that counted failures, 2 for a
        user-facing error (one line on stderr), 130 for an interrupt.
    """
    ap = parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["bench"]:
        # The benchmark owns its options (shared with benchmarks/latency.py).
        from .bench.bench_command import main as bench_main

        return bench_main(argv[1:])
    if argv[:1] == ["stress"]:
        return _stress(argv[1:])
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, RuntimeError, ArithmeticError, OSError) as exc:
        # Bad input (robotmpc.model.contract.InputError is a ValueError), a missing
        # build, a file that cannot be read or written: one line, exit code 2.
        print(f"robotmpc {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        kept = (
            f"; the finished tasks are kept in {args.out}: the same command with --resume continues"
            if args.command in ("map", "study")
            else ""
        )
        print(f"robotmpc {args.command}: interrupted{kept}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
