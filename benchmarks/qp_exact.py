"""The LMT (alpha, beta) QP: the embedded OSQP next to an exact active-set solve (daqp), both timed in C.

Usage: python benchmarks/qp_exact.py [--repeats 50] [--scenarios lmt-early lmt-late]
                                     [--daqp-src CSRC] [--cache-dir DIR] [--json OUT.json]

Runs the paper's LMT scenarios on the Python pipeline (``backend="python"``)
and records every QP the controller hands to OSQP (benchmarks/qp_record.py):
each first solve's (H, f, G, lo, hi) and iteration cap as passed to
`SimplexQP.solve` (whose answers `EmbeddedSimplexQP.solve` reproduces bit
for bit), plus the refinements and rebuilds between them, so that the warm
starts can be replayed. A C harness (benchmarks/qp_exact_harness.c, built
in a temporary directory, gcc -O3 -std=c99) then times, per instance and
repeat, with clock_gettime(CLOCK_MONOTONIC):

* the embedded OSQP of the layout's ``generated/libqp_*.so`` (dlopen'ed;
  the role, compact or full, the controller used): ``<p>set_max_iter(cap)``
  untimed, then ``<p>solve`` (packing, data update, solve, polish), the
  entry point `robotmpc.control.qp_embedded` calls. Warm-started exactly as
  in the controller: a repeat replays the whole recorded sequence in order,
  so each solve starts from its instance's previous solve (or refinement).
  Where the controller was reset (every run starts so: its OSQP instances
  set up anew) the harness puts back the library's writable data as dlopen
  left it, the state OSQP's codegen wrote, which is a fresh setup's; where
  one instance was rebuilt or cold-started on its own, ``<p>cold_start()``.
  Both untimed. Every repeat is checked to reproduce the first, and the
  first the recorded solves (status, iterations, point);
* daqp's one-shot ``daqp_quadprog`` (setup, solve, free) on the same
  problem: the simplex rows the embedded QP adds to G (theta >= 0 as
  daqp's simple bounds, sum(theta) <= 1 as a row) and the horizon rows, the
  infinite bounds as +-DAQP_INF (OSQP clips them to +-1e30 too); H is the
  upper triangle OSQP reads, mirrored. Building daqp's arrays from
  (H, f, G, lo, hi) is inside its timing, as the packing is inside OSQP's.

Printed: the instance count, per solver the median / p99 / max over
instances of the per-instance median time over repeats, the median of the
paired (per-instance) OSQP / daqp ratios, the median iterations, and the
agreement: max |theta_osqp - theta_daqp| where both report solved and the
instances where one reports infeasible and the other does not. daqp's C
sources come from its PyPI sdist (``--daqp-src`` names an unpacked ``csrc``
directory; otherwise pip downloads the sdist into ``--cache-dir``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np
import platformdirs

# benchmarks/qp_record.py (a script's directory is sys.path[0])
from qp_record import DEFAULT_SCENARIOS, REFINE, SOLVE, N, record

from robotmpc.bench.tables import rerun_command, table_record
from robotmpc.control.qp_embedded import QPLibrary
from robotmpc.problem.qp import Status
from robotmpc.runtime.files import write_text

DAQP_VERSION = "0.11.0"
CFLAGS = ("-O3", "-std=c99")
HARNESS_C = Path(__file__).resolve().with_name("qp_exact_harness.c")
DAQP_EXIT = {
    5: "FEASIBLE",
    4: "OPTIMAL_INEXACT",
    3: "CONSTRAINED_POINT",
    2: "SOFT_OPTIMAL",
    1: "OPTIMAL",
    -1: "INFEASIBLE",
    -2: "CYCLE",
    -3: "UNBOUNDED",
    -4: "ITERLIMIT",
    -5: "NONCONVEX",
    -6: "OVERDETERMINED_INITIAL",
    -7: "TIMELIMIT",
    -8: "UNSUPPORTED",
}
OSQP_INFEASIBLE = (Status.OSQP_PRIMAL_INFEASIBLE, Status.OSQP_PRIMAL_INFEASIBLE_INACCURATE)
RESULT_FIELDS = 10  # per solve in the harness's output, before the 2 x repeats times


def write_instances(path: Path, runs: list[dict], library: QPLibrary) -> list[tuple]:
    """The harness's input file; returns the solves in file order: (run, role, data, recorded solution)."""
    rows = [library.instances[r].rows for r in library.roles]
    parts, solves, n_events = [], [], 0
    for run in runs:
        for ev in run["events"]:
            kind, role = ev[0], ev[1]
            cap = ev[2] if kind in (SOLVE, REFINE) else 0
            eps = ev[3] if kind == REFINE else 0.0
            parts.append(np.array([kind, role, cap, eps], dtype=float))
            n_events += 1
            if kind == SOLVE:
                H, f, G, lo, hi = ev[3]
                if H.shape != (N, N) or G.shape != (rows[role], N):
                    raise SystemExit(f"{run['name']}: a QP of shape {G.shape}, the instance's is {(rows[role], N)}")
                parts += [H.ravel(), f.ravel(), G.ravel(), lo.ravel(), hi.ravel()]
                solves.append((run["name"], library.roles[role], ev[3], ev[4]))
    head = np.array([n_events, len(solves)], dtype=float)
    np.concatenate([head, *parts]).astype("<f8").tofile(path)
    return solves


