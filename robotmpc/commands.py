"""What each ``robotmpc`` command does (`robotmpc.cli` parses the command line)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .runtime import files


def simulate(args) -> int:
    """``robotmpc simulate``: one run and its summary. Every compiled library
    the run needs is loaded (built on first use) before its clock starts, so
    the summary's time is the run's; a build's time is shown apart."""
    from .experiments.figures import plot_run
    from .experiments.runs import prepare_run, run_prepared, run_record, write_json
    from .experiments.scenarios import load_scenario
    from .native.arm import Arm
    from .native.locate import recording_builds
    from .runtime.console import print_table

    for path in (args.out, args.plot):
        if path is not None:
            files.check_target(path)  # before the run, not after it
    sc = load_scenario(bundled_or_path(args.scenario))
    if args.controller:
        sc = sc.with_controller(args.controller)
    if args.backend:
        sc = sc.with_backend(args.backend)
    with recording_builds() as builds:
        prepared = prepare_run(sc, Arm(sc.arm))  # the arm, the plant, the controller: any build is done here
        built = sum(b.seconds for b in builds)
        t0 = time.perf_counter()
        res = run_prepared(prepared)
        in_run = sum(b.seconds for b in builds) - built  # a build inside the run (none expected): not the run's time
        elapsed = time.perf_counter() - t0 - in_run
    rec = run_record(sc, res)
    if args.out is not None:
        write_json(args.out, rec)
    if args.plot:
        plot_run(rec, args.plot)
    s = res.summary
    rows = [
        ["verdict", s.verdict + ("" if s.stable else " (UNSTABLE)")],
        ["J", f"{s.J:.1f}"],
        ["max tracking error [rad]", f"{s.max_tracking_error:.4f}"],
        ["final tracking error [rad]", f"{s.final_tracking_error:.2g}"],
        ["saturated / infeasible steps", f"{s.saturated_steps} / {s.infeasible_steps}"],
        ["max |u| [N m]", ", ".join(f"{v:.1f}" for v in s.max_abs_u)],
        ["periods", f"{s.steps} in {elapsed:.2f} s"],
    ]
    if builds:  # first use: compiled before the run, timed apart from it
        rows.append(["built first", f"{sum(b.seconds for b in builds):.1f} s: " + "; ".join(b.what for b in builds)])
    if s.stop_reason:
        rows.append(["stopped", f"at t = {s.diverged_at:.2f} s: {s.stop_reason}"])
    print_table(f"{sc.name}: {sc.controller.upper()} on the {res.backend or 'python'} backend", ["", ""], rows)
    for what, path in (("run record", args.out), ("figure", args.plot)):
        if path is not None:
            print(f"wrote {what} {path}")
    return 0


def bundled_or_path(arg: Path) -> Path:
    """A scenario file's path; a bare name (``lmt-late``) that is no file
    here names a bundled one."""
    from .experiments.bundled_scenarios import bundled_path

    return bundled_path(arg)


def reproduce(args) -> int:
    """``robotmpc reproduce``: one progress line per stage on stderr
    (`robotmpc.runtime.console.StageLines`: in place on a terminal,
    milestones in a log; none with ``quiet``), the claims on stdout."""
    from .runtime.console import StageLines, reporting

    lines = StageLines(quiet=args.quiet, prefix="reproduce: ")
    if args.robot:
        from .experiments.robot_table import robot_table

        with lines, reporting(lines):  # its stages: the runs, the sweep, the margin map
            robot_table(args.robot, args.out, with_sweep=not args.no_sweep, with_map=not args.no_map)
        print(f"wrote {Path(args.out) / 'robot.md'}")
        return 0
    from .experiments.reproduce import reproduce

    with lines:
        res = reproduce(args.out, with_sweep=not args.no_sweep, progress=lines, with_robustness=not args.no_robustness)
    for c in res["claims"]:
        print(f"{'HOLDS ' if c['holds'] else 'FAILS '} {c['id']}: {c['evidence']}")
    print(f"wrote {Path(args.out) / 'results.md'}")
    return 0


def executor(args):
    from .runtime.executors import make_executor

    return make_executor(args.executor, args.workers, args.scheduler)


