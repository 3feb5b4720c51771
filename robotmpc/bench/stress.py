"""`robotmpc stress`: seeded closed loops with injected faults, counted.

Runs random scenarios on the paper's arm and motion until ``cycles`` control
cycles have run: LQ, LM and LMT; the paper's layout (N = 50, on the C
backend) and others (horizons 1 to 200, state bounds on and off: the Python
pipeline, as no C cycle is built for them); both policies; every
disturbance channel with amplitudes from harmless to far past divergence.
Into them it injects faults:

``nan_measurement``, ``spike_measurement``
    the sensor returns NaN, or a 30 rad/s jump, for one period: handled
    when the measurement supervisor rejects it (the controller never sees it);
``solver_failure``
    the run's OSQP is capped at one iteration: handled when every cycle of
    the run still gives a finite command;
``absurd_deviation``
    an extra controller call with a deviation of 1e200 (or NaN, or a
    string): handled when it raises the contract's InputError;
``reset``
    the controller is reset mid-run: handled when the call works.

A twin controller replays every good input of the run (and every reset);
its command must equal the controller's bit for bit, or the controller was
*poisoned* by what only it saw. Each run's record is written and read back
(``lost_records`` counts failures). A command outside the torque limits
from a cycle of LM or LMT whose status says optimal counts in
``infeasible_claimed_feasible``. The controller's own call times are kept
per policy (``cycle_us``).

The JSON (``--json``) has schema ``robotmpc.stress/1``. The faulty sensor
and the watcher that injects the controller's faults and checks its twin
are `robotmpc.bench.faults`; this module draws the cases, flies and counts
them, and reports.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from ..control import CONTROLLERS, ControllerConfig, CycleLinearAlgebra, OSQPSettings
from ..experiments.runs import run_record, write_json
from ..experiments.scenarios import paper_scenarios
from ..model import contract
from ..model.contract import InputError
from ..native.arm import Arm
from ..runtime import files
from ..runtime.console import HelpFormatter, Parser
from ..sim.disturbance import Disturbance
from ..sim.simulation import MEASUREMENT_FAULT, simulate
from .faults import _FaultyPlant, _Watched

SCHEMA = "robotmpc.stress/1"
# The counts that must stay 0: `main` exits with 1 when any is not (and reports print them in this order).
FAILURE_COUNTS = (
    "non_finite_commands",
    "exceptions_escaped",
    "poisoned_controllers",
    "lost_records",
    "infeasible_claimed_feasible",
)
FAULTS = ("nan_measurement", "spike_measurement", "solver_failure", "absurd_deviation", "reset")
RUN_SECONDS = 1.5


def _log_uniform(rng, lo, hi):
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def random_case(rng: np.random.Generator) -> dict:
    """One run's plain-data description (what `run_case` flies)."""
    paper = rng.random() < 0.6
    case = {
        "controller": str(rng.choice(["lq", "lm", "lmt"])),
        "policy": str(rng.choice(["saturate", "soft"])),
        "horizon": 50 if paper else int(rng.choice([1, 2, 5, 10, 20, 50, 100, 200])),
        "state_bounds": None,
        "solver_failure": bool(rng.random() < 0.05),
    }
    if not paper and rng.random() < 0.5:
        v = [float(rng.uniform(2.0, 6.0)), float(rng.uniform(2.0, 6.0))]
        case["state_bounds"] = ([-math.inf, -v[0], -math.inf, -v[1]], [math.inf, v[0], math.inf, v[1]])
    channel = str(rng.choice(["none", "state", "torque", "measurement"]))
    t_on = float(rng.uniform(0.2, 0.9))
    window = (t_on, t_on + float(rng.uniform(0.05, 0.3)))
    if channel in ("state", "measurement"):
        a = _log_uniform(rng, 1e-3, 60.0)
        amp = [0.0, a, 0.0, a] if rng.random() < 0.7 else [min(a, 6.0), 0.0, -min(a, 6.0), 0.0]
    elif channel == "torque":
        amp = [_log_uniform(rng, 1e-2, 9e3) * float(rng.choice([-1, 1])), _log_uniform(rng, 1e-2, 9e3)]
    else:
        amp, window = [], (0.0, 0.0)
    case["disturbance"] = {"channel": channel, "t_on": window[0], "t_off": window[1], "amplitude": amp}
    K = int(round(RUN_SECONDS / 0.01))
    pick = lambda p, n: sorted(int(k) for k in rng.choice(K, size=n, replace=False)) if rng.random() < p else []  # noqa: E731
    case["faults"] = {
        "nan_measurement": pick(0.2, 2),
        "spike_measurement": pick(0.2, 2),
        "absurd_deviation": pick(0.2, 3),
        "reset": pick(0.1, 1),
    }
    return case


