"""Markdown tables from the results' JSON records: ``robotmpc report``.

Every measured table in the docs is made here, from the JSON a command
wrote (``robotmpc reproduce``, ``map``, ``study``, ``bench --json``,
``stress --json``, ``make mutate``), never typed by hand: rerun the
commands on another machine and ``robotmpc report DIR`` gives that
machine's tables. The docs build renders the records kept in
``docs/measured/<set>/`` the same way (``docs/conf.py``).

A record is recognised by its ``schema``. A directory stands for the
records in it and its subdirectories (run records and task stores are not
reports and are skipped). Several ``robotmpc.bench/1`` records of one robot
make one table of medians across them. Each table says what machine it
was measured on, from the record or from a ``machine.json`` beside it
(`machine_record` writes one).
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Iterable
from pathlib import Path

from .bench import tables as bench_tables
from .bench.tables import TABLE_SCHEMA as BENCH_TABLE_SCHEMA
from .bench.tables import stress_markdown, targets_markdown
from .bench.tables import table_markdown as bench_table_markdown
from .experiments.map_tables import map_summary, policy_markdown
from .experiments.margin_map import MAP_SCHEMA, map_markdown
from .experiments.reproduce import REPRODUCE_SCHEMA
from .experiments.robot_table import TABLE_SCHEMA, table_markdown
from .experiments.robustness import SCHEMA as ROBUSTNESS_SCHEMA
from .experiments.robustness import robustness_markdown
from .experiments.study import STUDY_SCHEMA, studies_markdown, study_markdown
from .experiments.sweep import sweep_markdown
from .runtime import files

BENCH_SCHEMA = "robotmpc.bench/1"
STRESS_SCHEMA = "robotmpc.stress/1"
MUTATION_SCHEMA = "robotmpc.mutation/1"
MACHINE_SCHEMA = "robotmpc.machine/1"


class ReportError(ValueError):
    """A record that cannot be reported: unreadable, not JSON, or of an
    unknown schema (named with the file)."""


def machine_record() -> dict:
    """This machine, as the reports name it: the CPU model, its cores,
    the platform and the package versions (schema ``robotmpc.machine/1``).

    Returns
    -------
    dict
    """
    from .bench.machine import machine

    return {"schema": MACHINE_SCHEMA, **machine()}


def _machine_line(record: dict, path: Path) -> str:
    m = record.get("machine")
    if not isinstance(m, dict) or "cpu" not in m:
        beside = path.parent / "machine.json"
        try:
            m = json.loads(beside.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return "Machine: not recorded."
    cores = f", {m['cores']} cores" if "cores" in m else ""
    python = m.get("python", "")
    python = f", {python}" if str(python).startswith("Python") else (f", Python {python}" if python else "")
    return f"Machine: {m.get('cpu', 'unknown CPU')}{cores}{python}."


def _demote(markdown: str, levels: int) -> str:
    """Push every heading of ``markdown`` down by ``levels``."""
    out = []
    for line in markdown.splitlines():
        if line.startswith("#"):
            line = "#" * levels + line
        out.append(line)
    return "\n".join(out)


def _verdict(summary: dict) -> str:
    return summary.get("verdict") or ("stable" if summary["stable"] else "not stable")


def reproduction_markdown(results: dict) -> str:
    """The runs and the claims of a ``robotmpc.reproduce/1`` record.

    Parameters
    ----------
    results : dict
        ``results.json`` of ``robotmpc reproduce``.

    Returns
    -------
    str
        Two Markdown tables: one row per paper scenario (verdict, J, the
        largest tracking error, saturated and infeasible steps) and one
        per claim (holds, evidence).
    """
    lines = [
        "| scenario | controller | paper fig. | verdict | J | max tracking error [rad] | saturated steps | infeasible steps |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results["runs"]:
        s = r["summary"]
        lines.append(
            f"| {r['scenario']} | {r['controller'].upper()} | {r['figure']} | {_verdict(s)} | {s['J']:.0f} | "
            f"{s['max_tracking_error']:.3f} | {s['saturated_steps']} | {s['infeasible_steps']} |"
        )
    lines += ["", "| claim | holds | evidence |", "|---|---|---|"]
    for c in results["claims"]:
        lines.append(f"| `{c['id']}` | {'yes' if c['holds'] else '**no**'} | {c['evidence']} |")
    return "\n".join(lines)


def mutation_markdown(record: dict) -> str:
    """The score of a ``robotmpc.mutation/1`` record and one row per mutant.

    Parameters
    ----------
    record : dict
        ``results/mutation.json`` of ``make mutate`` (or of
        ``tests/mutants/run.py --only ...``).

    Returns
    -------
    str
    """
    commit = record.get("git_commit") or "unknown"
    dirty = " (with uncommitted changes)" if record.get("git_dirty") else ""
    lines = [
        f"**{record['killed']} of {record['total']} mutants killed** on commit `{commit[:7]}`{dirty}"
        + (f"; survivors: {', '.join(record['survivors'])}." if record["survivors"] else "."),
        "",
        "| mutant | file | what it breaks | killed | first failing test |",
        "|---|---|---|---|---|",
    ]
    for m in record["mutants"]:
        first = m["failing_tests"][0] if m.get("failing_tests") else ("timeout" if m.get("timeout") else "-")
        lines.append(
            f"| `{m['name']}` | `{m['file']}` | {m['why']} | {'yes' if m['killed'] else '**no**'} | `{first}` |"
        )
    return "\n".join(lines)


def _comparisons(directory: Path) -> dict[str, str]:
    """The side-by-side tables a set declares in ``compare.toml``:
    ``[[table]] name, reference, maps = [[label, file], ...]`` (margin maps),
    or ``[[table]] name, claims, studies = [[label, file], ...]`` (studies)."""
    spec = directory / "compare.toml"
    if not spec.is_file():
        return {}
    try:
        tables = tomllib.loads(spec.read_text(encoding="utf-8")).get("table", [])
        out = {}
        for t in tables:
            if "studies" in t:
                studies = [
                    (label, json.loads((directory / f).read_text(encoding="utf-8"))) for label, f in t["studies"]
                ]
                out[t["name"]] = studies_markdown(studies, t.get("claims"))
                continue
            maps = [(label, json.loads((directory / file).read_text(encoding="utf-8"))) for label, file in t["maps"]]
            out[t["name"]] = policy_markdown(maps, float(t.get("reference", 0.389)))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ReportError(f"{spec}: {exc}") from None
    return out


def _targets(directory: Path, records: list[dict]) -> dict[str, str]:
    """The targets table a set declares in ``targets.toml`` (``[[target]]``,
    see `targets_markdown`), from the set's bench ``records``."""
    spec = directory / "targets.toml"
    if not spec.is_file():
        return {}
    try:
        targets = tomllib.loads(spec.read_text(encoding="utf-8"))["target"]
    except (OSError, ValueError, KeyError) as exc:
        raise ReportError(f"{spec}: {exc}") from None
    try:
        return {"targets": targets_markdown(records, targets)}
    except ValueError as exc:
        raise ReportError(f"{spec}: {exc}") from None


