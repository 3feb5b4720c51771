"""The Monte-Carlo study run (robotmpc/experiments/study.py, robotmpc/experiments/tasks.py); study files
and sampling are tests/test_study_file.py.

Oracles: scipy's Wilson interval, hand-counted claims on hand-built
results, and the study itself run
on other executors (local with 1 and 2 workers, Dask on a LocalCluster),
interrupted with a real SIGINT and resumed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest
from scipy.stats import binomtest

from robotmpc.experiments.study import claim_table, run_study, summarise, wilson
from robotmpc.experiments.study_file import DEFAULT_STUDY, load_study
from robotmpc.runtime.executors import DaskExecutor, LocalExecutor
from robotmpc.runtime.taskstore import StoreError


def _comparable(report: dict) -> dict:
    return {k: v for k, v in report.items() if k != "run_info"}


@pytest.fixture(scope="module")
def serial(small_study_run):
    """The small study on one local worker (tests/conftest.py: run once, shared with tests/test_resume.py)."""
    return small_study_run


# ------------------------------------------------------------------ statistics
@pytest.mark.parametrize("k,n", [(0, 10), (3, 10), (10, 10), (1, 1), (37, 300)])
def test_the_wilson_interval_is_scipys(k, n):
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert wilson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def _sample(lq, lm, lmt, j_lm=100.0, j_lmt=99.0, onset=0.5):
    run = lambda s, j: {"stable": s, "J": j, "verdict": "stable" if s else "excursion"}  # noqa: E731
    return {
        "free": {"onset": onset, "channel": "state"},
        "result": {"runs": {"lq": run(lq, 1.0), "lm": run(lm, j_lm), "lmt": run(lmt, j_lmt)}, "lq_margin": {"runs": 1}},
    }


def test_the_claims_count_what_they_say():
    samples = [
        _sample(False, False, True),
        _sample(False, True, False),
        _sample(True, True, True, 100, 101),
        _sample(False, True, True, 100, 90),
        _sample(False, False, False),
        _sample(True, False, True),  # the headline case once more: the claim and its reverse differ
    ]
    claims = claim_table(("lq", "lm", "lmt"))
    from robotmpc.experiments.study import _fractions

    f = _fractions(samples, claims)
    assert (f["lm-fails-lmt-holds"]["k"], f["lm-fails-lmt-holds"]["n"]) == (2, 6)
    assert (f["lmt-fails-lm-holds"]["k"], f["lmt-fails-lm-holds"]["n"]) == (1, 6)
    assert (f["lq-fails-lmt-holds"]["k"], f["lq-fails-lm-holds"]["k"]) == (2, 2)
    assert (f["lmt-fails-lq-holds"]["k"], f["lm-fails-lq-holds"]["k"]) == (0, 1)  # the reverses
    assert (f["lmt-cheaper-than-lm"]["k"], f["lmt-cheaper-than-lm"]["n"]) == (1, 2)  # among the both-stable two
    assert f["lm-fails-lmt-holds"]["holds"] == pytest.approx(2 / 6)


# ------------------------------------------------------------------ runs
def test_the_report_names_its_study_file_the_same_everywhere(serial, small_file):
    import hashlib

    from robotmpc.experiments.study import _file_label

    _, r = serial
    assert r["file"] == str(small_file) and r["file_sha256"] == hashlib.sha256(small_file.read_bytes()).hexdigest()
    assert _file_label(str(DEFAULT_STUDY)) == "free-choices.toml (bundled)"  # not this checkout's path


def test_the_study_report_has_the_schema_and_one_record_per_sample(serial):
    out, r = serial
    assert r["schema"] == "robotmpc.study/1" and r["samples"] == 6 and r["seed"] == 11
    for cid in ("lm-fails-lmt-holds", "lmt-fails-lm-holds", "lmt-cheaper-than-lm", "lq-fails-lmt-holds"):
        c = r["claims"][cid]
        assert set(c) >= {"holds", "n", "ci_low", "ci_high"} and 0 <= c["ci_low"] <= c["ci_high"] <= 1
    records = sorted((out / "samples").glob("*.json"))
    assert [p.name for p in records] == [f"sample-{i:05d}.json" for i in range(6)]
    assert json.loads((out / "study.json").read_text()) == json.loads(json.dumps(r))
    # Recount one claim from the per-sample records (the files, not the code's lists).
    runs = [json.loads(p.read_text())["result"]["runs"] for p in records]
    valid = [x for x in runs if x]
    k = sum(1 for x in valid if x["lq"]["stable"] is False and x["lmt"]["stable"])
    assert r["claims"]["lq-fails-lmt-holds"]["k"] == k and r["claims"]["lq-fails-lmt-holds"]["n"] == len(valid)
    recs = [json.loads(p.read_text()) for p in records]
    early = [x for x in recs if x["result"]["runs"] and x["task"]["free"]["onset"] < r["early_onset_fraction"]]
    assert r["claims"]["lm-fails-lmt-holds-early"]["n"] == len(early) < len(valid)
    assert r["claims"]["lm-fails-lmt-holds-early"]["k"] == sum(
        1 for x in early if not x["result"]["runs"]["lm"]["stable"] and x["result"]["runs"]["lmt"]["stable"]
    )
    assert "| `lm-fails-lmt-holds` |" in (out / "study.md").read_text()


def test_each_sample_ran_at_its_factor_of_the_lq_margin(serial):
    out, _ = serial
    for p in sorted((out / "samples").glob("*.json")):
        rec = json.loads(p.read_text())
        m = rec["result"]["lq_margin"]
        if rec["result"]["runs"]:
            assert rec["result"]["amplitude"] == pytest.approx(rec["task"]["amplitude_factor"] * m["margin"])
            assert m["bracket"][0] <= m["margin"]


def test_the_same_study_on_two_local_workers_and_on_dask_is_identical(serial, small_file, tmp_path, arm):
    _, ref = serial
    st = load_study(small_file)
    with LocalExecutor(2) as ex:
        two = run_study(st, tmp_path / "two", ex, arm=arm, show_progress=False)
    with DaskExecutor(workers=2) as ex:
        dask = run_study(st, tmp_path / "dask", ex, arm=arm, show_progress=False)
    assert _comparable(two) == _comparable(ref)
    assert _comparable(dask) == _comparable(ref)
    assert dask["run_info"]["executor"] == "dask" and two["run_info"]["workers"] == 2
    for p in sorted((tmp_path / "dask" / "samples").glob("*.json")):
        assert p.read_text() == (tmp_path / "two" / "samples" / p.name).read_text()


def test_a_study_on_dask_survives_a_killed_worker(serial, small_file, tmp_path, arm):
    _, ref = serial
    st = load_study(small_file)
    with DaskExecutor(workers=2) as ex:
        import robotmpc.experiments.study as study_mod

        original = ex.run

        def run_and_kill(fn, tasks):
            for i, item in enumerate(original(fn, tasks)):
                if i == 0:
                    os.kill(next(iter(ex.client.run(os.getpid).values())), signal.SIGKILL)
                yield item

        ex.run = run_and_kill
        r = study_mod.run_study(st, tmp_path / "k", ex, arm=arm, show_progress=False)
    assert _comparable(r) == _comparable(ref)
    assert len(list((tmp_path / "k" / "samples").glob("*.json"))) == 6


# The study command, stopped after its second record: the wrapper blocks the
# submitting process right after that record is written and says so on stdout,
# so the interrupt lands at a known point however slow the machine is.
_STOP_AFTER_TWO = """
import signal, sys
from robotmpc import cli
from robotmpc.runtime import taskstore
signal.signal(signal.SIGINT, signal.default_int_handler)  # even if the test runner ignores SIGINT
put = taskstore.TaskStore.put
def put_then_wait(self, task, result):
    path = put(self, task, result)
    if len(self) == 2:
        print("two records", flush=True)
        signal.pause()  # until the test's SIGINT (KeyboardInterrupt here, as for a user's Ctrl-C)
    return path