def _config(case: dict) -> ControllerConfig:
    sb = case["state_bounds"]
    osqp = OSQPSettings(max_iter=1) if case["solver_failure"] else OSQPSettings()
    return ControllerConfig(
        horizon=case["horizon"],
        policy=case["policy"],
        osqp=osqp,
        x_min=None if sb is None else sb[0],
        x_max=None if sb is None else sb[1],
    )


def _empty_counts() -> dict:
    return {
        "cycles": 0,
        "runs": 0,
        "faults": {f: {"injected": 0, "handled": 0} for f in FAULTS},
        "non_finite_commands": 0,
        "exceptions_escaped": 0,
        "poisoned_controllers": 0,
        "poisoned_cycles": 0,
        "infeasible_claimed_feasible": 0,
        "lost_records": 0,
        "deadline_fallbacks": 0,
        "deadline_fallbacks_by_policy": {},
        "python_pipeline_runs": 0,
        "stopped_runs": 0,
        "verdicts": {},
        "escaped": [],
        "worst": {},
    }


def run_case(case: dict, arm: Arm, la, counts: dict, times: dict, out_dir: Path, scenario) -> None:
    """Fly one case, counting into ``counts`` and ``times`` (see the module docstring)."""
    cfg = _config(case)
    cls = CONTROLLERS[case["controller"]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no C cycle for this layout: the Python pipeline runs
        main, twin = cls(cfg, arm=arm, linalg=la), cls(cfg, arm=arm, linalg=la)
    if main.backend != "c":
        counts["python_pipeline_runs"] += 1
    f = case["faults"]
    sensor = {k: "nan_measurement" for k in f["nan_measurement"]}
    sensor.update({k: "spike_measurement" for k in f["spike_measurement"]})
    plant = _FaultyPlant(arm, sensor)
    watched = _Watched(
        main,
        twin,
        set(f["absurd_deviation"]),
        set(f["reset"]),
        counts,
        times.setdefault(case["policy"], []),
        times.setdefault(f"{case['policy']}/{main.backend}", []),
    )
    d = case["disturbance"]
    dist = Disturbance(d["channel"], d["t_on"], d["t_off"], tuple(d["amplitude"]))
    sc = dataclasses.replace(
        scenario,
        name="stress",
        controller=case["controller"],
        duration=RUN_SECONDS,
        disturbance=dist,
        controller_config=cfg,
        description="a robotmpc stress case",
    )
    before = counts["non_finite_commands"]
    try:
        res = simulate(arm, watched, sc.trajectory, dist, RUN_SECONDS, sc.stability, plant)
    except Exception as exc:  # counted and kept, not hidden: the figure this benchmark exists to report
        counts["exceptions_escaped"] += 1
        counts["escaped"].append(f"{type(exc).__name__}: {exc}"[:300])
        return
    counts["runs"] += 1
    counts["poisoned_controllers"] += watched.poisoned
    s = res.summary
    counts["verdicts"][s.verdict] = counts["verdicts"].get(s.verdict, 0) + 1
    counts["stopped_runs"] += s.stop_reason is not None
    statuses = res.trace.status
    for kind in ("nan_measurement", "spike_measurement"):
        for k in f[kind]:
            if k < s.steps or (k == s.steps and s.stop_reason and "measurement supervisor" in s.stop_reason):
                counts["faults"][kind]["injected"] += 1
                seen = k < len(statuses) and statuses[k] == MEASUREMENT_FAULT
                counts["faults"][kind]["handled"] += seen or k >= len(statuses)  # k past the end: the stop
    if case["solver_failure"]:
        counts["faults"]["solver_failure"]["injected"] += 1
        counts["faults"]["solver_failure"]["handled"] += counts["non_finite_commands"] == before
    record = run_record(sc, res)
    path = out_dir / f"run{counts['runs']}.json"
    try:
        write_json(path, record)
        back = json.loads(path.read_text())
        if back["summary"]["steps"] != s.steps or len(back["trace"]["t"]) != s.steps:
            counts["lost_records"] += 1
    except (OSError, ValueError):
        counts["lost_records"] += 1
    path.unlink(missing_ok=True)


def _percentiles(ns: list) -> dict:
    if not ns:
        return {"calls": 0, "p50": None, "p99": None, "max": None}
    v = np.asarray(ns, dtype=float) / 1e3
    return {
        "calls": int(v.size),
        "p50": round(float(np.percentile(v, 50)), 2),
        "p99": round(float(np.percentile(v, 99)), 2),
        "max": round(float(v.max()), 2),
    }


def stress(cycles: int = 100_000, seed: int = 0, progress=None) -> dict:
    """Run cases until ``cycles`` controller cycles have run; the JSON-ready report."""
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise InputError("cycles", f"must be a positive integer, got {cycles!r}")
    rng = np.random.default_rng(seed)
    arm, la = Arm(), CycleLinearAlgebra()
    scenario = next(s for s in paper_scenarios() if s.name == "lmt-late")
    counts, times = _empty_counts(), {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="robotmpc-stress-") as tmp:
        while counts["cycles"] < cycles:
            run_case(random_case(rng), arm, la, counts, times, Path(tmp), scenario)
            if progress is not None:
                progress(counts["cycles"], cycles)
    report = {
        "schema": SCHEMA,
        "seed": seed,
        "cycles_asked": cycles,
        **counts,
        "cycle_us": {p: _percentiles(times.get(p, [])) for p in ("saturate", "soft")},
        "cycle_us_by_backend": {k: _percentiles(v) for k, v in sorted(times.items()) if "/" in k},
        "deadline_us": ControllerConfig().deadline_us,
        "seconds": round(time.perf_counter() - t0, 1),
        "bounds": {"state": contract.STATE_BOUND.tolist(), "torque": contract.TORQUE_BOUND},
    }
    return report


def format_report(r: dict) -> str:
    lines = [
        f"robotmpc stress: {r['cycles']} cycles in {r['runs']} runs (seed {r['seed']}, {r['seconds']} s; "
        f"{r['python_pipeline_runs']} runs on the Python pipeline, the rest in C)"
    ]
    lines.append(
        "faults injected / handled: " + ", ".join(f"{k} {v['injected']}/{v['handled']}" for k, v in r["faults"].items())
    )
    for key in (
        "non_finite_commands",
        "exceptions_escaped",
        "poisoned_controllers",
        "infeasible_claimed_feasible",
        "lost_records",
        "deadline_fallbacks",
        "stopped_runs",
    ):
        lines.append(f"{key}: {r[key]}")
    by = r["deadline_fallbacks_by_policy"]
    lines.append(
        "deadline fallbacks by policy: "
        + ", ".join(f"{p} {by.get(p, 0)} of {r['cycle_us'][p]['calls']}" for p in ("saturate", "soft"))
    )
    lines.append("verdicts: " + ", ".join(f"{k} {v}" for k, v in sorted(r["verdicts"].items())))
    for p, c in r["cycle_us"].items():
        lines.append(
            f"cycle_us {p}: {c['calls']} calls, p50 {c['p50']}, p99 {c['p99']}, max {c['max']} "
            f"(deadline {r['deadline_us']:g} us)"
        )
    for k, c in r["cycle_us_by_backend"].items():
        lines.append(f"  {k}: {c['calls']} calls, p50 {c['p50']}, p99 {c['p99']}, max {c['max']}")
    for p, w in sorted(r["worst"].items()):
        lines.append(
            f"slowest {p} cycle: {w['us']:.0f} us, {w['controller']} on {w['backend']}, N = {w['horizon']}"
            f"{', state bounds' if w['state_bounds'] else ''}, {w['status']} ({w['solver_status']}, "
            f"{w['qp_iterations']} iterations); phases [us] "
            + ", ".join(f"{k} {v:.0f}" for k, v in w["phases_us"].items())
        )
    for e in r["escaped"][:5]:
        lines.append(f"escaped: {e}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = Parser(
        prog="robotmpc stress",
        description="Seeded closed loops with injected faults, counted.",
        epilog="example:\n  robotmpc stress --cycles 100000 --seed 0 --json stress.json",
        formatter_class=HelpFormatter,
    )
    ap.add_argument("--cycles", type=int, default=100_000, help="controller cycles to run (default 100000)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random cases (default 0)")
    ap.add_argument("--json", type=Path, dest="json_out", help="write the report (schema robotmpc.stress/1)")
    args = ap.parse_args(argv)
    try:
        if args.json_out is not None:
            files.check_target(args.json_out)  # before the run, not after it
        report = stress(args.cycles, args.seed)
    except (ValueError, OSError) as exc:
        print(f"robotmpc stress: error: {exc}", file=sys.stderr)
        return 2
    print(format_report(report))
    if args.json_out is not None:
        try:
            write_json(args.json_out, report)
        except OSError as exc:
            print(f"robotmpc stress: error: {exc}", file=sys.stderr)
            return 2
    bad = sum(report[k] for k in FAILURE_COUNTS)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