# ---------------------------------------------------------------------- daqp
def daqp_sources(csrc: Path | None, cache: Path) -> Path:
    """daqp's ``csrc`` directory: the one given, or the PyPI sdist's, downloaded into ``cache`` once."""
    if csrc is None:
        csrc = cache / f"daqp-{DAQP_VERSION}" / "csrc"
        if not (csrc / "include" / "api.h").is_file():
            cache.mkdir(parents=True, exist_ok=True)
            sdist = cache / f"daqp-{DAQP_VERSION}.tar.gz"
            if not sdist.is_file():
                cmd = [sys.executable, "-m", "pip", "download", f"daqp=={DAQP_VERSION}"]
                cmd += ["--no-binary", ":all:", "--no-deps", "-d", str(cache)]
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            with tarfile.open(sdist) as tar:
                tar.extractall(cache, filter="data")
    if not (csrc / "include" / "api.h").is_file() or not list((csrc / "src").glob("*.c")):
        raise SystemExit(f"{csrc}: not daqp's csrc directory (include/api.h, src/*.c)")
    return csrc


def daqp_version(csrc: Path) -> str:
    """The version the sdist's PKG-INFO (next to ``csrc``) gives, or "unknown"."""
    try:
        for line in (csrc.parent / "PKG-INFO").read_text().splitlines():
            if line.startswith("Version:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def build_harness(tmp: Path, csrc: Path) -> Path:
    """`HARNESS_C` compiled with daqp's sources into ``tmp``."""
    exe = tmp / "qp_exact_harness"
    daqp = sorted(str(p) for p in (csrc / "src").glob("*.c"))
    cmd = ["gcc", *CFLAGS, f"-I{csrc / 'include'}", str(HARNESS_C), *daqp, "-o", str(exe), "-lm", "-ldl"]
    subprocess.run(cmd, check=True)
    return exe


# --------------------------------------------------------------------- report
def _machine() -> str:
    name = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name or platform.machine()} ({os.cpu_count()} CPUs, {platform.system()} {platform.release()})"


def _gcc() -> str:
    return subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]


def _dist(us: np.ndarray) -> dict:
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
    }


