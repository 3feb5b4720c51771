"""Resuming a study or a map trusts no record it cannot check (robotmpc/runtime/taskstore.py,
robotmpc/experiments/tasks.py ``check_result``; issue 19, item 1).

On a real small study (tests/conftest.py) and a real small map: a record whose
verdict was edited by hand, a record whose result was emptied, one whose
digest was recomputed over an inconsistent result, and a temporary file left
by a killed write. Each resume must give the uninterrupted run's report, run
again exactly the task whose record did not check out, and say so once, on
the ``robotmpc`` logger, naming the file.
"""

from __future__ import annotations

import json
import logging
import shutil

import pytest
from conftest import SMALL_MAP

from robotmpc.experiments.margin_map import margin_map
from robotmpc.experiments.study import run_study
from robotmpc.experiments.study_file import load_study
from robotmpc.experiments.tasks import ResultError, check_result
from robotmpc.runtime.executors import LocalExecutor
from robotmpc.runtime.taskstore import TaskStore, record_digest


def _comparable(report: dict) -> dict:
    return json.loads(json.dumps({k: v for k, v in report.items() if k != "run_info"}))


@pytest.fixture(scope="module")
def studied(small_study_run):
    """The small study on one local worker (tests/conftest.py: run once, shared with tests/test_study.py)."""
    return small_study_run


@pytest.fixture(scope="module")
def mapped(small_map_run):
    """`SMALL_MAP` on one local worker (tests/conftest.py: run once, shared with tests/test_study.py)."""
    return small_map_run


def _valid_record(directory):
    """The first sample record whose LQ margin is positive (its controllers ran)."""
    for path in sorted(directory.glob("sample-*.json")):
        if json.loads(path.read_text())["result"]["runs"]:
            return path
    raise AssertionError("the small study has no valid sample")


def _resume_study(small_file, src, tmp_path, arm, caplog, edit):
    out = tmp_path / "resumed"
    shutil.copytree(src, out)
    (out / "study.json").unlink()
    edited = edit(out / "samples")
    with caplog.at_level(logging.WARNING, logger="robotmpc"), LocalExecutor(1) as ex:
        report = run_study(load_study(small_file), out, ex, arm=arm, resume=True, show_progress=False)
    warnings = [r.getMessage() for r in caplog.records if r.name == "robotmpc" and r.levelno == logging.WARNING]
    return report, edited, warnings


def _flip_lmt(samples):
    path = _valid_record(samples)
    rec = json.loads(path.read_text())
    run = rec["result"]["runs"]["lmt"]
    run["stable"] = not run["stable"]  # flips lm-fails-lmt-holds or lmt-fails-lm-holds, whatever lm did
    run["verdict"] = "stable" if run["stable"] else "diverged"
    path.write_text(json.dumps(rec, indent=1))
    return path


def _empty_result(samples):
    path = _valid_record(samples)
    rec = json.loads(path.read_text())
    rec["result"] = {}
    path.write_text(json.dumps(rec, indent=1))
    return path


def _inconsistent_with_a_fresh_digest(samples):
    path = _valid_record(samples)
    rec = json.loads(path.read_text())
    run = rec["result"]["runs"]["lm"]
    run["verdict"] = "excursion" if run["stable"] else "stable"  # stable now says the opposite
    rec["digest"] = record_digest(rec["task"], rec["result"], rec["code"])
    path.write_text(json.dumps(rec, indent=1))
    return path