def margin_map(args) -> int:
    from .experiments.margin_map import lmt_vs_lm, margin_map, onset_grid
    from .runtime.console import print_table

    start, stop, step = args.onsets
    onsets = onset_grid(start, stop, step)
    with executor(args) as ex:
        m = margin_map(
            args.out,
            ex,
            onsets,
            tuple(args.controllers),
            tuple(args.channels),
            args.window,
            args.bisection_steps,
            args.base,
            args.resume,
        )
    rows = []
    for ch, e in m["channels"].items():
        for c in m["controllers"]:
            v = e["margins"][c]
            rows.append([ch, c.upper(), f"{min(v):.4f}", f"{np.median(v):.4f}", f"{max(v):.4f}"])
        if "lmt_minus_lm" in e:
            d = lmt_vs_lm(e, 1e-12)
            rows.append([ch, "LMT - LM", f"above at {d['above']}", f"below at {d['below']}", f"mean {d['mean']:+.4f}"])
    print_table(
        f"margin map: {len(onsets)} onsets, {m['run_info']['tasks']} tasks in {m['run_info']['seconds']} s "
        f"({m['run_info']['executor']}, {m['run_info']['workers']} workers)",
        ["channel", "controller", "min", "median", "max"],
        rows,
    )
    print(f"wrote {Path(args.out) / 'map.json'}, map.md, map.png")
    return 0


def study(args) -> int:
    from .experiments.study import run_study
    from .experiments.study_file import load_study
    from .runtime.console import print_table

    st = load_study(args.file).with_counts(args.samples, args.seed)
    with executor(args) as ex:
        r = run_study(st, args.out, ex, resume=args.resume)
    rows = [
        [
            cid,
            "-" if v["holds"] is None else f"{100 * v['holds']:.1f}%",
            f"[{100 * v['ci_low']:.1f}, {100 * v['ci_high']:.1f}]",
            str(v["n"]),
        ]
        for cid, v in r["claims"].items()
    ]
    info = r["run_info"]
    print_table(
        f"study {r['study']}: {r['samples']} samples (seed {r['seed']}), {r['valid_samples']} valid; "
        f"{info['samples_run_now']} run now in {info['seconds']} s ({info['executor']}, {info['workers']} workers)",
        ["claim", "holds", "95% Wilson", "n"],
        rows,
    )
    print(f"wrote {Path(args.out) / 'study.json'}, study.md, samples/")
    return 0


def codegen(args) -> int:
    """``robotmpc codegen``: every library `robotmpc.native.catalogue.build_all`
    builds, or with ``--robot`` only that robot's (`build_robot`)."""
    from .native.catalogue import build_all
    from .native.locate import generated_directory
    from .robots import describe, names

    robot_only = {
        "--joints": args.joints,
        "--locked": args.locked,
        "--policies": args.policies,
        "--dt": args.dt,
        "--substeps": args.substeps,
        "--plant-substeps": args.plant_substeps,
    }
    d, origin = generated_directory(args.dir)
    t0 = time.perf_counter()
    if args.robot is None:
        given = [flag for flag, value in robot_only.items() if value is not None]
        if given:
            raise ValueError(f"{', '.join(given)} go{'es' if len(given) == 1 else ''} with --robot")
        build_all(
            d,
            args.cc,
            report=print,
            robots=[describe(n) for n in names()],
            robot_cycles=[describe(n) for n in names() if n != "paper"],
            announce=print,
        )
        print(f"built every library into {d} ({origin}) in {time.perf_counter() - t0:.1f} s")
        return 0
    from .experiments.robot_option import describe_robot, robot_table

    discretisation = {k: v for k, v in (("dt", args.dt), ("substeps", args.substeps)) if v is not None}
    if args.plant_substeps is not None:
        discretisation["plant_substeps"] = args.plant_substeps
    robot = describe_robot(robot_table(args.robot, args.joints, args.locked), **discretisation)
    build_robot(robot, d, args.cc, args.policies or ["saturate"], report=print, announce=print)
    print(f"built the libraries of robot {robot.name!r} into {d} ({origin}) in {time.perf_counter() - t0:.1f} s")
    return 0