taskstore.TaskStore.put = put_then_wait
sys.exit(cli.main(sys.argv[1:]))
"""


def test_an_interrupted_study_resumes_to_the_uninterrupted_result(serial, small_file, tmp_path):
    _, ref = serial
    out = tmp_path / "int"
    args = ["study", str(small_file), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(
        [sys.executable, "-c", _STOP_AFTER_TWO, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    line = proc.stdout.readline()  # the event: the second record is on disk (or the process ended)
    assert line == "two records\n", (line, proc.stderr.read() if proc.poll() is not None else "")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate()
    assert proc.returncode == 130 and "kept in" in err and "--resume" in err, err
    assert len(list((out / "samples").glob("sample-*.json"))) == 2 and not (out / "study.json").exists()
    cmd = [sys.executable, "-m", "robotmpc.cli", *args]
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 2 and "--resume" in again.stderr  # not overwritten silently
    resumed = subprocess.run(cmd + ["--resume"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    r = json.loads((out / "study.json").read_text())
    assert r["run_info"]["samples_run_now"] == 4
    assert _comparable(r) == _comparable(json.loads(json.dumps(ref)))


def test_resuming_with_another_seed_is_refused(serial, small_file, tmp_path, arm):
    out, _ = serial
    import shutil

    shutil.copytree(out, tmp_path / "copy")
    with LocalExecutor(1) as ex, pytest.raises(StoreError, match="recorded for a different task"):
        run_study(
            load_study(small_file).with_counts(seed=12),
            tmp_path / "copy",
            ex,
            arm=arm,
            resume=True,
            show_progress=False,
        )


def test_summarise_does_not_depend_on_the_order_of_finishing(serial, small_file, arm):
    out, ref = serial
    recs = [json.loads(p.read_text()) for p in sorted((out / "samples").glob("*.json"))]
    st = load_study(small_file)
    again = summarise(st, [r["task"] for r in recs], [r["result"] for r in recs])
    assert json.loads(json.dumps(again)) == json.loads(json.dumps(_comparable(ref)))


def test_reproduce_cites_the_map_and_the_study_when_they_are_there(serial, small_map_run, tmp_path):
    import shutil

    from robotmpc.experiments.beyond import beyond, beyond_markdown

    out, ref = serial
    assert beyond(tmp_path) == {}
    assert "No study here" in "\n".join(beyond_markdown({}))
    shutil.copytree(out, tmp_path / "study")
    # The map of onsets [3.2], LM and LMT, the state channel and two bisection
    # steps on one local worker (tests/conftest.py: run once, shared with tests/test_resume.py).
    map_out, m = small_map_run
    shutil.copytree(map_out, tmp_path / "map")
    b = beyond(tmp_path)
    assert b["study"]["claims"]["lm-fails-lmt-holds"] == json.loads(json.dumps(ref["claims"]["lm-fails-lmt-holds"]))
    d = m["channels"]["state"]["lmt_minus_lm"][0]
    assert b["map"]["channels"]["state"]["lmt_vs_lm"]["above"] == int(d > 0)
    assert (
        b["map"]["channels"]["state"]["at_paper_windows"]["late"]["lmt"] == m["channels"]["state"]["margins"]["lmt"][0]
    )
    proc = subprocess.run(
        [sys.executable, "-m", "robotmpc.cli", "reproduce", "--no-sweep", "--no-robustness", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    md = (tmp_path / "results.md").read_text()
    c = ref["claims"]["lm-fails-lmt-holds"]
    assert "## Beyond one configuration" in md and "**Study** `small`" in md
    assert f"`lm-fails-lmt-holds`: {100 * c['holds']:.1f}% [{100 * c['ci_low']:.1f}, {100 * c['ci_high']:.1f}]" in md
    (tmp_path / "study" / "study.json").write_text('{"schema": "robotmpc.study/0"}')
    assert "expected 'robotmpc.study/1'" in beyond(tmp_path)["study"]["error"]


def test_a_study_can_sample_the_plant_mismatch(tmp_path, arm, small_study):
    pytest.importorskip("mujoco")
    text = small_study.replace("samples = 6", "samples = 2")
    text = text.replace("bisection_steps = 3", "bisection_steps = 1")
    text += '\n[plant]\nengine = "mujoco"\npayload_kg = {uniform = [0.05, 0.3]}\n'
    p = tmp_path / "plant.toml"
    p.write_text(text)
    st = load_study(p)
    with LocalExecutor(1) as ex:
        r = run_study(st, tmp_path / "out", ex, arm=arm, show_progress=False)
    recs = [json.loads(f.read_text()) for f in sorted((tmp_path / "out" / "samples").glob("*.json"))]
    payloads = [rec["task"]["scenario"]["plant"]["payload_kg"] for rec in recs]
    assert all(0.05 <= m <= 0.3 for m in payloads) and payloads[0] != payloads[1]
    assert all(rec["task"]["scenario"]["plant"]["engine"] == "mujoco" for rec in recs)
    assert "plant.payload_kg" in r["dependence"] and r["valid_samples"] + r["void_samples"] == 2
