"""Would other OSQP settings solve the LMT (alpha, beta) QP in far fewer ADMM iterations?

Usage: python benchmarks/osqp_settings.py [--scenarios lmt-early lmt-late] [--unexposed] [--json OUT.json]

A study, not a change of defaults. The paper's LMT scenarios are flown once
on the Python pipeline and every QP the controller hands to OSQP is
recorded, in order, with the resets (`record` of benchmarks/qp_record.py).
Each settings variant then replays that sequence through fresh `SimplexQP`
instances (compact and full, as `Controller.__init__` builds them),
warm-started from solve to solve as in the controller, rebuilt where the
controller was reset (a broken solve rebuilds its instance by itself). Each
cycle goes through the controller's own `_solve` (the deadline's iteration
cap) and `_accept` (the checks, the warm-started refinement, the recovery),
on a controller of the scenario whose QP instances are the variant's; its
cost and violation are the cycle's, rebuilt from the recorded rows (the
rows left out can never bind on the simplex) and the recorded constant of J.

A variant changes OSQP settings. Those `OSQPSettings` exposes (the config's
``osqp``) are set with `dataclasses.replace`; eps_abs / eps_rel / max_iter /
polish stay the project's. Those it does not expose (rho, adaptive_rho,
alpha, check_termination at the time of writing) are skipped unless
``--unexposed``: then they are passed to OSQP's setup by a subclass of
`SimplexQP` local to this script (the project is not changed; a controller
cannot reach them through its config).

Printed per variant, over the instances (the first solve of each QP cycle):
ADMM iterations median / p90 / max, the refinements made and the cycles'
total iterations, OSQP's statuses, max |theta - theta_exact| over the
instances OSQP solved (theta_exact: the tests' exact active-set oracle,
tests/oracles/qp_exact.py, on the same rows and the simplex), the same for
the controller's accepted theta, and the instances whose controller-level
answer (status and theta, to 1e-7) differs from the defaults'.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import shlex
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import osqp
import qp_record  # benchmarks/qp_record.py (a script's directory is sys.path[0])
from osqp_variants import VARIANTS, TunedQP, split_settings  # benchmarks/osqp_variants.py

from robotmpc.bench.tables import rerun_command, table_record
from robotmpc.control import answer, interpolation
from robotmpc.control.base import _clock
from robotmpc.control.result import ControlStatus
from robotmpc.experiments.runs import make_controller
from robotmpc.native.arm import Arm
from robotmpc.problem.layout import DEADLINE_RESERVE_NS
from robotmpc.problem.qp import DATA_REJECTED, RHO0, SimplexQP, Status
from robotmpc.problem.settings import OSQPSettings
from robotmpc.runtime.files import write_text

ROOT = Path(__file__).resolve().parents[1]
SAME_TOL = 1e-7  # controller-level answers equal to the defaults' within this
N = 2  # LMT: theta = (alpha, beta)


def _load(name: str, path: Path):
    """A module from its file, under a name of its own (benchmarks/ and tests/oracles/ both have a qp_exact)."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # (dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


bench = _load("_bench_qp_exact", ROOT / "benchmarks" / "qp_exact.py")
oracle = _load("_oracle_qp_exact", ROOT / "tests" / "oracles" / "qp_exact.py")


def exact(H, f, G, lo, hi):
    """As tests/test_qp_embedded.py's: the horizon rows, theta >= 0, sum(theta) <= 1."""
    n = H.shape[0]
    fu, fl = np.isfinite(hi), np.isfinite(lo)
    Gi = np.vstack([G[fu], -G[fl], -np.eye(n), np.ones((1, n))])
    return oracle.solve_qp_exact(H, f, Gi, np.r_[hi[fu], -lo[fl], np.zeros(n), 1.0])


def upper(H):
    """H as OSQP reads it: the upper triangle, mirrored."""
    return np.array([[H[0, 0], H[0, 1]], [H[0, 1], H[1, 1]]])