def build_robot(robot, directory, cc: str, policies, report=None, announce=None) -> None:
    """Describe, generate and build one robot's libraries into ``directory``,
    under the first-use builds' lock: its model, the controllers' linear
    algebra of its size and its C cycle (N = 50, no state bounds) with each
    policy, the libraries a first use of the robot builds.

    Parameters
    ----------
    robot : robotmpc.model.robot.Robot
    directory : Path
        The generated-code directory (resolved).
    cc : str
        The C compiler.
    policies : sequence of str
        Keys of `robotmpc.experiments.robot_option.CYCLE_POLICIES`.
    report, announce : callable, optional
        As for `robotmpc.native.catalogue.build_all`: a line after each
        library is built (with its time), a line before (with its estimate).
    """
    import functools

    from filelock import FileLock

    from .control import ControllerConfig
    from .experiments.robot_option import CYCLE_POLICIES
    from .native import cycle_codegen
    from .native import model_codegen as arm_codegen
    from .native.locate import _compiler_check, _prepare, estimate_build_seconds, record_build_seconds

    builders = [
        (
            f"model of robot {robot.name!r} ({robot.nq} joints)",
            "robot",
            functools.partial(arm_codegen.build_arm, robot),
        ),
        (
            f"controller linear algebra ({robot.nx} states)",
            "linalg",
            functools.partial(arm_codegen.build_linalg, nx=robot.nx, nu=robot.nu),
        ),
    ]
    for name in policies:
        config = ControllerConfig.for_robot(robot, **CYCLE_POLICIES[name])
        label = f"control cycle in C ({robot.name!r}, N = {config.horizon}, {name} policy)"
        builders.append((label, "cycle", functools.partial(cycle_codegen.build_cycle, robot, config)))
    directory.mkdir(parents=True, exist_ok=True)
    _compiler_check(cc)
    with FileLock(str(directory / ".robotmpc-build.lock")):
        _prepare(directory)
        for i, (label, kind, build) in enumerate(builders, 1):
            if announce is not None:
                estimate = estimate_build_seconds(kind, robot.nx, directory)
                announce(f"[{i}/{len(builders)}] building {label}" + (f": {estimate}" if estimate else ""))
            t0 = time.perf_counter()
            entry = build(directory=directory, cc=cc)
            seconds = time.perf_counter() - t0
            record_build_seconds(directory, entry["library"][len("lib") : -len(".so")], seconds)
            if report is not None:
                report(f"{label}: {entry['library']} ({len(entry['functions'])} functions) in {seconds:.1f} s")


def scenarios(args) -> int:
    from .experiments.bundled_scenarios import PAPER_SCENARIO_DIR
    from .experiments.scenarios import load_scenario
    from .runtime.console import print_table

    rows = []
    for path in sorted(PAPER_SCENARIO_DIR.glob("*.toml")):
        sc = load_scenario(path)
        d = sc.disturbance
        robot = getattr(sc.arm, "name", "paper")
        rows.append([path.stem, robot, sc.controller.upper(), f"{d.channel} {d.t_on:g}-{d.t_off:g} s", sc.description])
    print_table(
        f"bundled scenario files ({PAPER_SCENARIO_DIR})",
        ["name", "robot", "controller", "disturbance", "what it is"],
        rows,
        one_line=True,
    )
    print("run one: robotmpc simulate NAME (e.g. robotmpc simulate lmt-late); to vary one, copy its file and edit it")
    return 0


def robots(args) -> int:
    import json

    from .robots import catalogue
    from .runtime.console import print_table

    entries = catalogue()
    if args.json:
        print(json.dumps({"schema": "robotmpc.robots/1", "robots": entries}, indent=2))
        return 0
    rows = [
        [
            e["name"],
            str(e["dof"]),
            ", ".join(f"{v:g}" for v in e["effort_limits"]),
            ", ".join(e["joints"]),
        ]
        for e in entries
    ]
    print_table("bundled robots", ["name", "DoF", "effort limits [N m]", "joints"], rows)
    for e in entries:
        print(f"{e['name']}: {e['urdf']} ({e['summary']})")
    print("a robot of your own: robotmpc.Arm.from_urdf(path, joints=[...]) (see README, 'Your own robot')")
    return 0


def plot(args) -> int:
    import json

    from .experiments.figures import plot_run
    from .experiments.runs import check_run_record

    out = args.out if args.out is not None else Path(args.run).with_suffix(".png")
    files.check_target(out)
    try:
        record = json.loads(Path(args.run).read_text())
    except FileNotFoundError:
        raise ValueError(f"{args.run}: no such run record") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{args.run}: not a run record (invalid JSON: {exc})") from None
    check_run_record(record, args.run)
    plot_run(record, out)
    print(f"wrote {out}")
    return 0


def report(args) -> int:
    """``robotmpc report``: the Markdown of the records (`robotmpc.report`)."""
    from . import report as rp
    from .runtime import files

    if args.out is not None:
        files.check_target(args.out)
    text = rp.render(args.paths)
    if args.out is None:
        print(text, end="")
    else:
        files.write_text(args.out, text)
        print(f"wrote {args.out}")
    return 0
