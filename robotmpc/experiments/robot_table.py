"""A bundled robot's table: the paper's question asked again on six or seven joints.

``robotmpc reproduce --robot panda --out DIR`` runs, on the robot's bundled
scenarios (``<robot>-<controller>-late``, ``<robot>-<controller>-torque``):

1. every controller (LQ, LM, LMT, MPC) under the late velocity kick and under
   the torque push: verdict, J, saturated and infeasible steps;
2. the sweep of the late kick's amplitude: the largest stable amplitude per
   controller (`robotmpc.experiments.sweep`);
3. a coarse margin map over onsets, both channels (`robotmpc.experiments.margin_map`).

It writes ``robot.json`` (schema ``robotmpc.robot-table/1``), ``robot.md``
(the tables), the runs, the sweep's and the map's files. Whatever the numbers
show is what the table says: whether LMT's advantage over LQ and LM on two
links carries over to more is the question it answers.
"""

from __future__ import annotations

import time
from pathlib import Path

from .._version import __version__
from ..control import CycleLinearAlgebra
from ..native.arm import Arm
from ..runtime import files
from ..runtime.console import progress as progress_bar
from .bundled_scenarios import PAPER_SCENARIO_DIR
from .figures import plot_run
from .runs import run_record, run_scenario, write_json
from .scenarios import load_scenario
from .sweep import sweep, sweep_markdown

TABLE_SCHEMA = "robotmpc.robot-table/1"
CONTROLLERS = ("lq", "lm", "lmt", "mpc")
KINDS = ("late", "torque")
# The coarse map: onsets over the motion and after it, the map's own bisection.
MAP_ONSETS = {"panda": (1.2, 2.4, 3.2), "ur5": (0.8, 1.4, 1.8)}
MAP_BISECTION = 4


def robot_table(
    robot: str,
    out: str | Path,
    executor=None,
    with_sweep: bool = True,
    with_map: bool = True,
    progress: bool = True,
    sweep_grid=None,
    sweep_bisection: int = 6,
) -> dict:
    """Run robot ``robot``'s table into ``out``; its ``robotmpc.robot-table/1`` dict.

    Parameters
    ----------
    robot : str
        A bundled robot with scenarios (``panda``, ``ur5``).
    out : path
        Output directory (created).
    executor : robotmpc.runtime.executors.Executor, optional
        Runs the map's tasks (default: a local process pool).
    with_sweep, with_map : bool
        Also the amplitude sweep, the margin map.
    progress : bool
        Progress bars.
    sweep_grid : sequence of float, optional
        The sweep's amplitudes [rad/s per period] (default 0 to 0.4 by 0.05).
    sweep_bisection : int
        The sweep's bisection steps.

    Returns
    -------
    dict
    """
    if robot not in MAP_ONSETS:
        raise ValueError(
            f"--robot must be one of {sorted(MAP_ONSETS)} (the robots with bundled scenarios), got {robot!r}"
        )
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    scenarios = {
        (c, k): load_scenario(PAPER_SCENARIO_DIR / f"{robot}-{c}-{k}.toml") for c in CONTROLLERS for k in KINDS
    }
    first = scenarios[("lmt", "late")]
    arm = Arm(first.arm)
    linalg = CycleLinearAlgebra(tol=first.controller_config.riccati_tol, nx=arm.nx, nu=arm.nu)
    runs = {}
    with progress_bar(len(scenarios), f"{robot} runs", progress) as bar:
        for (c, k), sc in scenarios.items():
            rec = run_record(sc, run_scenario(sc, arm, linalg))
            write_json(out / "runs" / f"{sc.name}.json", rec)
            plot_run(rec, out / f"{sc.name}.png")
            s = rec["summary"]
            runs[sc.name] = {
                "controller": c,
                "disturbance": k,
                "backend": rec["config"]["backend"],
                "verdict": s["verdict"],
                "J": s["J"],
                "saturated_steps": s["saturated_steps"],
                "infeasible_steps": s["infeasible_steps"],
                "max_tracking_error": s["max_tracking_error"],
            }
            bar.advance(note=sc.name)
    result = {
        "schema": TABLE_SCHEMA,
        "robotmpc_version": __version__,
        "robot": robot,
        "joints": list(arm.robot.joint_names),
        "effort_limits": arm.robot.effort_limits.tolist(),
        "command": f"robotmpc reproduce --robot {robot} --out {out}",
        "runs": runs,
    }
    if with_sweep:
        grid = [round(0.05 * i, 4) for i in range(9)] if sweep_grid is None else list(sweep_grid)
        sw = sweep({"late": first}, arm, linalg, CONTROLLERS, grid, sweep_bisection, progress)
        write_json(out / "sweep.json", sw)
        files.write_text(out / "sweep.md", sweep_markdown(sw) + "\n")
        result["sweep"] = {
            "grid": grid,
            "bisection_steps": sweep_bisection,
            "largest_stable": sw["windows"]["late"]["limits"],
        }
    if with_map:
        from ..runtime.executors import LocalExecutor
        from .margin_map import margin_map

        m = margin_map(
            out / "map",
            executor if executor is not None else LocalExecutor(),
            onsets=list(MAP_ONSETS[robot]),
            bisection_steps=MAP_BISECTION,
            base=str(PAPER_SCENARIO_DIR / f"{robot}-lmt-late.toml"),
            show_progress=progress,
        )
        result["map"] = {
            "onsets": m["onsets"],
            "bisection_steps": MAP_BISECTION,
            "margins": {ch: e["margins"] for ch, e in m["channels"].items()},
            "units": {ch: e["units"] for ch, e in m["channels"].items()},
        }
    result["seconds"] = round(time.perf_counter() - t0, 1)
    write_json(out / "robot.json", result)
    files.write_text(out / "robot.md", table_markdown(result))
    return result


