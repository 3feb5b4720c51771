"""Executors: plain-data tasks run on a local process pool or a Dask cluster.

A *task* is a JSON-ready dict with a unique ``"id"`` (a file-name-safe
string); a *task function* (a module-level function, so it pickles by name)
maps it to a JSON-ready result. An executor runs a list of tasks and yields
``(task, result)`` pairs as they finish, in completion order; what the caller
does with them (store each at once, see `robotmpc.runtime.taskstore`) does not depend
on the executor, and neither do the results: a task's result is a function of
the task alone.

- `LocalExecutor`: `concurrent.futures.ProcessPoolExecutor` (spawned
  processes, the default). A worker that dies (killed, out of memory) breaks
  the pool; the tasks it had not finished are resubmitted to a new pool, up to
  ``max_retries`` times each, so a killed worker loses no task.
- `DaskExecutor`: ``dask.distributed`` (an optional dependency, the ``dask``
  extra), on the scheduler at ``scheduler`` or on a `LocalCluster` of
  ``workers`` processes it starts and stops itself. Dask reschedules the tasks
  of a worker it loses.

Worker processes ignore SIGINT: an interrupt stops the submitting process,
which stops handing out tasks; results already stored stay stored.
"""

from __future__ import annotations

import os
import signal
import uuid
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

EXECUTORS = ("local", "dask")
TaskFn = Callable[[dict], dict]


class ExecutorError(RuntimeError):
    """An executor that cannot run (no Dask, an unreachable scheduler), or a
    task that failed or kept killing its worker; the message says which."""


def _worker_init() -> None:
    # The submitting process owns Ctrl-C; a worker finishes its task or is
    # stopped with its pool.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _check_tasks(tasks: Iterable[dict]) -> list[dict]:
    tasks = list(tasks)
    ids = [t.get("id") if isinstance(t, dict) else None for t in tasks]
    if any(not isinstance(i, str) or not i for i in ids):
        raise ExecutorError("every task must be a dict with a non-empty string 'id'")
    if len(set(ids)) != len(ids):
        raise ExecutorError("task ids must be unique")
    return tasks


class Executor:
    """Runs tasks; use as a context manager (``close`` frees its workers).

    Attributes
    ----------
    name : str
        ``"local"`` or ``"dask"``.
    workers : int
        Worker processes (for Dask: the cluster's, when it was started here
        or could be asked).
    """

    name = "?"
    workers = 0

    def run(self, fn: TaskFn, tasks: Iterable[dict]) -> Iterator[tuple[dict, dict]]:
        """Yield ``(task, fn(task))`` for every task, as each finishes.

        Raises
        ------
        ExecutorError
            A task raised (the error names the task) or could not be run.
        """
        raise NotImplementedError

    def describe(self) -> dict:
        """Plain data for a report: which executor, how many workers."""
        return {"executor": self.name, "workers": self.workers}

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class LocalExecutor(Executor):
    """A process pool on this machine.

    Parameters
    ----------
    workers : int, optional
        Processes (default: the machine's CPU count).
    max_retries : int
        How often a task whose worker died is resubmitted before the run
        fails (a task that kills every worker it meets is a bug, not bad luck).
    """

    name = "local"

    def __init__(self, workers: int | None = None, max_retries: int = 3):
        workers = (os.cpu_count() or 1) if workers is None else workers
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ExecutorError(f"workers must be a positive integer, got {workers!r}")
        self.workers = workers
        self.max_retries = max_retries
        self.restarts = 0  # pools rebuilt after a worker died

    def _pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.workers, mp_context=get_context("spawn"), initializer=_worker_init)

    def run(self, fn: TaskFn, tasks: Iterable[dict]) -> Iterator[tuple[dict, dict]]:
        pending = {t["id"]: t for t in _check_tasks(tasks)}
        attempts = dict.fromkeys(pending, 0)
        while pending:
            pool = self._pool()
            broken = False
            try:
                futures = {pool.submit(fn, t): t for t in pending.values()}
                running = set(futures)
                while running:
                    done, running = wait(running, return_when=FIRST_COMPLETED)
                    for fut in done:
                        task = futures[fut]
                        try:
                            result = fut.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        except Exception as exc:
                            raise ExecutorError(f"task {task['id']} failed: {type(exc).__name__}: {exc}") from exc
                        del pending[task["id"]]
                        yield task, result
                    if broken:
                        break
            finally:
                pool.shutdown(wait=not broken, cancel_futures=True)
            if pending:
                self.restarts += 1
                for tid in pending:
                    attempts[tid] += 1
                    if attempts[tid] > self.max_retries:
                        raise ExecutorError(f"task {tid}: its worker died {attempts[tid]} times; giving up")


class DaskExecutor(Executor):
    """``dask.distributed``: a running scheduler, or a local cluster.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``); without it a
        `distributed.LocalCluster` of ``workers`` processes (one thread each)
        is started, and stopped by `close`.
    workers : int
        The local cluster's processes.
    timeout : float
        Seconds to wait for the scheduler before failing.

    Notes
    -----
    A local cluster starts its workers as new processes that import the
    calling script again: a script that makes one must do so under
    ``if __name__ == "__main__":``, or the workers fail to start (Dask
    reports "Nanny failed to start").
    """

    name = "dask"

    def __init__(self, scheduler: str | None = None, workers: int = 2, timeout: float = 10.0):
        try:
            import distributed
        except ImportError:
            raise ExecutorError("the dask executor needs dask.distributed: pip install 'robotmpc[dask]'") from None
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ExecutorError(f"workers must be a positive integer, got {workers!r}")
        self.scheduler = scheduler
        self.cluster = None
        if scheduler is None:
            self.cluster = distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            )
            self.client = distributed.Client(self.cluster)
        else:
            try:
                self.client = distributed.Client(scheduler, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                raise ExecutorError(
                    f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s ({type(exc).__name__}: {exc})"
                ) from None
        self.workers = len(self.client.scheduler_info(n_workers=-1).get("workers", {})) or workers

    def run(self, fn: TaskFn, tasks: Iterable[dict]) -> Iterator[tuple[dict, dict]]:
        import distributed

        tasks = _check_tasks(tasks)
        run = uuid.uuid4().hex[:12]  # keys unique to this run: a rerun on the same scheduler recomputes
        futures = {self.client.submit(fn, t, key=f"robotmpc-{run}-{t['id']}"): t for t in tasks}
        try:
            for fut in distributed.as_completed(list(futures)):
                task = futures[fut]
                try:
                    result = fut.result()
                except distributed.client.FutureCancelledError as exc:
                    raise ExecutorError(f"task {task['id']} was cancelled: {exc}") from exc
                except Exception as exc:
                    raise ExecutorError(f"task {task['id']} failed: {type(exc).__name__}: {exc}") from exc
                yield task, result
        finally:
            self.client.cancel(list(futures))

    def describe(self) -> dict:
        return {
            "executor": self.name,
            "workers": self.workers,
            "scheduler": self.scheduler or "LocalCluster (started here)",
        }

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(name: str = "local", workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The executor ``name`` (one of `EXECUTORS`), as the command line asks."""
    if name == "local":
        if scheduler is not None:
            raise ExecutorError("--scheduler is for --executor dask")
        return LocalExecutor(workers)
    if name == "dask":
        return DaskExecutor(scheduler, workers if workers is not None else 2)
    raise ExecutorError(f"executor must be one of {EXECUTORS}, got {name!r}")
