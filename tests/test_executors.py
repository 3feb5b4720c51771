"""The executors (robotmpc/runtime/executors.py) and the task store (robotmpc/runtime/taskstore.py).

Real process pools and a real Dask LocalCluster; workers are killed with a
real SIGKILL. The task functions here are trivial on purpose: what is tested
is that every task comes back exactly once with its own result, whatever
happens to the workers.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time

import pytest

from robotmpc.runtime.executors import DaskExecutor, ExecutorError, LocalExecutor, make_executor
from robotmpc.runtime.taskstore import StoreError, TaskStore


def square_slowly(task: dict) -> dict:
    time.sleep(task.get("sleep", 0.0))
    return {"square": task["x"] ** 2, "pid": os.getpid()}


def fail_on_three(task: dict) -> dict:
    if task["x"] == 3:
        raise ArithmeticError("three is not allowed")
    return {"x": task["x"]}


def _tasks(n, sleep=0.0):
    return [{"id": f"t{i:03d}", "x": i, "sleep": sleep} for i in range(n)]


def test_the_local_pool_returns_every_task_once_with_its_own_result():
    with LocalExecutor(2) as ex:
        got = list(ex.run(square_slowly, _tasks(12)))
    assert sorted(t["id"] for t, _ in got) == [f"t{i:03d}" for i in range(12)]
    assert all(r["square"] == t["x"] ** 2 for t, r in got)
    assert len({r["pid"] for _, r in got}) <= 2


def test_a_killed_local_worker_loses_no_task():
    tasks = _tasks(10, sleep=0.3)
    seen = []
    with LocalExecutor(2) as ex:
        for i, (task, result) in enumerate(ex.run(square_slowly, tasks)):
            seen.append(task["id"])
            assert result["square"] == task["x"] ** 2
            if i == 0:
                victim = next(p for p in multiprocessing.active_children() if p.pid == result["pid"])
                os.kill(victim.pid, signal.SIGKILL)
        assert ex.restarts >= 1  # the pool broke and was rebuilt
    assert sorted(seen) == sorted(t["id"] for t in tasks)  # every task exactly once


def test_a_failing_task_is_named():
    with LocalExecutor(1) as ex, pytest.raises(ExecutorError, match="task t003 failed: ArithmeticError: three"):
        list(ex.run(fail_on_three, _tasks(5)))


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_bad_worker_counts_are_refused(bad):
    with pytest.raises(ExecutorError, match="workers must be a positive integer"):
        LocalExecutor(bad)


def test_tasks_need_unique_string_ids():
    with LocalExecutor(1) as ex:
        with pytest.raises(ExecutorError, match="unique"):
            list(ex.run(square_slowly, [{"id": "a", "x": 1}, {"id": "a", "x": 2}]))
        with pytest.raises(ExecutorError, match="string 'id'"):
            list(ex.run(square_slowly, [{"x": 1}]))


def test_the_executor_names_are_checked():
    with pytest.raises(ExecutorError, match="executor must be one of"):
        make_executor("threads")
    with pytest.raises(ExecutorError, match="--scheduler is for --executor dask"):
        make_executor("local", 2, "tcp://127.0.0.1:8786")


def test_an_unreachable_scheduler_fails_fast_and_clearly():
    t0 = time.perf_counter()
    with pytest.raises(ExecutorError, match=r"cannot reach the Dask scheduler at tcp://127\.0\.0\.1:9"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=2.0)
    assert time.perf_counter() - t0 < 20.0


def test_a_dask_local_cluster_survives_a_killed_worker():
    tasks = _tasks(16, sleep=0.3)
    seen = []
    with DaskExecutor(workers=2) as ex:
        assert ex.workers == 2
        for i, (task, result) in enumerate(ex.run(square_slowly, tasks)):
            seen.append(task["id"])
            assert result["square"] == task["x"] ** 2
            if i == 1:
                victim = next(iter(ex.client.run(os.getpid).values()))
                os.kill(victim, signal.SIGKILL)
    assert sorted(seen) == sorted(t["id"] for t in tasks)
    with pytest.raises(ProcessLookupError):
        os.kill(victim, 0)  # the worker really died (its nanny started another)


# ------------------------------------------------------------------ the store
def test_the_store_records_and_resumes_only_the_same_tasks(tmp_path):
    tasks = _tasks(3)
    store = TaskStore(tmp_path / "s")
    store.put(tasks[0], {"square": 0})
    with pytest.raises(StoreError, match="pass --resume"):
        TaskStore(tmp_path / "s")
    again = TaskStore(tmp_path / "s", resume=True)
    assert [t["id"] for t in again.pending(tasks)] == ["t001", "t002"]
    changed = [dict(tasks[0], x=99)] + tasks[1:]
    with pytest.raises(StoreError, match="recorded for a different task"):
        again.pending(changed)
    with pytest.raises(StoreError, match="not a task of this run"):
        again.pending(tasks[1:])
    with pytest.raises(StoreError, match="no record yet"):
        again.results(tasks)


def test_a_truncated_record_is_run_again_with_a_warning(tmp_path, caplog):
    import logging

    d = tmp_path / "s"
    d.mkdir()
    (d / "t000.json").write_text('{"task": {"id": "t000"}, "res')
    with caplog.at_level(logging.WARNING, logger="robotmpc"):
        store = TaskStore(d, resume=True)
    assert [t["id"] for t in store.pending(_tasks(2))] == ["t000", "t001"]
    assert len(caplog.records) == 1 and "t000.json is not a task record" in caplog.records[0].getMessage()


def test_records_of_other_code_are_not_resumed(tmp_path, monkeypatch):
    import json

    import robotmpc.runtime.taskstore as taskstore

    tasks = _tasks(2)
    with monkeypatch.context() as m:
        m.setattr(taskstore, "code_fingerprint", lambda: "0" * 16)  # as if an older robotmpc had computed it
        TaskStore(tmp_path / "s").put(tasks[0], {"square": 0})
    rec = json.loads((tmp_path / "s" / "t000.json").read_text())
    assert rec["code"] == "0" * 16 and len(taskstore.code_fingerprint()) == 16
    with pytest.raises(StoreError, match="computed by another version of robotmpc"):
        TaskStore(tmp_path / "s", resume=True).pending(tasks)
