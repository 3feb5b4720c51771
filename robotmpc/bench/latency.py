"""Real-time latency benchmark of the controllers in the paper's closed loop.

``robotmpc bench`` / ``make bench`` / ``python benchmarks/latency.py``.

Every paper scenario is run for every controller, the runs interleaved
(each scenario flown by every controller in turn, in rotating order) so that
the slow load drifts of a shared machine hit all of them alike; passes repeat
until each controller has ``--cycles`` timed cycles. (Interleaving single
cycles instead would make every controller run with caches cold from the
others' work, which no deployed loop sees.) Each cycle is timed
around the controller call with perf_counter_ns; the phases come from the
controller's own timestamps. A warm-up pass is run first and not recorded,
every controller runs `warm_up()` (all code paths once) before its run, and
the garbage collector is paused while timing (as a real-time loop would),
which the output states.

Controllers: ``lq``, ``lm``, ``lmt`` (the C backend: one call into the
generated cycle), ``mpc`` (full constrained linear MPC, the optimality
reference, generated the same way: its sparse QP on OSQP's embedded C),
``lq-python``, ``lm-python``, ``lmt-python``, ``mpc-python`` (the same on
the Python backend: the reference pipeline, OSQP's Python interface), ``naive`` (LMT the plain way: scipy Riccati/Lyapunov, CasADi
Function calls), ``do-mpc`` (the nonlinear MPC a user might pick instead,
`robotmpc.control.do_mpc_peer`, when ``robotmpc[peers]`` is installed; at
~10 ms a cycle it runs only the first ``--do-mpc-cycles`` cycles of the first
pass) and, on a URDF robot (``--robot``) when Crocoddyl is installed,
``crocoddyl-50`` and ``crocoddyl-20`` (its box-FDDP, one iteration a cycle,
`robotmpc.bench.peers`). ``c_floor`` is the same six runs replayed in pure C
(`robotmpc.bench.floor`), no Python.
"""

from __future__ import annotations

import gc
import math
import sys
import time

import numpy as np

from ..control import PHASES, CycleLinearAlgebra
from ..control.interpolation import LMT
from ..control.naive import CasadiModel, NaiveLinearAlgebra
from ..control.result import GAINS_PATHS
from ..experiments.runs import make_controller
from ..experiments.scenarios import paper_scenarios
from ..native.arm import Arm
from ..robots import BUNDLED
from ..sim.simulation import ClosedLoop
from .machine import machine  # noqa: F401  (the bench record's machine; re-exported)
from .peers import CROCODDYL, crocoddyl_controller, crocoddyl_installed, j_ratios

BENCH_SCHEMA = "robotmpc.bench/1"
ALL = ("lq", "lm", "lmt", "mpc", "lq-python", "lm-python", "lmt-python", "mpc-python", "naive", "do-mpc", *CROCODDYL)
DEFAULT = tuple(c for c in ALL if c != "do-mpc" and c not in CROCODDYL)  # the peers join when installed (`available`)
PEERS_MISSING = "its package is not installed (pip install 'robotmpc[peers]')"


def available(names=ALL) -> tuple:
    """``names`` without do-mpc, or the Crocoddyl rows, when the peer's package is missing."""
    import importlib.util

    have = importlib.util.find_spec("do_mpc") is not None
    names = tuple(n for n in names if n != "do-mpc" or have)
    return names if crocoddyl_installed() else tuple(n for n in names if n not in CROCODDYL)