def _one(schema: str, record: dict) -> str:
    if schema == REPRODUCE_SCHEMA:
        return reproduction_markdown(record)
    if _is_sweep(record):
        return sweep_markdown(record)
    if schema == ROBUSTNESS_SCHEMA:
        return robustness_markdown(record)
    if schema == MAP_SCHEMA:
        return map_summary(record) + "\n\n" + _demote(map_markdown(record), 2)
    if schema == STUDY_SCHEMA:
        return _demote(study_markdown(record), 2)
    if schema == TABLE_SCHEMA:
        return _demote(table_markdown(record), 2)
    if schema == MUTATION_SCHEMA:
        return mutation_markdown(record)
    if schema == BENCH_TABLE_SCHEMA:
        return bench_table_markdown(record)
    raise KeyError(schema)


def _files(paths: Iterable[str | Path]) -> list[Path]:
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            out += sorted(q for q in p.rglob("*.json") if "samples" not in q.relative_to(p).parts[:-1])
        elif p.is_file():
            out.append(p)
        else:
            raise ReportError(f"{p}: no such file or directory")
    return out


def load(paths: Iterable[str | Path]) -> list[tuple[Path, dict]]:
    """The report records among ``paths`` (files, or directories searched
    recursively), in path order.

    Parameters
    ----------
    paths : iterable of path
        JSON files or directories. A file named explicitly must be a
        report record; in a directory, other JSON (run records, task
        results, ``machine.json``) is skipped.

    Returns
    -------
    list of (Path, dict)

    Raises
    ------
    ReportError
        A missing path, a file that is not JSON, or a named file of an
        unknown schema.
    """
    named = {Path(p) for p in paths if Path(p).is_file()}
    out = []
    for f in _files(paths):
        try:
            record = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ReportError(f"{f}: not a readable JSON record ({exc})") from None
        schema = record.get("schema") if isinstance(record, dict) else None
        if schema in REPORTED or _is_sweep(record):
            out.append((f, record))
        elif f in named:
            raise ReportError(f"{f}: schema {schema!r} is not a report ({', '.join(sorted(REPORTED))})")
    return out


def _is_sweep(record) -> bool:
    return isinstance(record, dict) and "schema" not in record and "windows" in record and "bisection_steps" in record


