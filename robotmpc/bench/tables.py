"""The benchmark's printed report (`robotmpc.bench.latency` measures, this prints)."""

from __future__ import annotations

import numpy as np

from ..control import PHASES
from .stress import FAILURE_COUNTS


def table(result: dict) -> str:
    """The printed report of ``result``, a ``robotmpc.bench/1`` record (`run`).

    Parameters
    ----------
    result : dict
    """
    lines = [
        f"robotmpc bench: {result['machine']['cpu']}, {result['machine']['cores']} cores, "
        f"Python {result['machine']['python']}"
    ]
    lines += [f"  ({n})" for n in result["notes"]]
    head = (
        f"{'controller':<12} {'cycles':>7} {'min':>8} {'p50':>8} {'p99':>8} {'p99.9':>8} {'max':>9} "
        f"{'>10ms':>6} {'>1ms':>6} {'J':>10}   [us]"
    )
    lines += ["", head, "-" * len(head)]
    for c, d in result["controllers"].items():
        t = d["total_us"]
        lines.append(
            f"{c:<12} {result['cycles'][c]:>7} {t['min']:>8.1f} {t['p50']:>8.1f} {t['p99']:>8.1f} "
            f"{t['p999']:>8.1f} {t['max']:>9.1f} {d['misses_10ms']:>6} {d['misses_1ms']:>6} "
            + ("         -" if d["J"] is None else f"{d['J']:>10.0f}")
        )
    reasons = {}
    for c, d in result["controllers"].items():
        if d["J"] is None:
            reasons.setdefault(d.get("J_not_measured") or "no whole runs", []).append(c)
    for why, names in reasons.items():
        every = len(names) == len(result["controllers"])
        lines.append(f"J: not measured{'' if every else ' for ' + ', '.join(names)} ({why})")
    if all("cpu_us" in d for d in result["controllers"].values()):
        lines += ["", "CPU time of the call, p50 / p99 / max [us]:"]
        for c, d in result["controllers"].items():
            t = d["cpu_us"]
            lines.append(f"{c:<12} {t['p50']:>8.1f} / {t['p99']:.1f} / {t['max']:.1f}")
    lines += ["", "phases p50 / p99 [us]:", f"{'controller':<12} " + " ".join(f"{p:>17}" for p in PHASES)]
    for c, d in result["controllers"].items():
        lines.append(
            f"{c:<12} " + " ".join(f"{d['phases_us'][p]['p50']:>8.1f}/{d['phases_us'][p]['p99']:<8.1f}" for p in PHASES)
        )
    if result["ratios"]:
        lines.append("")
        for k, v in result["ratios"].items():
            if isinstance(v, dict):
                lines.append(f"{k}: " + ", ".join(f"{s} {r:.3f}" for s, r in v.items()))
            else:
                lines.append(f"{k}: {v:.2f}")
    fl = result.get("c_floor")
    if fl:
        lines += [
            "",
            f"pure C floor ({'the six runs' if result.get('robot', 'paper') == 'paper' else 'the runs'} replayed in C, {fl['passes']} passes, no Python; "
            f"bit-identical to the Python calls: {fl['bit_identical_to_python_call']}) [us]:",
        ]
        for c, d in fl["controllers"].items():
            lines.append(
                f"{c + ' (C)':<12} {d['calls']:>7} {d['min_us']:>8.1f} {d['p50_us']:>8.1f} {d['p99_us']:>8.1f} "
                f"{d['p99.9_us']:>8.1f} {d['max_us']:>9.1f}"
            )
    lines.append("budget: the paper's T = 10 ms; a 1 kHz loop leaves 1 ms")
    return "\n".join(lines)


def _median(values) -> float:
    return float(np.median(np.asarray(values, dtype=float)))


def _fmt(v: float) -> str:
    return f"{v:.0f}" if abs(v) >= 1000 else (f"{v:.1f}" if abs(v) >= 10 else f"{v:.2f}")