# ------------------------------------------------------------------ recording
def record(names) -> tuple[list[dict], list[list], object]:
    """`qp_record.record`, plus per recorded solve the controller's answer and the constant of J.

    `_Interpolating._accept` is wrapped (in this process) to note, after each
    cycle's first solve that reached OSQP, J0 = cost(0), the accepted theta
    and status and whether the deadline cut the cycle. Returns the runs,
    per run those notes in the order of its SOLVE events, and the QP library
    (whose ``roles`` the events' role numbers index).
    """
    notes: list[tuple] = []
    calls = [0]
    seen = [0]
    accept, solve = interpolation._Interpolating._accept, SimplexQP.solve

    def solve_(self, *args, **kwargs):
        sol = solve(self, *args, **kwargs)
        if sol.status is not DATA_REJECTED:
            calls[0] += 1
        return sol

    def accept_(self, sol, violation, cost, toward):
        theta, status = accept(self, sol, violation, cost, toward)
        if calls[0] != seen[0]:  # this cycle's first solve reached OSQP (a SOLVE event)
            seen[0] = calls[0]
            notes.append((cost(np.zeros(self.n_params)), np.array(theta, dtype=float), status, self._deadline_hit))
        return theta, status

    interpolation._Interpolating._accept, SimplexQP.solve = accept_, solve_
    try:
        runs, library = qp_record.record(names)
    finally:
        interpolation._Interpolating._accept, SimplexQP.solve = accept, solve
    per_run, at = [], 0
    for run in runs:
        k = sum(ev[0] == qp_record.SOLVE for ev in run["events"])
        per_run.append(notes[at : at + k])
        at += k
    if at != len(notes):
        raise SystemExit(f"{len(notes)} accepted first solves for {at} recorded solves")
    return runs, per_run, library


# --------------------------------------------------------------------- replay
def controller(name: str):
    """An LMT controller of the scenario, as `qp_record.record` builds it (the Python pipeline)."""
    sc = qp_record._scenario(name)
    arm = Arm(sc.arm, build="never")
    ctrl = make_controller(sc.controller, sc, arm, backend="python")
    return getattr(ctrl, "inner", ctrl)