@pytest.mark.parametrize(
    "edit,reason",
    [
        (_flip_lmt, "does not match its digest"),
        (_empty_result, "does not match its digest"),
        (_inconsistent_with_a_fresh_digest, "holds a result its task cannot have"),
    ],
    ids=["verdict-edited", "result-emptied", "digest-recomputed-over-a-contradiction"],
)
def test_a_record_that_does_not_check_out_is_run_again_with_one_warning(
    studied, small_file, tmp_path, arm, caplog, edit, reason
):
    src, ref = studied
    report, edited, warnings = _resume_study(small_file, src, tmp_path, arm, caplog, edit)
    assert _comparable(report) == _comparable(ref)
    assert report["run_info"]["samples_run_now"] == 1
    assert len(warnings) == 1 and str(edited) in warnings[0] and reason in warnings[0], warnings
    assert edited.read_text() == (src / "samples" / edited.name).read_text()  # the record is whole again


def test_a_leftover_temporary_file_does_not_stop_a_resume(studied, small_file, tmp_path, arm, caplog):
    src, ref = studied

    def killed_mid_write(samples):
        record = samples / "sample-00002.json"
        tmp = samples / ".sample-00002.json.1a2b3c4d.tmp.json"
        tmp.write_text(record.read_text()[:100])  # what the writer had written when it was killed
        record.unlink()
        return tmp

    report, tmp, warnings = _resume_study(small_file, src, tmp_path, arm, caplog, killed_mid_write)
    assert _comparable(report) == _comparable(ref) and report["run_info"]["samples_run_now"] == 1
    assert warnings == [] and not tmp.exists()
    assert sorted(p.name for p in tmp.parent.iterdir()) == [f"sample-{i:05d}.json" for i in range(6)]


def test_an_edited_margin_on_a_map_is_run_again(mapped, tmp_path, caplog):
    src, ref = mapped
    out = tmp_path / "map"
    shutil.copytree(src, out)
    path = out / "tasks" / "state-lmt-t3.200.json"
    rec = json.loads(path.read_text())
    rec["result"]["margin"] += 0.5
    path.write_text(json.dumps(rec, indent=1))
    with caplog.at_level(logging.WARNING, logger="robotmpc"), LocalExecutor(1) as ex:
        m = margin_map(out, ex, **SMALL_MAP, resume=True, show_progress=False)
    warnings = [r.getMessage() for r in caplog.records if r.name == "robotmpc" and r.levelno == logging.WARNING]
    assert m["channels"] == json.loads(json.dumps(ref["channels"])) and m["run_info"]["tasks_run_now"] == 1
    assert len(warnings) == 1 and str(path) in warnings[0]


def test_the_store_reads_back_what_it_wrote_and_refuses_nothing_else(tmp_path, caplog):
    task = {"id": "t0", "kind": "margin", "margin": {"start": 0.1, "cap": 12.8, "steps": 2}}
    result = {"margin": 0.4, "bracket": [0.4, 0.45], "censored": False, "stable_at_zero": True, "runs": 6}
    TaskStore(tmp_path / "s", check=check_result).put(task, result)
    (tmp_path / "s" / "notes.json").write_text("[]")  # not a record: ignored with a warning, never mixed in
    with caplog.at_level(logging.WARNING, logger="robotmpc"):
        store = TaskStore(tmp_path / "s", resume=True, check=check_result)
        assert store.pending([task]) == [] and store.results([task]) == [result]
    assert len(caplog.records) == 1 and "notes.json" in caplog.records[0].getMessage()


@pytest.mark.parametrize(
    "change",
    [
        {"margin": 0.45},  # not the bracket's stable end
        {"bracket": [0.4, None]},  # censored below the cap
        {"runs": 2},  # fewer runs than the bisection steps need
        {"censored": "no"},
        {"margin": float("inf"), "bracket": [float("inf"), None], "censored": True},
    ],
)
def test_check_result_refuses_a_margin_that_contradicts_itself(change):
    task = {"id": "t0", "kind": "margin", "margin": {"start": 0.1, "cap": 12.8, "steps": 2}}
    result = {"margin": 0.4, "bracket": [0.4, 0.45], "censored": False, "stable_at_zero": True, "runs": 6}
    check_result(task, result)
    with pytest.raises(ResultError):
        check_result(task, {**result, **change})
