"""``robotmpc bench``: its command line around `robotmpc.bench.latency.run`
(called through the module, so a test may stand in for it there).

Parses and checks the options (one-line usage errors, before anything is
built or run), leaves out the peers that are not installed with one line
on stderr, runs the benchmark, prints its table (`robotmpc.bench.tables.table`)
and writes the ``robotmpc.bench/1`` record of ``--json``.
"""

from __future__ import annotations

import json
import sys

from ..runtime import files
from . import latency
from .latency import ALL, PEERS_MISSING
from .peers import choose
from .tables import table


def main(argv=None) -> int:
    """``robotmpc bench``; the exit code (2: a user-facing error, one line on stderr).

    Parameters
    ----------
    argv : list of str, optional
    """
    from ..experiments.robot_option import parse_joints, parse_locked
    from ..runtime.console import HelpFormatter, Parser  # one-line usage errors

    ap = Parser(
        prog="robotmpc bench",
        description="per-cycle latency of LQ, LM, LMT and peers",
        epilog="examples:\n  robotmpc bench --cycles 10000 --controllers lq,lmt,lmt-python --json bench.json\n"
        "  robotmpc bench --robot panda --cycles 2000\n"
        "  robotmpc bench --robot panda --cycles 1000 --controllers lmt,crocoddyl-50,crocoddyl-20 --floor-passes 0\n"
        "  robotmpc bench --robot my_arm.urdf --joints shoulder,elbow,wrist --locked grip=0 --cycles 2000",
        formatter_class=HelpFormatter,
    )
    ap.add_argument("--cycles", type=int, default=10000, help="timed cycles per controller (default 10000)")
    ap.add_argument(
        "--controllers",
        help=f"comma-separated subset of {','.join(ALL)} (default: all installed; crocoddyl-* with --robot only)",
    )
    ap.add_argument("--do-mpc-cycles", type=int, default=600, help="cycles of the do-mpc peer (default 600)")
    ap.add_argument("--floor-passes", type=int, default=10, help="passes of the pure-C replay (0: skip it; needs gcc)")
    ap.add_argument("--json", dest="json_out", help="write the robotmpc.bench/1 record here")
    ap.add_argument(
        "--robot",
        help="a bundled robot (panda, ur5) or a URDF file: its two LMT runs (late kick, torque push) "
        "instead of the paper's six",
    )
    ap.add_argument(
        "--joints", type=parse_joints, help="with a URDF: the chain, base to tip (default: every movable joint)"
    )
    ap.add_argument("--locked", type=parse_locked, help="with a URDF: JOINT=POSITION,... for the other movable joints")
    args = ap.parse_args(argv)
    if (args.joints is not None or args.locked) and args.robot is None:
        ap.error("--joints and --locked go with --robot PATH.urdf")
    if args.controllers is None:
        ctrls = latency.available()
        if "do-mpc" not in ctrls:
            print(f"robotmpc bench: do-mpc skipped: {PEERS_MISSING}", file=sys.stderr)
    else:
        ctrls = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    bad = [c for c in ctrls if c not in ALL]
    if bad or not ctrls:
        ap.error(f"unknown controllers {bad}; choose from {ALL}")
    ctrls, skipped = choose(ctrls, args.robot, args.controllers is not None, ap.error)  # Crocoddyl: a URDF robot
    if args.cycles < 1:
        ap.error("--cycles must be positive")
    if "do-mpc" in ctrls and "do-mpc" not in latency.available():
        ap.error(f"do-mpc: {PEERS_MISSING}")
    try:
        if args.json_out:
            files.check_target(args.json_out)  # before the run, not after it
        if skipped:  # said once the robot is known to be usable (an unusable one is a one-line error)
            latency.robot_scenarios(args.robot, args.joints, args.locked)
            print(skipped, file=sys.stderr)
        result = latency.run(
            ctrls,
            args.cycles,
            do_mpc_cycles=args.do_mpc_cycles,
            floor_passes=args.floor_passes,
            robot=args.robot,
            joints=args.joints,
            locked=args.locked,
        )
        print(table(result))
        if args.json_out:
            files.write_text(args.json_out, json.dumps(result, indent=1) + "\n")
            print(f"wrote {args.json_out}", file=sys.stderr)
    except (OSError, ValueError, RuntimeError) as exc:  # an output, a missing build or compiler
        print(f"robotmpc bench: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    return 0
