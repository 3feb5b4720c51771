"""robotmpc report: the docs' tables from JSON records, checked on hand-built records whose
tables are worked out here by hand."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from robotmpc import cli
from robotmpc.experiments.map_tables import policy_markdown
from robotmpc.report import ReportError, load, render, write_fragments

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _bench(p50: float, misses: int, robot: str = "paper", cpu: str = "Test CPU") -> dict:
    phases = {p: {"p50": 1.0, "p99": 2.0} for p in ("model", "gains", "cost_matrix", "constraints", "qp")}
    return {
        "schema": "robotmpc.bench/1",
        "machine": {"cpu": cpu, "cores": 3, "python": "3.11.0"},
        "robot": robot,
        "cycles": {"lmt": 100},
        "controllers": {
            "lmt": {
                "total_us": {"p50": p50, "p99": 2 * p50, "p999": 3 * p50, "max": 4 * p50},
                "misses_1ms": misses,
                "J": 123.4,
                "phases_us": phases,
                "gains_paths": {"warm": 90, "cold": 10},
                "newton_steps": {"1": 60, "2": 30},
            }
        },
        "ratios": {"lmt_speedup_over_mpc_p50": p50 / 10},
    }


def _write(path: Path, record) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record), encoding="utf-8")
    return path


def test_bench_records_of_one_robot_make_one_table_of_medians(tmp_path):
    for i, (p50, misses) in enumerate([(10.0, 0), (30.0, 2), (20.0, 1)]):
        _write(tmp_path / f"paper-{i}.json", _bench(p50, misses))
    text = render([tmp_path])
    assert text.count("## Latency: paper") == 1
    # medians of (10, 30, 20) = 20 for p50; p99 = 2 p50 -> 40; p99.9 -> 60; max -> 80; misses per run in file order
    assert "| lmt | 100 | 20.0 | 40.0 | 60.0 | 80.0 | 0, 2, 1 | 123 |" in text
    assert "| lmt | 270 / 30 | 1: 180, 2: 90 |" in text  # summed over the three runs
    assert "| lmt_speedup_over_mpc_p50 | 2.00 | 1.00, 3.00, 2.00 |" in text
    assert "Machine: Test CPU, 3 cores, Python 3.11.0." in text


def test_bench_records_of_two_robots_are_two_tables(tmp_path):
    _write(tmp_path / "a.json", _bench(10.0, 0, robot="paper"))
    _write(tmp_path / "b.json", _bench(50.0, 0, robot="ur5"))
    text = render([tmp_path])
    assert "## Latency: paper (a.json)" in text and "## Latency: ur5 (b.json)" in text
    assert "| lmt | 100 | 50.0 | 100.0 |" in text


def _reproduce_record() -> dict:
    run = {
        "scenario": "lq-late",
        "controller": "lq",
        "figure": "3",
        "summary": {
            "verdict": "excursion",
            "stable": False,
            "J": 103899.6,
            "max_tracking_error": 2.0333,
            "saturated_steps": 71,
            "infeasible_steps": 0,
        },
    }
    claim = {"id": "lq-unstable-late", "holds": True, "evidence": "the error reaches 2.03 rad"}
    return {"schema": "robotmpc.reproduce/1", "runs": [run], "claims": [claim, {**claim, "id": "x", "holds": False}]}


def test_a_reproduction_gives_its_runs_and_claims(tmp_path):
    f = _write(tmp_path / "results.json", _reproduce_record())
    text = render([f])
    assert "| lq-late | LQ | 3 | excursion | 103900 | 2.033 | 71 | 0 |" in text
    assert "| `lq-unstable-late` | yes | the error reaches 2.03 rad |" in text
    assert "| `x` | **no** |" in text
    assert "Machine: not recorded." in text


def test_the_machine_comes_from_machine_json_beside_a_record_that_lacks_it(tmp_path):
    _write(tmp_path / "results.json", _reproduce_record())
    _write(tmp_path / "machine.json", {"schema": "robotmpc.machine/1", "cpu": "Some EPYC", "cores": 2})
    text = render([tmp_path])
    assert "Machine: Some EPYC, 2 cores." in text
    assert "machine.json" not in text.split("Machine")[0]  # not reported as a record of its own


def test_a_directory_skips_run_records_and_task_results_but_a_named_file_must_be_a_report(tmp_path):
    _write(tmp_path / "results.json", _reproduce_record())
    run = _write(tmp_path / "runs" / "lq-late.json", {"schema": "robotmpc.run/1"})
    _write(tmp_path / "tasks" / "t1.json", {"digest": "x", "result": {}})
    assert [f.name for f, _ in load([tmp_path])] == ["results.json"]
    with pytest.raises(ReportError, match="lq-late.json.*robotmpc.run/1.*is not a report"):
        load([run])
    bad = tmp_path / "broken.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(ReportError, match="broken.json: not a readable JSON record"):
        load([tmp_path])
    with pytest.raises(ReportError, match="no such file"):
        load([tmp_path / "absent"])


def _map(lq, lmt, width=0.01) -> dict:
    return {
        "schema": "robotmpc.map/1",
        "base_scenario": "lmt-late",
        "window": 0.2,
        "controllers": ["lq", "lmt"],
        "paper_windows": {},
        "bisection": {"steps": 3},
        "run_info": {"tasks": 6},
        "onsets": [1.0, 2.0, 3.0],
        "channels": {
            "state": {
                "units": "rad/s per period",
                "margins": {"lq": lq, "lmt": lmt},
                "censored": {"lq": [False] * 3, "lmt": [False] * 3},
                "brackets": {"lq": [[m, m + width] for m in lq], "lmt": [[m, m + width] for m in lmt]},
            }
        },
    }


def test_policy_table_counts_the_onsets_below_lq_beyond_the_brackets():
    # 0.9 is below 1.0 by more than the 0.01 bracket; 0.995 is within it; 1.2 is above
    text = policy_markdown([("p", _map([1.0, 1.0, 1.0], [0.9, 0.995, 1.2]))], reference=1.0)
    row = next(line for line in text.splitlines() if line.startswith("| p |"))
    assert "| p | state | LMT | 0.9950 [0.9000, 1.2000] | 1.0000 | 1 of 3: 1 s (-0.100) | -0.5% |" == row
    with pytest.raises(ValueError, match="no LQ margins"):
        policy_markdown([("q", {"onsets": [1.0], "channels": {"state": {"margins": {"lm": [1.0]}, "brackets": {}}}})])


def test_stress_and_mutation_records(tmp_path):
    cyc = {"calls": 10, "p50": 1.5, "p99": 9.0, "max": 12.0}
    stress = {
        "schema": "robotmpc.stress/1",
        "seed": 4,
        "cycles": 1000,
        "runs": 9,
        "faults": {"nan": {"injected": 3, "handled": 3}, "spike": {"injected": 2, "handled": 1}},
        "non_finite_commands": 0,
        "exceptions_escaped": 1,
        "poisoned_controllers": 0,
        "lost_records": 0,
        "infeasible_claimed_feasible": 0,
        "deadline_fallbacks_by_policy": {"soft": 5},
        "cycle_us": {"saturate": cyc, "soft": {**cyc, "calls": 20}},
        "stopped_runs": 2,
    }
    _write(tmp_path / "stress-4.json", stress)
    mutation = {
        "schema": "robotmpc.mutation/1",
        "killed": 1,
        "total": 2,
        "survivors": ["b"],
        "git_commit": "0123456789abcdef",
        "mutants": [
            {"name": "a", "file": "x.py", "why": "breaks x", "killed": True, "failing_tests": ["t::one", "t::two"]},
            {"name": "b", "file": "y.c", "why": "breaks y", "killed": False, "failing_tests": []},
        ],
    }
    _write(tmp_path / "mutation.json", mutation)
    text = render([tmp_path])
    assert "| 4 | 1000 (9) | nan 3, spike 2 (handled 1) | 0, 1, 0, 0, 0 | 0 / 5 of 10 / 20 | 2 |" in text
    assert "**1 of 2 mutants killed** on commit `0123456`; survivors: b." in text
    assert "| `a` | `x.py` | breaks x | yes | `t::one` |" in text
    assert "| `b` | `y.c` | breaks y | **no** | `-` |" in text


def test_fragments_for_the_docs(tmp_path):
    measured = tmp_path / "measured"
    for i in range(2):
        _write(measured / "set" / f"paper-{i}.json", _bench(10.0 * (i + 1), 0))
    _write(measured / "set" / "results.json", _reproduce_record())
    _write(measured / "set" / "a.json", _map([1.0, 1.0, 1.0], [1.1, 1.1, 1.1]))
    (measured / "set" / "compare.toml").write_text(
        '[[table]]\nname = "side"\nreference = 1.1\nmaps = [["only", "a.json"]]\n', encoding="utf-8"
    )
    out = tmp_path / "gen"
    written = write_fragments(measured, out)
    assert sorted(p.relative_to(out).as_posix() for p in written) == [
        "set/a.md",
        "set/bench-paper.md",
        "set/results.md",
        "set/side.md",
    ]
    assert "| lmt | 100 | 15.0 |" in (out / "set" / "bench-paper.md").read_text()
    assert (
        "| only | state | LMT | 1.1000 [1.1000, 1.1000] | 1.0000 | 0 of 3 | +0.0% |"
        in (out / "set" / "side.md").read_text()
    )
    (measured / "set" / "compare.toml").write_text('[[table]]\nname = "side"\nmaps = [["x", "none.json"]]\n')
    with pytest.raises(ReportError, match="compare.toml"):
        write_fragments(measured, out)


def test_every_table_the_docs_include_is_made_from_a_record(tmp_path):
    made = {p.relative_to(tmp_path).as_posix() for p in write_fragments(DOCS / "measured", tmp_path)}
    included = set()
    for page in DOCS.rglob("*.md"):
        included |= set(re.findall(r"\{include\} _generated/(\S+)", page.read_text(encoding="utf-8")))
    assert included, "the measured pages include generated tables"
    assert included <= made, included - made
    for set_dir in (DOCS / "measured").iterdir():
        if set_dir.is_dir():
            assert (set_dir / "machine.json").is_file() or all(
                "machine" in json.loads(f.read_text()) for f in set_dir.glob("*.json")
            ), f"{set_dir.name} does not say what machine it was measured on"


def test_the_command_line(tmp_path, capsys):
    _write(tmp_path / "results.json", _reproduce_record())
    assert cli.main(["report", str(tmp_path)]) == 0
    assert "| lq-late | LQ |" in capsys.readouterr().out
    out = tmp_path / "report.md"
    assert cli.main(["report", str(tmp_path / "results.json"), "--out", str(out)]) == 0
    assert "| lq-late | LQ |" in out.read_text()
    assert cli.main(["report", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robotmpc report: error:") and err.count("\n") == 1


def test_map_summary_medians_and_lmt_against_lm():
    from robotmpc.experiments.map_tables import map_summary

    m = _map([1.0, 2.0, 3.0], [1.1, 0.95, 1.0])
    m["controllers"] = ["lq", "lm", "lmt"]
    e = m["channels"]["state"]
    e["margins"]["lm"] = [1.0, 1.0, 1.0]
    e["brackets"]["lm"] = [[1.0, 1.01]] * 3
    row = map_summary(m).splitlines()[2]
    # LQ (1, 2, 3): median 2; LM all 1; LMT (1.1, 0.95, 1.0): median 1.0. LMT - LM = (+0.1, -0.05, 0):
    # above the 0.01 resolution once, below once, within once; mean +0.05 / 3.
    assert row == (
        "| state [rad/s per period] | 2.0000 [1.0000, 3.0000] | 1.0000 [1.0000, 1.0000] | "
        "1.0000 [0.9500, 1.1000] | above at 1, below at 1, within 0.0100 at 1; mean +0.0167, range -0.050..+0.100 |"
    )


def test_targets_hold_or_miss_on_the_median_of_the_runs(tmp_path):
    from robotmpc.bench.tables import targets_markdown

    records = [_bench(p50, 0) for p50 in (10.0, 30.0, 20.0)] + [_bench(500.0, 0, robot="ur5")]
    targets = [
        {
            "what": "p50 <= 20",
            "robot": "paper",
            "value": "controllers.lmt.total_us.p50",
            "op": "<=",
            "bound": 20.0,
            "unit": "us",
        },
        {
            "what": "p50 <= 19",
            "robot": "paper",
            "value": "controllers.lmt.total_us.p50",
            "op": "<=",
            "bound": 19.0,
            "unit": "us",
        },
        {
            "what": "ratio >= 2",
            "robot": "paper",
            "value": "ratios.lmt_speedup_over_mpc_p50",
            "op": ">=",
            "bound": 2.0,
            "unit": "x",
        },
        {
            "what": "ur5 p50 <= 400",
            "robot": "ur5",
            "value": "controllers.lmt.total_us.p50",
            "op": "<=",
            "bound": 400.0,
            "unit": "us",
        },
    ]
    rows = targets_markdown(records, targets).splitlines()[2:]
    # the paper runs' p50s (10, 30, 20): median 20, so <= 20 holds and <= 19 does not; ratio p50 / 10
    assert rows[0] == "| p50 <= 20 | 20.0 us | 10.0 us, 30.0 us, 20.0 us | holds |"
    assert rows[1].endswith("| missed |")
    assert rows[2] == "| ratio >= 2 | 2.00x | 1.00x, 3.00x, 2.00x | holds |"
    assert rows[3] == "| ur5 p50 <= 400 | 500.0 us | 500.0 us | missed |"
    with pytest.raises(ValueError, match="no bench record of robot 'panda'"):
        targets_markdown(records, [{**targets[0], "robot": "panda"}])
    with pytest.raises(ValueError, match="is not in the records"):
        targets_markdown(records, [{**targets[0], "value": "controllers.lmt.nothing"}])


def test_studies_side_by_side():
    from robotmpc.experiments.study import studies_markdown

    def study(holds, n):
        return {"claims": {"a": {"text": "A fails", "holds": holds, "ci_low": holds / 2, "ci_high": 0.5, "n": n}}}

    text = studies_markdown([("one", study(0.25, 8)), ("two", study(0.0, 300))])
    assert text.splitlines()[2] == "| `a`: A fails | 25.0% [12.5, 50.0] (n = 8) | 0.0% [0.0, 50.0] (n = 300) |"
    with pytest.raises(ValueError, match="'b' is not in the studies"):
        studies_markdown([("one", study(0.25, 8))], ["b"])


def test_a_benchmark_table_record_and_its_rerun_command(tmp_path):
    from robotmpc.bench.tables import rerun_command, table_record, write_table

    assert rerun_command("benchmarks/x.py", ["--a", "1", "--json", "out.json", "--json=b", "--b"]) == (
        "python benchmarks/x.py --a 1 --b"
    )
    rec = table_record("python benchmarks/x.py", ["k", "|v|"], [["one", 1.5], ["two", "2 / 3"]], ["a note"])
    write_table(tmp_path / "t.json", rec)
    text = render([tmp_path / "t.json"])
    assert "`python benchmarks/x.py`:" in text and "| one | 1.5 |" in text and "| two | 2 / 3 |" in text
    assert "| k | \\|v\\| |" in text  # a bar inside a cell does not split it
    assert text.rstrip().endswith("a note") and "Machine: " in text and "not recorded" not in text
    with pytest.raises(ValueError, match="rows of 1 cells under 2 columns"):
        table_record("c", ["k", "v"], [["only"]])