KNOWN_SCHEMAS = (
    BENCH_TABLE_SCHEMA,
    REPRODUCE_SCHEMA,
    ROBUSTNESS_SCHEMA,
    MAP_SCHEMA,
    STUDY_SCHEMA,
    TABLE_SCHEMA,
    MUTATION_SCHEMA,
)
REPORTED = (*KNOWN_SCHEMAS, BENCH_SCHEMA, STRESS_SCHEMA)


def render(paths: Iterable[str | Path], heading_level: int = 2) -> str:
    """The Markdown report of the records among ``paths``.

    Parameters
    ----------
    paths : iterable of path
        As `load`.
    heading_level : int
        The level of each record's heading (``##`` by default).

    Returns
    -------
    str
        A section per record: its file, the machine it was measured on,
        then its tables. The bench records of one robot share one section
        (medians across them), so do the stress records of a directory.
    """
    records = load(paths)
    h = "#" * heading_level
    sections = []
    benches: dict[tuple[Path, str], list[tuple[Path, dict]]] = {}
    stresses: dict[Path, list[tuple[Path, dict]]] = {}
    for f, r in records:
        schema = r.get("schema")
        if schema == BENCH_SCHEMA:
            benches.setdefault((f.parent, r.get("robot", "paper")), []).append((f, r))
        elif schema == STRESS_SCHEMA:
            stresses.setdefault(f.parent, []).append((f, r))
    done_bench, done_stress = set(), set()
    for f, r in records:
        schema = r.get("schema")
        if schema == BENCH_SCHEMA:
            key = (f.parent, r.get("robot", "paper"))
            if key in done_bench:
                continue
            done_bench.add(key)
            group = benches[key]
            names = ", ".join(g.name for g, _ in group)
            body = bench_tables.markdown([g for _, g in group])
            sections.append(f"{h} Latency: {key[1]} ({names})\n\n{_machine_line(r, f)}\n\n{body}")
        elif schema == STRESS_SCHEMA:
            if f.parent in done_stress:
                continue
            done_stress.add(f.parent)
            group = stresses[f.parent]
            names = ", ".join(g.name for g, _ in group)
            body = stress_markdown([g for _, g in group])
            sections.append(f"{h} Stress ({names})\n\n{_machine_line(r, f)}\n\n{body}")
        else:
            sections.append(f"{h} {f.name}\n\n{_machine_line(r, f)}\n\n{_one(schema, r)}")
    return "\n\n".join(sections) + "\n"


def write_fragments(measured: str | Path, out: str | Path) -> list[Path]:
    """One Markdown file per record under ``measured``, for the docs.

    ``measured/<set>/<name>.json`` becomes ``out/<set>/<name>.md`` (its
    tables, without a heading), and the bench and stress records of a set
    become ``out/<set>/bench-<robot>.md`` and ``out/<set>/stress.md``.

    Parameters
    ----------
    measured : path
        ``docs/measured``.
    out : path
        Where to write (``docs/_generated``); rewritten whole.

    Returns
    -------
    list of Path
        The files written.
    """
    measured, out = Path(measured), Path(out)
    written = []
    groups: dict[Path, list[tuple[Path, dict]]] = {}
    records = load([measured])  # read once: the tables, the comparisons and the targets all come from it
    for f, r in records:
        rel = f.relative_to(measured)
        schema = r.get("schema")
        if schema == BENCH_SCHEMA:
            groups.setdefault(rel.parent / f"bench-{r.get('robot', 'paper')}.md", []).append((f, r))
        elif schema == STRESS_SCHEMA:
            groups.setdefault(rel.parent / "stress.md", []).append((f, r))
        else:
            groups[rel.with_suffix(".md")] = [(f, r)]
    for sub in sorted({f.parent for f, _ in records} | {measured}):
        bench = [r for f, r in records if f.parent == sub and r.get("schema") == BENCH_SCHEMA]
        for name, body in {**_comparisons(sub), **_targets(sub, bench)}.items():
            target = out / sub.relative_to(measured) / f"{name}.md"
            groups[target.relative_to(out)] = [(sub / "compare.toml", {"schema": "table", "body": body})]
    for rel, group in sorted(groups.items()):
        f, r = group[0]
        schema = r.get("schema")
        if schema == "table":
            body = r["body"]
        elif schema == BENCH_SCHEMA:
            body = bench_tables.markdown([g for _, g in group])
        elif schema == STRESS_SCHEMA:
            body = stress_markdown([g for _, g in group])
        else:
            body = _demote(_one(schema, r), 2) if schema in (REPRODUCE_SCHEMA, ROBUSTNESS_SCHEMA) else _one(schema, r)
        text = f"{_machine_line(r, f)}\n\n{body}\n"
        target = out / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if not target.exists() or target.read_text(encoding="utf-8") != text:
            files.write_text(target, text)
        written.append(target)
    return written