def table_markdown(result: dict) -> str:
    """The tables of a ``robotmpc.robot-table/1`` dict as Markdown.

    Parameters
    ----------
    result : dict
    """
    robot = result["robot"]
    lines = [
        f"# {robot}: LQ, LM, LMT and MPC ({len(result['joints'])} joints)",
        "",
        f"Produced by `{result['command']}` (robotmpc {result['robotmpc_version']}).",
        "",
        "| controller | disturbance | verdict | J | saturated | infeasible |",
        "|---|---|---|---:|---:|---:|",
    ]
    for r in result["runs"].values():
        lines.append(
            f"| {r['controller'].upper()} | {r['disturbance']} | {r['verdict']} | {r['J']:.0f} | "
            f"{r['saturated_steps']} | {r['infeasible_steps']} |"
        )
    if "sweep" in result:
        sw = result["sweep"]
        lines += [
            "",
            f"Largest stable amplitude of the late kick (rad/s per period on every joint; grid "
            f"{sw['grid'][0]:g}-{sw['grid'][-1]:g}, {sw['bisection_steps']} bisection steps):",
            "",
            "| " + " | ".join(c.upper() for c in sw["largest_stable"]) + " |",
            "|" + "---:|" * len(sw["largest_stable"]),
            "| " + " | ".join(f"{v:.3f}" for v in sw["largest_stable"].values()) + " |",
        ]
    if "map" in result:
        m = result["map"]
        for ch, margins in m["margins"].items():
            lines += [
                "",
                f"Margin map, {ch} channel ({m['units'][ch]}; {m['bisection_steps']} bisection steps), by onset [s]:",
                "",
                "| controller | " + " | ".join(f"{t:g}" for t in m["onsets"]) + " |",
                "|---|" + "---:|" * len(m["onsets"]),
            ]
            for c, row in margins.items():
                lines.append(f"| {c.upper()} | " + " | ".join(f"{v:.3f}" for v in row) + " |")
    lines += ["", f"{result['seconds']:.0f} s of wall time.", ""]
    return "\n".join(lines)