def analyse(solves: list[tuple], out: np.ndarray, repeats: int) -> dict:
    F = RESULT_FIELDS
    osqp_us = np.median(out[:, F : F + repeats], axis=1) / 1e3
    daqp_us = np.median(out[:, F + repeats : F + 2 * repeats], axis=1) / 1e3
    o_status = [Status(int(s)) for s in out[:, 0]]
    d_exit = out[:, 5].astype(int)
    o_theta, d_theta = out[:, 2:4], out[:, 7:9]
    # The replay against the recorded (Python pipeline) solves.
    replay_ok, replay_dtheta = 0, 0.0
    for (_, _, _, sol), st, it, th in zip(solves, o_status, out[:, 1], o_theta):
        same = sol.status == st and sol.iterations == int(it) and sol.theta is not None
        replay_ok += same
        if same:
            replay_dtheta = max(replay_dtheta, float(np.abs(sol.theta - th).max()))
    both = np.array([s is Status.OSQP_SOLVED and e == 1 for s, e in zip(o_status, d_exit)], dtype=bool)
    dtheta = np.abs(o_theta - d_theta).max(axis=1)
    gaps = []
    for (_, _, (H, f, *_), _), a, b in zip(solves, o_theta, d_theta):
        Hs = np.array([[H[0, 0], H[0, 1]], [H[0, 1], H[1, 1]]])
        ja, jb = 0.5 * a @ Hs @ a + f @ a, 0.5 * b @ Hs @ b + f @ b
        gaps.append((ja - jb) / max(1.0, abs(jb)))
    gaps = np.array(gaps)
    o_inf = np.array([s in OSQP_INFEASIBLE for s in o_status], dtype=bool)
    d_inf = d_exit == -1
    disagree = [
        {"scenario": s[0], "index": i, "osqp": o_status[i].name, "daqp": DAQP_EXIT.get(int(d_exit[i]), str(d_exit[i]))}
        for i, s in enumerate(solves)
        if o_inf[i] != d_inf[i]
    ]

    def tally(names):
        out_ = {}
        for n in names:
            out_[n] = out_.get(n, 0) + 1
        return out_

    return {
        "instances": len(solves),
        "by_scenario": tally(s[0] for s in solves),
        "by_role": tally(s[1] for s in solves),
        "repeats": repeats,
        "osqp": {
            **_dist(osqp_us),
            "iterations_median": float(np.median(out[:, 1])),
            "status": tally(s.name for s in o_status),
            "repeats_not_reproducing": int(out[:, 4].sum()),
        },
        "daqp": {
            **_dist(daqp_us),
            "iterations_median": float(np.median(out[:, 6])),
            "status": tally(DAQP_EXIT.get(int(e), str(e)) for e in d_exit),
            "repeats_not_reproducing": int(out[:, 9].sum()),
        },
        "ratio_osqp_over_daqp_median": float(np.median(osqp_us / daqp_us)),
        "ratio_osqp_over_daqp_min": float((osqp_us / daqp_us).min()),
        "ratio_osqp_over_daqp_max": float((osqp_us / daqp_us).max()),
        "both_solved": int(both.sum()),
        "max_abs_theta_diff": float(dtheta[both].max()) if both.any() else None,
        "max_rel_objective_gap_osqp_minus_daqp": float(gaps[both].max()) if both.any() else None,
        "min_rel_objective_gap_osqp_minus_daqp": float(gaps[both].min()) if both.any() else None,
        "infeasible_disagreements": len(disagree),
        "infeasible_disagreement_list": disagree,
        "replay_matches_recorded": replay_ok,
        "replay_max_abs_theta_diff": replay_dtheta,
        "per_instance": [
            {
                "scenario": s[0],
                "role": s[1],
                "osqp_us": round(float(a), 3),
                "daqp_us": round(float(b), 3),
                "osqp_iter": int(oi),
                "daqp_iter": int(di),
                "abs_theta_diff": float(d),
                "osqp_repeats_differing": int(r),
            }
            for s, a, b, oi, di, d, r in zip(solves, osqp_us, daqp_us, out[:, 1], out[:, 6], dtheta, out[:, 4])
        ],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50, help="timed solves per instance and solver")
    ap.add_argument(
        "--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), help="LMT scenario names or files (saturate policy)"
    )
    ap.add_argument("--daqp-src", type=Path, help="daqp's csrc directory (default: the PyPI sdist, downloaded)")
    ap.add_argument(
        "--cache-dir",
        type=Path,
        default=Path(platformdirs.user_cache_dir("robotmpc")) / "benchmarks",
        help="where the daqp sdist is downloaded and unpacked",
    )
    ap.add_argument(
        "--json", type=Path, dest="json_out", help="write the table and the numbers here (robotmpc.table/1)"
    )
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    command = shlex.join(sys.orig_argv if argv is None else ["benchmarks/qp_exact.py", *argv])
    csrc = daqp_sources(args.daqp_src, args.cache_dir)
    runs, library = record(args.scenarios)
    with tempfile.TemporaryDirectory(prefix="qp_exact.") as tmp:
        tmp = Path(tmp)
        solves = write_instances(tmp / "instances.f64", runs, library)
        if not solves:
            raise SystemExit("the scenarios made no QP solve")
        exe = build_harness(tmp, csrc)
        prefixes = [library.entry["functions"][r]["prefix"] for r in library.roles]
        if len(prefixes) != 2:
            raise SystemExit(f"{library.path}: roles {library.roles}, expected compact and full")
        subprocess.run(
            [str(exe), library.path, *prefixes, str(tmp / "instances.f64"), str(tmp / "out.f64"), str(args.repeats)],
            check=True,
        )
        out = np.fromfile(tmp / "out.f64", dtype="<f8").reshape(len(solves), RESULT_FIELDS + 2 * args.repeats)
    res = analyse(solves, out, args.repeats)
    res.update(
        {
            "scenarios": [r["name"] for r in runs],
            "library": library.path,
            "daqp_version": daqp_version(csrc),
            "daqp_src": str(csrc),
            "cflags": list(CFLAGS),
            "compiler": _gcc(),
            "machine": _machine(),
            "command": command,
        }
    )
    o, d = res["osqp"], res["daqp"]
    roles = ", ".join(f"{k} {v}" for k, v in res["by_role"].items())
    per = ", ".join(f"{k} {v}" for k, v in res["by_scenario"].items())
    print(f"LMT (alpha, beta) QP: {res['instances']} first solves from {per} (roles: {roles}); {args.repeats} repeats")
    used = ", ".join(f"{library.entry['functions'][r]['prefix']}solve" for r in res["by_role"])
    print(
        f"embedded OSQP: {library.path}: {used}; warm-started as in the controller (the recorded sequence replayed, "
        "the library's initial state restored where the controller was reset)"
    )
    print(
        f"  replay = recorded Python solves on {res['replay_matches_recorded']}/{res['instances']} (status, "
        f"iterations), max |dtheta| {res['replay_max_abs_theta_diff']:.1e}; repeats differing from the first: "
        f"OSQP {o['repeats_not_reproducing']}, daqp {d['repeats_not_reproducing']}"
    )
    print(f"daqp {res['daqp_version']}: daqp_quadprog one-shot (setup + solve + free), {csrc}")
    print("time per solve [us]: per instance the median over repeats, then over instances")
    print(f"  {'solver':<15} {'median':>8} {'p99':>8} {'max':>8} {'iterations (median)':>21}")
    for name, s in (("embedded OSQP", o), ("daqp", d)):
        print(
            f"  {name:<15} {s['median_us']:>8.2f} {s['p99_us']:>8.2f} {s['max_us']:>8.2f} {s['iterations_median']:>21.0f}"
        )
    print(
        f"paired ratio OSQP / daqp: median {res['ratio_osqp_over_daqp_median']:.2f} "
        f"(min {res['ratio_osqp_over_daqp_min']:.2f}, max {res['ratio_osqp_over_daqp_max']:.2f})"
    )
    both = res["both_solved"]
    if both:
        agree = (
            f"max |theta_osqp - theta_daqp| = {res['max_abs_theta_diff']:.2e}, objective (J_osqp - J_daqp) / "
            f"max(1, |J_daqp|) in [{res['min_rel_objective_gap_osqp_minus_daqp']:.1e}, "
            f"{res['max_rel_objective_gap_osqp_minus_daqp']:.1e}]"
        )
    else:
        agree = "no instance both solved"
    print(f"agreement: both solved on {both}/{res['instances']}: {agree}")
    print(f"  one infeasible and the other not: {res['infeasible_disagreements']}")
    for x in res["infeasible_disagreement_list"]:
        print(f"    {x['scenario']} solve {x['index']}: OSQP {x['osqp']}, daqp {x['daqp']}")
    print(f"  statuses: OSQP {o['status']}; daqp {d['status']}")
    print(f"machine: {res['machine']}; {res['compiler']}, {' '.join(CFLAGS)}")
    print(f"command: {command}")
    if args.json_out:
        rows = [
            [name, f"{s['median_us']:.2f}", f"{s['p99_us']:.2f}", f"{s['max_us']:.2f}", f"{s['iterations_median']:.0f}"]
            for name, s in (("embedded OSQP", o), (f"daqp {res['daqp_version']}", d))
        ]
        notes = [
            f"{res['instances']} first solves from {per}, {args.repeats} repeats each; time per solve: per instance "
            "the median over repeats, then over instances. Paired ratio OSQP / daqp: median "
            f"{res['ratio_osqp_over_daqp_median']:.2f} (min {res['ratio_osqp_over_daqp_min']:.2f}, max "
            f"{res['ratio_osqp_over_daqp_max']:.2f}). Agreement: both solved on {both}/{res['instances']}: {agree}."
        ]
        columns = ["solver", "median [us]", "p99 [us]", "max [us]", "iterations (median)"]
        table = table_record(rerun_command("benchmarks/qp_exact.py", argv), columns, rows, notes, data=res)
        write_text(args.json_out, json.dumps(table, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