def markdown(records: list[dict]) -> str:
    """Markdown tables of several ``robotmpc.bench/1`` records of one robot:
    medians across the runs.

    The latency table (per controller the median over the runs of p50,
    p99, p99.9 and max, the misses of 1 ms per run, J) and the pure-C
    floor; the calls' CPU time (where the records have it); the phases'
    p50 / p99 (medians over the runs); the LQ gain's
    paths and Newton steps (summed over the runs); the ratios the records
    carry (median, with each run's value). The records are read as
    written, nothing is measured.

    Parameters
    ----------
    records : list of dict
        ``robotmpc bench --json`` records, all of one robot.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        Records of several robots.
    """
    robots = {r.get("robot", "paper") for r in records}
    if len(robots) != 1:
        raise ValueError(f"the records are of several robots: {sorted(robots)}")
    names = list(records[0]["controllers"])
    m = records[0]["machine"]
    out = [
        f"{len(records)} runs on {m['cpu']}, {m['cores']} cores, Python {m['python']}, robot {robots.pop()}",
        "",
        "| controller | cycles | p50 | p99 | p99.9 | max [us] | misses of 1 ms (per run) | J |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in names:
        rows = [r["controllers"][c] for r in records if c in r["controllers"]]
        t = {k: _median([row["total_us"][k] for row in rows]) for k in ("p50", "p99", "p999", "max")}
        misses = ", ".join(str(row["misses_1ms"]) for row in rows)
        J = rows[0]["J"]
        out.append(
            f"| {c} | {records[0]['cycles'][c]} | {_fmt(t['p50'])} | {_fmt(t['p99'])} | {_fmt(t['p999'])} | "
            f"{_fmt(t['max'])} | {misses} | {'-' if J is None else f'{J:.0f}'} |"
        )
    floor = [r["c_floor"] for r in records if r.get("c_floor")]
    for c in floor[0]["controllers"] if floor else ():
        s = [f["controllers"][c] for f in floor]
        t = {k: _median([x[f"{k}_us"] for x in s]) for k in ("p50", "p99", "p99.9", "max")}
        same = all(f["bit_identical_to_python_call"] for f in floor)
        out.append(
            f"| {c}, pure C | {s[0]['calls']} | {_fmt(t['p50'])} | {_fmt(t['p99'])} | {_fmt(t['p99.9'])} | "
            f"{_fmt(t['max'])} | | {'bit-identical' if same else 'NOT bit-identical'} |"
        )
    with_cpu = [c for c in names if all("cpu_us" in r["controllers"][c] for r in records if c in r["controllers"])]
    if with_cpu:  # the call's CPU time (records from before it was measured have none)
        out += ["", "| controller | CPU time p50 | p99 | max [us] |", "|---|---|---|---|"]
        for c in with_cpu:
            rows = [r["controllers"][c] for r in records if c in r["controllers"]]
            t = {k: _median([row["cpu_us"][k] for row in rows]) for k in ("p50", "p99", "max")}
            out.append(f"| {c} | {_fmt(t['p50'])} | {_fmt(t['p99'])} | {_fmt(t['max'])} |")
    out += ["", "| controller | " + " | ".join(PHASES) + " |", "|---|" + "---|" * len(PHASES)]
    for c in names:
        rows = [r["controllers"][c] for r in records if c in r["controllers"]]
        cells = []
        for p in PHASES:
            p50 = _median([row["phases_us"][p]["p50"] for row in rows])
            p99 = _median([row["phases_us"][p]["p99"] for row in rows])
            cells.append(f"{_fmt(p50)} / {_fmt(p99)}")
        out.append(f"| {c} | " + " | ".join(cells) + " |")
    out += ["", "| controller | LQ gain: warm / cold cycles | Newton steps of the warm ones: cycles |"]
    out.append("|---|---|---|")
    for c in names:
        rows = [r["controllers"][c] for r in records if c in r["controllers"]]
        paths: dict[str, int] = {}
        steps: dict[int, int] = {}
        for row in rows:
            for k, v in (row.get("gains_paths") or {}).items():
                paths[k] = paths.get(k, 0) + v
            for k, v in (row.get("newton_steps") or {}).items():
                steps[int(k)] = steps.get(int(k), 0) + v
        if paths.get("warm") or paths.get("cold"):
            hist = ", ".join(f"{k}: {steps[k]}" for k in sorted(steps))
            out.append(f"| {c} | {paths.get('warm', 0)} / {paths.get('cold', 0)} | {hist} |")
    out += ["", "| ratio | median | runs |", "|---|---|---|"]
    for k in records[0].get("ratios", {}):
        vals = [r["ratios"][k] for r in records if isinstance(r.get("ratios", {}).get(k), (int, float))]
        if vals:
            out.append(f"| {k} | {_median(vals):.2f} | {', '.join(f'{v:.2f}' for v in vals)} |")
    return "\n".join(out)


def stress_markdown(records: list[dict]) -> str:
    """One row per ``robotmpc.stress/1`` record (one seed each).

    Parameters
    ----------
    records : list of dict

    Returns
    -------
    str
    """
    lines = [
        "| seed | cycles (runs) | faults injected = handled | non-finite commands, exceptions escaped, "
        "poisoned controllers, lost records, infeasible claimed feasible | deadline fallbacks: saturate / soft "
        "| stopped runs | cycle p50 / p99 / max [us]: saturate; soft |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sorted(records, key=lambda r: r["seed"]):
        faults = ", ".join(
            f"{k} {v['injected']}" + ("" if v["injected"] == v["handled"] else f" (handled {v['handled']})")
            for k, v in r["faults"].items()
        )
        bad = ", ".join(str(r[k]) for k in FAILURE_COUNTS)
        by = r["deadline_fallbacks_by_policy"]
        cyc = "; ".join(
            f"{r['cycle_us'][p]['p50']} / {r['cycle_us'][p]['p99']} / {r['cycle_us'][p]['max']}"
            for p in ("saturate", "soft")
        )
        lines.append(
            f"| {r['seed']} | {r['cycles']} ({r['runs']}) | {faults} | {bad} | "
            f"{by.get('saturate', 0)} / {by.get('soft', 0)} of {r['cycle_us']['saturate']['calls']} / "
            f"{r['cycle_us']['soft']['calls']} | {r['stopped_runs']} | {cyc} |"
        )
    return "\n".join(lines)


def _dotted(record: dict, path: str):
    value = record
    for key in path.split("."):
        value = value[key]
    return float(value)


def targets_markdown(records: list[dict], targets: list[dict]) -> str:
    """Latency targets against ``robotmpc.bench/1`` records: does each hold?

    Parameters
    ----------
    records : list of dict
        Bench records, of one robot or several.
    targets : list of dict
        Each with ``what`` (the row's text), ``robot``, ``value`` (a dotted
        path into a record, e.g. ``"c_floor.controllers.lmt.p50_us"``),
        ``op`` (``"<="`` or ``">="``), ``bound`` and ``unit`` (``"us"`` or
        ``"x"``).

    Returns
    -------
    str
        One row per target: the median of ``value`` over that robot's
        records, each record's value, and whether the median meets the bound.

    Raises
    ------
    ValueError
        A target of a robot with no record, an unknown ``op``, or a path
        that is not in the records.
    """
    lines = ["| target | measured (median of the runs) | runs | |", "|---|---|---|---|"]
    for t in targets:
        mine = [r for r in records if r.get("robot", "paper") == t["robot"]]
        if not mine:
            raise ValueError(f"target {t['what']!r}: no bench record of robot {t['robot']!r}")
        try:
            values = [_dotted(r, t["value"]) for r in mine]
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"target {t['what']!r}: {t['value']!r} is not in the records") from None
        if t["op"] not in ("<=", ">="):
            raise ValueError(f"target {t['what']!r}: op must be <= or >=, got {t['op']!r}")
        med = float(np.median(values))
        holds = med <= t["bound"] if t["op"] == "<=" else med >= t["bound"]
        fmt = (lambda v: f"{v:.2f}x") if t["unit"] == "x" else (lambda v: f"{v:.1f} us")
        lines.append(
            f"| {t['what']} | {fmt(med)} | {', '.join(fmt(v) for v in values)} | {'holds' if holds else 'missed'} |"
        )
    return "\n".join(lines)


TABLE_SCHEMA = "robotmpc.table/1"


def table_record(
    command: str, columns: list[str], rows: list[list], notes: list[str] | tuple = (), data: dict | None = None
) -> dict:
    """A benchmark script's table as a record (schema ``robotmpc.table/1``),
    for its ``--json``: `robotmpc report` and the docs render it
    (`table_markdown`), so a rerun on another machine regenerates the table.

    Parameters
    ----------
    command : str
        The command that measured it, as a user reruns it.
    columns : list of str
        The header.
    rows : list of list
        The cells, already formatted (str) or numbers.
    notes : sequence of str
        Lines printed under the table.
    data : dict, optional
        The numbers behind the table, kept in the record as ``data``.

    Returns
    -------
    dict
        With this machine (`robotmpc.bench.machine.machine`).

    Raises
    ------
    ValueError
        A row whose length is not the header's.
    """
    from .machine import machine

    bad = [r for r in rows if len(r) != len(columns)]
    if bad:
        raise ValueError(f"rows of {len(bad[0])} cells under {len(columns)} columns: {bad[0]}")
    return {
        "schema": TABLE_SCHEMA,
        "command": command,
        "machine": machine(),
        "columns": list(columns),
        "rows": [[c if isinstance(c, str) else float(c) for c in r] for r in rows],
        "notes": list(notes),
        **({} if data is None else {"data": data}),
    }


def table_markdown(record: dict) -> str:
    """The Markdown of a ``robotmpc.table/1`` record (`table_record`).

    Parameters
    ----------
    record : dict

    Returns
    -------
    str
        The command, the table, then its notes.
    """

    def cell(c) -> str:
        return (c if isinstance(c, str) else f"{c:g}").replace("|", "\\|")

    lines = [f"`{record['command']}`:", ""]
    lines.append("| " + " | ".join(cell(c) for c in record["columns"]) + " |")
    lines.append("|" + "---|" * len(record["columns"]))
    lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in record["rows"]]
    if record.get("notes"):
        lines += [""] + list(record["notes"])
    return "\n".join(lines)


def rerun_command(script: str, argv: list[str] | None) -> str:
    """How to rerun a benchmark script: ``python SCRIPT ARGS``, its
    ``--json FILE`` left out (the record is where it was written).

    Parameters
    ----------
    script : str
        The script's path from the checkout's root.
    argv : list of str or None
        Its arguments (None: ``sys.argv[1:]``).

    Returns
    -------
    str
    """
    import shlex
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    kept, skip = [], False
    for a in args:
        if skip:
            skip = False
        elif a == "--json":
            skip = True
        elif not a.startswith("--json="):
            kept.append(a)
    return shlex.join(["python", script, *kept])


def write_table(path, record: dict) -> None:
    """Write a `table_record` atomically (the scripts' ``--json``).

    Parameters
    ----------
    path : path
    record : dict
    """
    import json

    from ..runtime import files

    files.write_text(path, json.dumps(record, indent=1) + "\n")