def robot_scenarios(robot: str, joints=None, locked: dict | None = None) -> list:
    """A robot's benchmark runs, LMT under a late velocity kick and a late torque push:
    a bundled robot's files (``<robot>-lmt-late``, ``<robot>-lmt-torque``), or for a
    URDF the same two runs made for it (`robotmpc.experiments.robot_option.bench_scenarios`).

    Parameters
    ----------
    robot : str
        A bundled robot with scenario files (``panda``, ``ur5``), or a URDF file's path.
    joints : sequence of str, optional
        With a URDF: the chain, base to tip (default: every movable joint).
    locked : dict of str to float, optional
        With a URDF: positions of the other movable joints [rad or m].

    Returns
    -------
    list of Scenario
    """
    from ..experiments.bundled_scenarios import PAPER_SCENARIO_DIR
    from ..experiments.robot_option import bench_scenarios, robot_table
    from ..experiments.scenarios import load_scenario

    table = robot_table(robot, joints, locked)
    if "urdf" in table:
        return bench_scenarios(table)
    files = [PAPER_SCENARIO_DIR / f"{robot}-lmt-{kind}.toml" for kind in ("late", "torque")]
    if not all(f.is_file() for f in files):
        with_files = sorted({f.name.split("-")[0] for f in PAPER_SCENARIO_DIR.glob("*-lmt-torque.toml")})
        raise ValueError(
            f"--robot {robot!r}: the paper arm's runs are the default (leave --robot out); "
            f"--robot takes {', '.join(with_files)} or a URDF path"
        )
    return [load_scenario(f) for f in files]


def _controller(name, scenario, arm, linalg, casadi_model):
    if name == "naive":
        ctrl = LMT(scenario.controller_config, arm=casadi_model, linalg=NaiveLinearAlgebra(), backend="python")
    elif name == "do-mpc":
        from ..control.do_mpc_peer import DoMPC

        ctrl = DoMPC(scenario.controller_config, arm=arm)
    elif name in CROCODDYL:
        ctrl = crocoddyl_controller(name, scenario, arm)
    elif name.endswith("-python"):
        ctrl = make_controller(name[: -len("-python")], scenario, arm, linalg, backend="python")
    else:
        ctrl = make_controller(name, scenario, arm, linalg, backend="c")
    ctrl.warm_up()  # as a real-time loop would before going live
    return ctrl


def _stats(us: np.ndarray) -> dict:
    return {
        "min": float(us.min()),
        "p50": float(np.percentile(us, 50)),
        "p99": float(np.percentile(us, 99)),
        "p999": float(np.percentile(us, 99.9)),
        "max": float(us.max()),
    }