def replay(ctrl, run: dict, notes: list, roles: list[str], settings: OSQPSettings, extra: dict | None) -> list[dict]:
    """The run's recorded cycles through the variant's instances and the controller's `_solve` / `_accept`."""

    def make(rows):
        return SimplexQP(N, rows, settings) if extra is None else TunedQP(N, rows, settings, extra)

    qps = {"compact": make(ctrl._slots), "full": make(ctrl._rows)}
    ctrl._qp_small, ctrl._qp = qps["compact"], qps["full"]
    budget0 = int(ctrl.config.deadline_us * 1e3) - DEADLINE_RESERVE_NS
    tol = ctrl.config.osqp.constraint_tol
    out, k, fresh = [], 0, 0
    for ev in run["events"]:
        kind = ev[0]
        if kind == qp_record.RESET:
            for qp in qps.values():
                qp.rebuild()
            continue
        if kind == qp_record.FRESH:  # a broken solve's rebuild: each instance does its own
            fresh += 1
            continue
        if kind == qp_record.REFINE:  # `_accept` refines where this variant's answer needs it
            continue
        _, role, cap, (H, f, G, lo, hi), _ = ev
        J0 = notes[k][0]
        qp = qps[roles[role]]
        if cap != min(int(budget0 // qp.iter_ns), qp.max_iter):
            raise SystemExit(f"solve {k}: recorded cap {cap}, the deadline's {budget0 // qp.iter_ns}")

        def violation(th, G=G, lo=lo, hi=hi):
            r = G @ th
            return float(max(0.0, (lo - r).max(), (r - hi).max()))

        def cost(th, H=H, f=f, J0=J0):
            return J0 + float(f @ th) + 0.5 * float(th @ H @ th)

        def toward(v, p, H=H, f=f, G=G, lo=lo, hi=hi):  # the controller's own (`_Interpolating._finish`)
            return answer.toward_feasible(v, p, H, f, G, lo, hi)

        ctrl._budget_ns, ctrl._deadline_hit, ctrl._t_cycle = budget0, False, _clock()
        ctrl._active_qp = qp
        calls = []
        refine_ = qp.refine

        def counted_refine(*a, _r=refine_, _calls=calls, **kw):
            sol = _r(*a, **kw)
            _calls.append(sol)
            return sol

        qp.refine = counted_refine
        try:
            sol = ctrl._solve(qp, H, f, G, lo, hi)
            theta, status = ctrl._accept(sol, violation, cost, toward)
        finally:
            del qp.refine
        if ctrl._deadline_hit and status is not ControlStatus.OPTIMAL_CONSTRAINED:
            status = ControlStatus.DEADLINE_FALLBACK
        out.append(
            {
                "status": sol.status,
                "iterations": sol.iterations,
                "theta": None if sol.theta is None else np.array(sol.theta),
                "refines": len(calls),
                "total_iterations": sol.iterations + sum(c.iterations for c in calls),
                "ctrl_status": status,
                "ctrl_theta": np.array(theta, dtype=float),
                "ctrl_ok": status is ControlStatus.OPTIMAL_CONSTRAINED and violation(theta) <= tol,
            }
        )
        k += 1
    return out


# --------------------------------------------------------------------- report
def summarise(res: list[dict], base: list[dict] | None, exacts: list, recorded: list | None) -> dict:
    it = np.array([r["iterations"] for r in res], dtype=float)
    d_osqp, d_ctrl, feas_mismatch = 0.0, 0.0, 0
    for r, ex in zip(res, exacts):
        solved = r["status"] is Status.OSQP_SOLVED and r["theta"] is not None
        if solved and ex.feasible:
            d_osqp = max(d_osqp, float(np.abs(r["theta"] - ex.x).max()))
        elif (solved and not ex.feasible) or (r["status"] in bench.OSQP_INFEASIBLE and ex.feasible):
            feas_mismatch += 1
        if r["ctrl_status"] is ControlStatus.OPTIMAL_CONSTRAINED and ex.feasible:
            d_ctrl = max(d_ctrl, float(np.abs(r["ctrl_theta"] - ex.x).max()))
    out = {
        "instances": len(res),
        "iterations_median": float(np.median(it)),
        "iterations_p90": float(np.percentile(it, 90)),
        "iterations_max": int(it.max()),
        "iterations_mean": float(it.mean()),
        "refines": int(sum(r["refines"] for r in res)),
        "total_iterations": int(sum(r["total_iterations"] for r in res)),
        "status": dict(Counter(r["status"].name for r in res)),
        "controller_status": dict(Counter(r["ctrl_status"].value for r in res)),
        "max_abs_theta_minus_exact_osqp": d_osqp,
        "max_abs_theta_minus_exact_controller": d_ctrl,
        "solved_vs_exact_feasibility_mismatches": feas_mismatch,
    }
    if base is not None:
        differ, dmax, it_differ = 0, 0.0, 0
        for r, b in zip(res, base):
            d = float(np.abs(r["ctrl_theta"] - b["ctrl_theta"]).max())
            dmax = max(dmax, d)
            differ += r["ctrl_status"] is not b["ctrl_status"] or d > SAME_TOL
            it_differ += r["iterations"] != b["iterations"]
        out.update(
            {
                "controller_answers_differing_from_defaults": differ,
                "max_abs_controller_theta_minus_defaults": dmax,
                "instances_iterations_differing_from_defaults": it_differ,
            }
        )
    if recorded is not None:  # the defaults' replay against the recorded run
        same_solve = sum(
            r["status"] == s.status
            and r["iterations"] == s.iterations
            and (r["theta"] is None) == (s.theta is None)
            and (s.theta is None or np.array_equal(r["theta"], s.theta))
            for r, (s, _) in zip(res, recorded)
        )
        same_ctrl = sum(
            r["ctrl_status"] is n[2] and np.array_equal(r["ctrl_theta"], n[1]) for r, (_, n) in zip(res, recorded)
        )
        out.update({"replay_solves_equal_recorded": same_solve, "replay_answers_equal_recorded": same_ctrl})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenarios",
        nargs="+",
        default=list(qp_record.DEFAULT_SCENARIOS),
        help="LMT scenario names or files (saturate policy)",
    )
    ap.add_argument(
        "--unexposed",
        action="store_true",
        help="also run the variants of OSQP settings OSQPSettings does not expose (set by a local SimplexQP subclass)",
    )
    ap.add_argument(
        "--json", type=Path, dest="json_out", help="write the table and the numbers here (robotmpc.table/1)"
    )
    args = ap.parse_args(argv)
    command = shlex.join(sys.orig_argv if argv is None else ["benchmarks/osqp_settings.py", *argv])

    runs, notes, library = record(args.scenarios)
    ctrls = [controller(name) for name in args.scenarios]
    roles = list(library.roles)  # `record` numbers the roles so
    solves = [ev for run in runs for ev in run["events"] if ev[0] == qp_record.SOLVE]
    if not solves:
        raise SystemExit("the scenarios made no QP solve")
    exacts = [exact(upper(H), f, G, lo, hi) for (_, _, _, (H, f, G, lo, hi), _) in solves]
    recorded = [(ev[4], n) for ev, n in zip(solves, [n for run_notes in notes for n in run_notes])]
    base_settings = ctrls[0].config.osqp
    if any(c.config.osqp != base_settings for c in ctrls):
        raise SystemExit("the scenarios' OSQP settings differ: run them apart")

    results, skipped, base = {}, [], None
    for name, changes in VARIANTS:
        exposed, extra = split_settings(changes)
        if extra and not args.unexposed:
            skipped.append((name, sorted(extra)))
            continue
        settings = dataclasses.replace(base_settings, **exposed)
        res = []
        for ctrl, run, run_notes in zip(ctrls, runs, notes):
            res += replay(ctrl, run, run_notes, roles, settings, extra if extra else None)
        summary = summarise(res, base, exacts, recorded if base is None else None)
        summary.update({"osqpsettings_replaced": exposed, "osqp_setup_extra": extra})
        results[name] = summary
        if base is None:
            base = res

    per = ", ".join(f"{r['name']} {sum(e[0] == qp_record.SOLVE for e in r['events'])}" for r in runs)
    print(f"LMT (alpha, beta) QP, Python OSQP {osqp.__version__}: {len(solves)} first solves ({per})")
    print(f"project OSQPSettings: {dataclasses.asdict(base_settings)}; initial rho {RHO0} (RHO0, not a setting)")
    d = results["defaults"]
    print(
        f"defaults' replay = recorded run: solves {d['replay_solves_equal_recorded']}/{d['instances']}, "
        f"controller answers {d['replay_answers_equal_recorded']}/{d['instances']}"
    )
    if skipped:
        print("skipped (not exposed by OSQPSettings; --unexposed sets them through a local SimplexQP subclass):")
        for name, keys in skipped:
            print(f"  {name}: {', '.join(keys)}")
    head = (
        f"  {'variant':<28} {'it med':>6} {'p90':>5} {'max':>5} {'refine':>6} {'total it':>9} "
        f"{'|th-ex| osqp':>12} {'|th-ex| ctrl':>12} {'!=def':>5} {'|th-def|':>9}  statuses"
    )
    print("per variant, over the first solves; |th-ex|: max vs the exact oracle; !=def: controller answers")
    print(f"differing from the defaults' (status, or theta by > {SAME_TOL:g})")
    print(head)
    for name, s in results.items():
        differ = s.get("controller_answers_differing_from_defaults", 0)
        dd = s.get("max_abs_controller_theta_minus_defaults", 0.0)
        status = ", ".join(f"{k.removeprefix('OSQP_')} {v}" for k, v in sorted(s["status"].items()))
        print(
            f"  {name:<28} {s['iterations_median']:>6.0f} {s['iterations_p90']:>5.0f} {s['iterations_max']:>5d} "
            f"{s['refines']:>6d} {s['total_iterations']:>9d} {s['max_abs_theta_minus_exact_osqp']:>12.1e} "
            f"{s['max_abs_theta_minus_exact_controller']:>12.1e} {differ:>5d} {dd:>9.1e}  {status}"
        )
    for name, s in results.items():
        if s["solved_vs_exact_feasibility_mismatches"]:
            print(f"  {name}: {s['solved_vs_exact_feasibility_mismatches']} solved/infeasible disagreements with exact")
    print("controller statuses:")
    for name, s in results.items():
        print(f"  {name:<28} {dict(sorted(s['controller_status'].items()))}")
    print(f"command: {command}")
    if args.json_out:
        doc = {"command": command, "scenarios": [r["name"] for r in runs], "skipped": skipped, "variants": results}
        rows = [
            [
                name,
                f"{s['iterations_median']:.0f} / {s['iterations_p90']:.0f} / {s['iterations_max']}",
                str(s["total_iterations"]),
                f"{s['max_abs_theta_minus_exact_controller']:.1e}",
                str(s.get("controller_answers_differing_from_defaults", 0)),
                ", ".join(f"{k} {v}" for k, v in sorted(s["controller_status"].items())),
            ]
            for name, s in results.items()
        ]
        columns = ["variant", "iterations median / p90 / max", "all solves' iterations", "max |theta - exact|"]
        columns += ["answers differing from the defaults'", "controller statuses"]
        notes = [f"{len(solves)} first solves ({per}); ADMM iterations come in multiples of OSQP's check interval."]
        command_line = rerun_command("benchmarks/osqp_settings.py", argv)
        doc = table_record(command_line, columns, rows, notes, data=doc)
        write_text(args.json_out, json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
