"""Margin maps: each controller's largest rejected disturbance against its onset.

For each controller, channel (`robotmpc.experiments.tasks.CHANNELS`) and onset ``t_on``
on a grid over the motion, the disturbance ``d = a * shape`` acts from
``t_on`` for ``window`` seconds (the paper's windows are 0.2 s) on the base
scenario (``lmt-late`` by default: the paper's trajectory, settings and
stability criterion), and the largest stable ``a`` is bisected
(`robotmpc.experiments.tasks.largest_rejected`). A run lasts the base scenario's
duration, or longer where the stability check (``settle_time`` after the
window) would not fit in it; so at the paper's late onset (3.2 s) the run is
exactly the sweep's (`robotmpc.experiments.sweep`) and the two agree.

``robotmpc map --out DIR`` writes ``DIR/map.json`` (schema ``robotmpc.map/1``),
``DIR/map.md``, ``DIR/map.png`` and one record per task in ``DIR/tasks/``
(resumable with ``--resume``).
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path

import numpy as np

from ..model.contract import InputError
from ..runtime import files
from ..runtime.console import progress
from ..runtime.taskstore import TaskStore
from .runs import write_json
from .scenario_schema import ScenarioError
from .scenarios import scenario_data, scenario_from_dict
from .tasks import CHANNEL_UNITS, CHANNELS, MAX_BISECTION_STEPS, channel_shape, check_result, run_task

MAP_SCHEMA = "robotmpc.map/1"
CONTROLLERS = ("lq", "lm", "lmt", "mpc")
PAPER_WINDOWS = {"early": (0.75, 0.95), "late": (3.2, 3.4)}
# Bisection per channel: the first amplitude after 0, the largest tried.
START = {"state": 0.1, "torque": 0.1}
CAP = {"state": 12.8, "torque": 12.8}
# Onsets of one map, bounded before any task is built: each costs a bisection
# per controller and channel (the default grid's 46 onsets took 257 s on two
# workers), so 10_000 onsets (a 10 ms grid, one control period, over 100 s;
# a finer grid repeats windows) are ~15 hours on two cores; a grid of 4.5e9
# onsets (step 1e-9 s) was being built in memory before the first run.
MAX_ONSETS = 10_000


def onset_grid(start: float = 0.5, stop: float = 5.0, step: float = 0.1, paper: bool = True) -> list[float]:
    """Onsets ``start, start + step, ..., stop`` [s] (rounded to 1e-9 s),
    with the paper's two onsets (0.75 and 3.2 s) added where they fall inside
    ``[start, stop]`` and ``paper`` is set, so the map always shows them.

    Parameters
    ----------
    start, stop, step : float
        [s] ``0 <= start <= stop``, ``step > 0``.
    paper : bool
        Add the paper's onsets.

    Returns
    -------
    list of float
        Sorted, at most `MAX_ONSETS` (+ 2) of them.

    Raises
    ------
    robotmpc.model.contract.InputError
        A grid of more than `MAX_ONSETS` onsets (counted before it is built).
    ValueError
        An empty or backward range.
    """
    if not (step > 0 and stop >= start >= 0):
        raise ValueError(f"onsets need 0 <= start <= stop and step > 0, got {start}:{stop}:{step}")
    span = (stop - start) / step  # inf for an infinite stop or a subnormal step
    if not span + 1 <= MAX_ONSETS:
        raise InputError(
            "onsets",
            f"{start:g}:{stop:g}:{step:g} has {span + 1:.6g} onsets, more than MAX_ONSETS = {MAX_ONSETS} "
            f"(robotmpc.experiments.margin_map): use a coarser step",
            bound=MAX_ONSETS,
        )
    n = math.floor(span + 1e-9) + 1
    grid = {round(start + i * step, 9) for i in range(n)}
    if paper:
        grid |= {a for a, _ in PAPER_WINDOWS.values() if start - 1e-9 <= a <= stop + 1e-9}
    return sorted(grid)


def _window_data(base: dict, t_on: float, window: float, channel: str, nq: int = 2) -> dict:
    data = copy.deepcopy(base)
    t_off = round(t_on + window, 9)
    settle = data.get("stability", {}).get("settle_time", 1.0)
    data["scenario"]["duration"] = max(float(data["scenario"]["duration"]), round(t_off + settle + 0.5, 9))
    data["disturbance"] = {
        "channel": channel,
        "t_on": t_on,
        "t_off": t_off,
        "amplitude": [0.0] * (2 * nq if channel == "state" else nq),
    }
    return data


def map_tasks(
    onsets,
    controllers=CONTROLLERS,
    channels=CHANNELS,
    window: float = 0.2,
    bisection_steps: int = 7,
    base: str = "lmt-late",
) -> list[dict]:
    """The map's tasks (plain data; see `robotmpc.experiments.tasks.run_task`).

    Parameters
    ----------
    onsets : sequence of float
        [s] at most `MAX_ONSETS`.
    controllers, channels : tuple of str
    window : float
        [s] > 0.
    bisection_steps : int
        In [0, `robotmpc.experiments.tasks.MAX_BISECTION_STEPS`].
    base : str
        Bundled scenario name or scenario file.

    Returns
    -------
    list of dict

    Raises
    ------
    robotmpc.model.contract.InputError
        Too many onsets or bisection steps.
    ValueError
        An unknown controller or channel, a bad window or base.
    """
    for c in controllers:
        if c not in CONTROLLERS:
            raise ValueError(f"unknown controller {c!r} (known: {list(CONTROLLERS)})")
    for ch in channels:
        if ch not in CHANNELS:
            raise ValueError(f"unknown channel {ch!r} (known: {list(CHANNELS)})")
    if not window > 0:
        raise ValueError(f"window must be > 0 s, got {window}")
    if isinstance(bisection_steps, bool) or not isinstance(bisection_steps, int) or bisection_steps < 0:
        raise ValueError(f"bisection_steps must be a non-negative integer, got {bisection_steps!r}")
    if bisection_steps > MAX_BISECTION_STEPS:
        raise InputError(
            "bisection_steps",
            f"must be <= MAX_BISECTION_STEPS = {MAX_BISECTION_STEPS} (robotmpc.experiments.tasks), got {bisection_steps}",
            bound=MAX_BISECTION_STEPS,
        )
    onsets = list(onsets)
    if len(onsets) > MAX_ONSETS:
        raise InputError(
            "onsets",
            f"has {len(onsets)} onsets, more than MAX_ONSETS = {MAX_ONSETS} (robotmpc.experiments.margin_map)",
            bound=MAX_ONSETS,
        )
    data = scenario_data(base)
    # The base's arm and limits: the paper arm's, or a [robot]'s (its torque limits from the URDF).
    u_max = scenario_from_dict(data, str(base)).controller_config.u_max.tolist()
    tasks = []
    for ch in channels:
        for t_on in onsets:
            wdata = _window_data(data, float(t_on), window, ch, len(u_max))
            traj = wdata["trajectory"]
            if t_on < float(traj.get("t_start", 0.0)) - 1e-9:
                raise ScenarioError(f"onset {t_on} s is before the motion starts ({traj.get('t_start', 0.0)} s)")
            for c in controllers:
                tasks.append(
                    {
                        "id": f"{ch}-{c}-t{t_on:.3f}",
                        "kind": "margin",
                        "controller": c,
                        "channel": ch,
                        "t_on": float(t_on),
                        "scenario": wdata,
                        "shape": list(channel_shape(ch, u_max)),
                        "margin": {"start": START[ch], "cap": CAP[ch], "steps": bisection_steps},
                    }
                )
    return tasks


def margin_map(
    out_dir: str | Path,
    executor,
    onsets=None,
    controllers=CONTROLLERS,
    channels=CHANNELS,
    window: float = 0.2,
    bisection_steps: int = 7,
    base: str = "lmt-late",
    resume: bool = False,
    show_progress: bool = True,
) -> dict:
    """Run (or resume) the map on ``executor`` and write its files; the map's dict.

    Parameters
    ----------
    out_dir : path
        Gets ``map.json``, ``map.md``, ``map.png`` and ``tasks/``.
    executor : robotmpc.runtime.executors.Executor
    onsets : list of float, optional
        [s] (default `onset_grid`).
    controllers, channels : tuple of str
        Which controllers (lq, lm, lmt, mpc) and channels (state, torque).
    window : float
        [s] the disturbance's length.
    bisection_steps : int
        After the doubling bracket.
    base : str
        Bundled scenario name or scenario file: the plan and settings.
    resume : bool
        Keep the tasks already recorded in ``out_dir/tasks``.
    show_progress : bool
        Draw a progress bar on a terminal.
    """
    onsets = onset_grid() if onsets is None else [float(t) for t in onsets]
    tasks = map_tasks(onsets, controllers, channels, window, bisection_steps, base)
    out_dir = Path(out_dir)
    store = TaskStore(out_dir / "tasks", resume=resume, check=check_result)
    todo = store.pending(tasks)
    t0 = time.perf_counter()
    with progress(len(tasks), "margin map", show_progress) as advance:
        advance(len(tasks) - len(todo))
        for task, result in executor.run(run_task, todo):
            store.put(task, result)
            advance()
    results = store.results(tasks)
    out = {
        "schema": MAP_SCHEMA,
        "base_scenario": base,
        "window": window,
        "onsets": onsets,
        "controllers": list(controllers),
        "paper_windows": {k: list(v) for k, v in PAPER_WINDOWS.items()},
        "bisection": {
            "steps": bisection_steps,
            "start": {c: START[c] for c in channels},
            "cap": {c: CAP[c] for c in channels},
        },
        "channels": {},
    }
    by_id = {t["id"]: r for t, r in zip(tasks, results)}
    for ch in channels:
        entry = {
            "units": CHANNEL_UNITS[ch],
            "shape": next(t["shape"] for t in tasks if t["channel"] == ch),
            "margins": {},
            "brackets": {},
            "censored": {},
        }
        for c in controllers:
            rs = [by_id[f"{ch}-{c}-t{t:.3f}"] for t in onsets]
            entry["margins"][c] = [r["margin"] for r in rs]
            entry["brackets"][c] = [r["bracket"] for r in rs]
            entry["censored"][c] = [r["censored"] for r in rs]
        if "lm" in controllers and "lmt" in controllers:
            entry["lmt_minus_lm"] = [b - a for a, b in zip(entry["margins"]["lm"], entry["margins"]["lmt"])]
        out["channels"][ch] = entry
    out["run_info"] = {
        **executor.describe(),
        "tasks": len(tasks),
        "tasks_run_now": len(todo),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    write_json(out_dir / "map.json", out)
    files.write_text(out_dir / "map.md", map_markdown(out) + "\n")
    from .figures import plot_margin_map

    plot_margin_map(out, out_dir / "map.png")
    return out


def lmt_vs_lm(entry: dict, resolution: float) -> dict:
    """How often LMT's margin is above, below or within ``resolution`` of LM's."""
    d = np.asarray(entry["lmt_minus_lm"])
    return {
        "above": int((d > resolution).sum()),
        "below": int((d < -resolution).sum()),
        "tied": int((np.abs(d) <= resolution).sum()),
        "mean": float(d.mean()) if d.size else 0.0,
    }


def map_markdown(m: dict) -> str:
    """Per channel: the margins at the paper's windows, how LMT and LM compare
    over all onsets, and the whole table."""
    ctrls = m["controllers"]
    lines = [f"# Margin map ({m['base_scenario']}, {m['window']:g} s windows)", ""]
    for ch, e in m["channels"].items():
        lines += [f"## Channel `{ch}` (a in {e['units']})", ""]
        if "lmt_minus_lm" in e:
            widths = [b[1] - b[0] for c in ("lm", "lmt") for b in e["brackets"][c] if b[1] is not None]
            res = max(widths) if widths else 0.0
            cmp_ = lmt_vs_lm(e, res)
            lines.append(
                f"LMT - LM over {len(m['onsets'])} onsets: LMT higher at {cmp_['above']}, lower at "
                f"{cmp_['below']}, within the bisection's resolution ({res:.4f}) at {cmp_['tied']}; "
                f"mean difference {cmp_['mean']:+.4f}."
            )
            lines.append("")
        lines.append(
            "| onset [s] | " + " | ".join(c.upper() for c in ctrls) + (" | LMT - LM |" if "lmt_minus_lm" in e else " |")
        )
        lines.append("|---|" + "---|" * (len(ctrls) + ("lmt_minus_lm" in e)))
        for i, t in enumerate(m["onsets"]):
            mark = "".join(f" ({k})" for k, (a, b) in m["paper_windows"].items() if abs(t - a) < 1e-9)
            cells = [f"{e['margins'][c][i]:.4f}{'+' if e['censored'][c][i] else ''}" for c in ctrls]
            if "lmt_minus_lm" in e:
                cells.append(f"{e['lmt_minus_lm'][i]:+.4f}")
            lines.append(f"| {t:.2f}{mark} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append(
        "A margin is the largest amplitude whose run is `stable` (bisected; `+`: stable up to the cap). "
        f"Command: `robotmpc map --out DIR`; {m['run_info']['tasks']} tasks, "
        f"{m['bisection']['steps']} bisection steps each."
    )
    return "\n".join(lines)