def run(
    controllers=DEFAULT,
    cycles: int = 10000,
    progress: bool = True,
    do_mpc_cycles: int = 600,
    floor_passes: int | None = 10,
    robot: str | None = None,
    joints=None,
    locked: dict | None = None,
) -> dict:
    """Run the benchmark.

    Parameters
    ----------
    controllers : tuple of str, optional
        Names from `ALL` (default: all but the peers; the Crocoddyl rows need ``robot``).
    cycles : int, optional
        Timed cycles per controller; passes repeat until each has as many.
    progress : bool, optional
    do_mpc_cycles : int, optional
        The first of each run, first pass only.
    floor_passes : int or None, optional
        Of the pure-C replay (`robotmpc.bench.floor`); 0 or None skips it.
    robot : str, optional
        A bundled robot (``panda``, ``ur5``) or a URDF file's path: its two
        LMT runs (`robot_scenarios`) flown by every controller instead of the
        paper's six (do-mpc's NMPC on the robot's own rigid-body model,
        Crocoddyl's on pinocchio's model of its URDF).
    joints, locked : optional
        With a URDF: the chain and the other joints' positions, as for
        `robotmpc.Arm.from_urdf`.

    Returns
    -------
    dict
        The ``robotmpc.bench/1`` record. A controller's ``J`` is the cost of
        its whole runs (first pass): with fewer ``cycles`` than one pass, or
        for do-mpc's cut runs, it is None and ``J_not_measured`` says why
        (``J_partial_by_scenario`` keeps the cut runs' cost so far, which
        both backends must agree on); ``J_lmt_over_J_mpc`` is then left out.
    """
    scenarios = robot_scenarios(robot, joints, locked) if robot else paper_scenarios()
    arm = Arm(scenarios[0].arm)
    linalg = CycleLinearAlgebra(nx=arm.nx, nu=arm.nu)
    casadi_model = CasadiModel(arm)
    per_pass = sum(int(round(s.duration / arm.dt)) for s in scenarios)
    passes = max(1, math.ceil(cycles / per_pass))

    slow_limit = max(1, math.ceil(do_mpc_cycles / len(scenarios)))

    def one_pass(record: bool, limit: int | None = None, first: bool = False):
        out = {
            c: {"total": [], "cpu": [], "gains_path": [], "steps": [], **{p: [] for p in PHASES}} for c in controllers
        }
        J = {c: {} for c in controllers}
        stable = {c: {} for c in controllers}
        whole = {c: {} for c in controllers}
        for sc in scenarios:
            # Interleave by run: each controller flies this scenario in turn
            # (rotating the order), so slow drifts of the machine's load hit
            # all alike while each loop keeps its own caches warm, as a
            # deployed controller would.
            loops = {}
            order = list(controllers)
            shift = scenarios.index(sc) % len(order)
            for c in order[shift:] + order[:shift]:
                cap = limit
                if c == "do-mpc":
                    if not first:
                        continue
                    cap = slow_limit if limit is None else min(limit, slow_limit)
                lp = ClosedLoop(
                    arm,
                    _controller(c, sc, arm, linalg, casadi_model),
                    sc.trajectory,
                    sc.disturbance,
                    sc.duration,
                    sc.stability,
                )
                while not lp.done and (cap is None or lp.k < cap):
                    lp.step()
                loops[c] = lp
            for c, lp in loops.items():
                n = lp.k
                out[c]["total"].append(lp.cycle_ns[:n])
                out[c]["cpu"].append(lp.cycle_cpu_ns[:n])
                out[c]["gains_path"].append(lp.gains_path[:n])
                out[c]["steps"].append(lp.newton_steps[:n])
                for p in PHASES:
                    out[c][p].append(lp.phase_ns[p][:n])
                if record:
                    res = lp.result()
                    J[c][sc.name] = res.summary.J
                    stable[c][sc.name] = res.summary.stable
                    whole[c][sc.name] = lp.done  # run to its end (or stopped by its stability criterion)
        return out, J, stable, whole

    one_pass(False, limit=20, first=True)  # warm-up: caches, OSQP workspaces, branch predictors
    samples = {
        c: {"total": [], "cpu": [], "gains_path": [], "steps": [], **{p: [] for p in PHASES}} for c in controllers
    }
    J = stable = whole = None
    gc.collect()
    gc_was = gc.isenabled()
    gc.disable()
    t0 = time.perf_counter()
    try:
        # A brief run (fewer cycles than one pass, as in CI) runs the start of
        # every scenario: no run is whole, so there is no J to report (the
        # cost of a run's first steps, before its disturbance, is ~0 for all).
        limit = None if cycles >= per_pass else max(1, math.ceil(cycles / len(scenarios)))
        for i in range(passes):
            got, j, st, wh = one_pass(i == 0, limit=limit, first=i == 0)
            if i == 0:
                J, stable, whole = j, st, wh
            for c in controllers:
                for key in samples[c]:
                    samples[c][key].extend(got[c][key])
            if progress:
                print(f"  pass {i + 1}/{passes} done ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    finally:
        if gc_was:
            gc.enable()
    result = {
        "schema": BENCH_SCHEMA,
        "machine": machine(),
        "robot": "paper" if not robot else robot if robot in BUNDLED else scenarios[0].arm.name,
        "scenarios": [s.name for s in scenarios],
        "cycles": {},
        "controllers": {},
        "partial_runs": limit is not None,
        "notes": [
            "shared machine: absolute times are noisy; compare the ratios, measured side by side "
            "in one run with the controllers interleaved",
            "garbage collector paused while timing; each controller warmed up (Controller.warm_up) before its run",
            "total = wall time of the controller call, cpu = its thread's CPU time (less what other load "
            "preempted); phases from the controller's own timestamps",
        ],
    }
    for c in controllers:
        tot = np.concatenate(samples[c]["total"]) / 1e3
        cut = [s for s, w in whole[c].items() if not w]
        if not cut:
            not_measured = None
        elif c == "do-mpc":
            not_measured = f"the first {slow_limit} cycles of each run only"
        else:
            not_measured = (
                f"--cycles {cycles} is fewer than one pass of {per_pass}, every scenario run whole; "
                f"each run stopped after {limit} of its cycles"
            )
        result["cycles"][c] = int(tot.size)
        phases = {p: np.concatenate(samples[c][p]) / 1e3 for p in PHASES}
        paths = [g for run in samples[c]["gains_path"] for g in run]
        steps = np.concatenate(samples[c]["steps"])
        warm_steps = steps[np.array([g == "warm" for g in paths], dtype=bool)] if paths else steps[:0]
        result["controllers"][c] = {
            # How each timed cycle got its LQ gain (ControlResult.gains_path), and the warm ones' Newton steps.
            "gains_paths": {g: paths.count(g) for g in GAINS_PATHS if paths.count(g)},
            "newton_steps": {int(v): int(np.sum(warm_steps == v)) for v in np.unique(warm_steps)},
            "total_us": _stats(tot),
            "cpu_us": _stats(np.concatenate(samples[c]["cpu"]) / 1e3),
            "phases_us": {
                p: {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99))} for p, v in phases.items()
            },
            "misses_10ms": int(np.sum(tot > 10_000)),
            "misses_1ms": int(np.sum(tot > 1_000)),
            # J is the cost of a whole run: only runs flown to their end count.
            "J": None if cut else float(sum(J[c].values())),
            "J_by_scenario": {s: v for s, v in J[c].items() if whole[c][s]},
            "J_not_measured": not_measured,
            "J_partial_by_scenario": {s: J[c][s] for s in cut},  # the cut runs' cost so far (backends agree)
            "stable_by_scenario": {s: v for s, v in stable[c].items() if whole[c][s]},
        }
    if "do-mpc" in controllers:
        result["notes"].append(f"do-mpc: the first {slow_limit} cycles of each run, first pass only (no J)")
    C = result["controllers"]
    ratios = {}
    for c in ("lq", "lm", "lmt", "mpc"):
        if c in C and f"{c}-python" in C:
            for q in ("p50", "p99"):
                ratios[f"{c}_c_speedup_over_python_{q}"] = C[f"{c}-python"]["total_us"][q] / C[c]["total_us"][q]
    if "lmt" in C:
        for peer in ("mpc", "mpc-python", "naive", "do-mpc", *CROCODDYL):
            if peer in C:
                key = peer.replace("-", "_")
                ratios[f"lmt_speedup_over_{key}_p50"] = C[peer]["total_us"]["p50"] / C["lmt"]["total_us"]["p50"]
                ratios[f"lmt_speedup_over_{key}_p99"] = C[peer]["total_us"]["p99"] / C["lmt"]["total_us"]["p99"]
        mpc = "mpc" if "mpc" in C else "mpc-python" if "mpc-python" in C else None  # the same runs on either backend
        if mpc and C["lmt"]["J"] is not None and C[mpc]["J"] is not None:
            M = C[mpc]
            ratios["J_lmt_over_J_mpc"] = C["lmt"]["J"] / M["J"]
            both = [s for s, ok in C["lmt"]["stable_by_scenario"].items() if ok and M["stable_by_scenario"].get(s)]
            if both:
                ratios["J_lmt_over_J_mpc_by_scenario"] = {
                    s: C["lmt"]["J_by_scenario"][s] / M["J_by_scenario"][s] for s in both
                }
        ratios.update(j_ratios(C))
    result["ratios"] = ratios
    if robot and robot not in BUNDLED:  # a URDF of one's own: which file and chain
        arm_robot = scenarios[0].arm
        result["urdf"] = {
            "path": scenarios[0].urdf,
            "joints": list(arm_robot.joint_names),
            "locked": dict(arm_robot.locked),
        }
    if floor_passes:
        from .floor import floor  # compiles the C replay with gcc

        result["c_floor"] = floor(passes=floor_passes, scenarios=scenarios if robot else None)
    return result
