"""Task results on disk, one file each, as they finish: what makes a long run resumable.

A `TaskStore` keeps ``DIR/<id>.json`` holding ``{"task": ..., "result": ...,
"code": ..., "digest": ...}`` for each finished task, written atomically
(`robotmpc.runtime.files`), so a run killed at any moment leaves only complete
records (and, at worst, a leftover temporary ``.<id>.json.*.tmp.json`` of the
atomic writer, which is ignored and, on resume, removed).

Opening a store that already holds records needs ``resume=True``. A record
is data from disk, so each is checked before it is reused:

- it must be a record: JSON, exactly the keys above with their types, its
  task's id the file's name, and ``digest`` (sha256 of the canonical JSON of
  task, result and code) matching its content, so a record edited by hand
  (a verdict changed, a result emptied) or damaged is detected;
- its result must pass the run's own structural check (``check``, e.g.
  `robotmpc.experiments.tasks.check_result`: the keys, types and internal consistency of
  a margin or a sample).

A record that fails either is not trusted: its task is computed again (one
warning on the ``robotmpc`` logger names the file and the reason) and the
new record replaces it. A record that checks out is reused only if its task
equals the one asked for now (same plain data) and it was computed by the
same code (``code``: a hash of the package's source and data files,
`code_fingerprint`), so a changed study file, seed or robotmpc is refused
(`StoreError`) rather than mixed in.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

from . import files

_PACKAGE = Path(__file__).resolve().parents[1]  # the whole package, not runtime/ alone
_log = logging.getLogger("robotmpc")
RECORD_KEYS = ("code", "digest", "result", "task")
# The atomic writer's temporaries of records (robotmpc.runtime.files.atomic_path):
# ".<name>.<random>.tmp<suffix>" with name "<id>.json" and suffix ".json".
TEMPORARY_GLOB = ".*.json.*.tmp.json"
# What a result depends on besides its task: the sources, and the data the package
# reads (bundled scenarios and studies, the bundled robots' URDFs).
FINGERPRINTED = ("**/*.py", "**/*.c", "**/*.h", "**/*.toml", "**/*.urdf")


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """sha256 (first 16 hex digits) of robotmpc's Python sources, C sources
    and headers, bundled scenario and study files and bundled robots' URDFs:
    what a task's result depends on besides the task itself."""
    h = hashlib.sha256()
    for path in sorted(p for pattern in FINGERPRINTED for p in _PACKAGE.glob(pattern)):
        h.update(str(path.relative_to(_PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def record_digest(task: dict, result: dict, code: str) -> str:
    """sha256 of the canonical JSON of a record's task, result and code.

    Parameters
    ----------
    task, result : dict
        Plain data.
    code : str
        The `code_fingerprint` the result was computed with.

    Returns
    -------
    str
        64 hex digits.
    """
    text = json.dumps({"task": task, "result": result, "code": code}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


class StoreError(ValueError):
    """A results directory that cannot be used as asked (records of another
    run, or records present without ``resume``)."""


class RecordError(ValueError):
    """A record that does not check out (see the module docstring); its task is run again."""


class TaskStore:
    """Per-task records in one directory.

    Parameters
    ----------
    directory : path
        Created if missing.
    resume : bool
        Keep (and skip) the tasks already recorded there; without it a
        directory that holds records is refused.
    check : callable, optional
        ``check(task, result)`` raising `ValueError` when a recorded result
        is not one the task can have (`robotmpc.experiments.tasks.check_result`); such a
        record is computed again.
    """

    def __init__(self, directory: str | Path, resume: bool = False, check: Callable[[dict, dict], None] | None = None):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.resume = resume
        self.check = check
        self._records: dict[str, dict] = {}
        present = sorted(p for p in self.directory.glob("*.json") if not p.name.startswith("."))
        if present and not resume:
            raise StoreError(
                f"{self.directory} already holds {len(present)} task record(s) of an earlier run: "
                f"pass --resume to continue it, or choose another output directory"
            )
        if resume:
            for tmp in self.directory.glob(TEMPORARY_GLOB):
                tmp.unlink(missing_ok=True)  # a write a killed run did not finish
        for path in present:
            try:
                rec = read_record(path)
            except RecordError as exc:
                _distrust(path, exc)
                continue
            self._records[rec["task"]["id"]] = rec

    def _path(self, tid: str) -> Path:
        return self.directory / f"{tid}.json"

    def pending(self, tasks: list[dict]) -> list[dict]:
        """The tasks not yet recorded (or whose record did not check out).

        Parameters
        ----------
        tasks : list of dict
            Every task of the run.

        Returns
        -------
        list of dict
            The tasks to run, in the order given.

        Raises
        ------
        StoreError
            A record whose task differs (another study file, seed or option),
            a record of a task not asked for, or one of another robotmpc.
        """
        asked = {t["id"]: t for t in tasks}
        for tid, rec in list(self._records.items()):
            if tid not in asked:
                raise StoreError(
                    f"{self._path(tid)} is not a task of this run: the directory holds another run's records"
                )
            if _canonical(rec["task"]) != _canonical(asked[tid]):
                raise StoreError(
                    f"{self._path(tid)} was recorded for a different task "
                    f"(another study file, seed or option): resume only the same run"
                )
            if rec["code"] != code_fingerprint():
                raise StoreError(
                    f"{self._path(tid)} was computed by another version of robotmpc "
                    f"(code {rec['code']}, now {code_fingerprint()}): remove {self.directory} "
                    f"or choose another output directory"
                )
            if self.check is not None:
                try:
                    self.check(rec["task"], rec["result"])
                except ValueError as exc:
                    _distrust(self._path(tid), RecordError(f"holds a result its task cannot have ({exc})"))
                    del self._records[tid]
        return [t for t in tasks if t["id"] not in self._records]

    def put(self, task: dict, result: dict) -> Path:
        """Record ``task``'s result (atomically).

        Parameters
        ----------
        task, result : dict
            Plain data.

        Returns
        -------
        Path
            The record's file.
        """
        path = self._path(task["id"])
        code = code_fingerprint()
        rec = {"task": task, "result": result, "code": code, "digest": record_digest(task, result, code)}
        files.write_text(path, json.dumps(rec, indent=1, allow_nan=False) + "\n")
        self._records[task["id"]] = json.loads(json.dumps(rec))  # as a resumed run reads it back
        return path

    def results(self, tasks: list[dict]) -> list[dict]:
        """The results of ``tasks``, in their order (all must be recorded).

        Parameters
        ----------
        tasks : list of dict

        Returns
        -------
        list of dict
        """
        missing = [t["id"] for t in tasks if t["id"] not in self._records]
        if missing:
            raise StoreError(f"{len(missing)} task(s) have no record yet, e.g. {missing[0]}")
        return [self._records[t["id"]]["result"] for t in tasks]

    def __len__(self) -> int:
        return len(self._records)


def read_record(path: Path) -> dict:
    """The record in ``path``, checked (see the module docstring).

    Parameters
    ----------
    path : Path
        ``<id>.json``.

    Returns
    -------
    dict
        ``task``, ``result``, ``code`` and ``digest``.

    Raises
    ------
    RecordError
        What is wrong with it.
    """
    try:
        rec = json.loads(path.read_bytes())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RecordError(f"is not a task record (not readable JSON: {exc})") from None
    if not isinstance(rec, dict) or sorted(rec) != list(RECORD_KEYS):
        keys = sorted(rec) if isinstance(rec, dict) else type(rec).__name__
        raise RecordError(f"is not a task record (keys {keys}, expected {list(RECORD_KEYS)})")
    task, result, code, digest = rec["task"], rec["result"], rec["code"], rec["digest"]
    if not (isinstance(task, dict) and isinstance(result, dict) and isinstance(code, str) and isinstance(digest, str)):
        raise RecordError("is not a task record (task and result must be objects, code and digest strings)")
    if not isinstance(task.get("id"), str) or f"{task['id']}.json" != path.name:
        raise RecordError(f"holds the task {task.get('id')!r}, not the one its file name says")
    try:
        expected = record_digest(task, result, code)
    except ValueError as exc:  # NaN or inf: no record robotmpc writes holds them
        raise RecordError(f"is not a task record ({exc})") from None
    if digest != expected:
        raise RecordError("does not match its digest: it was changed after robotmpc wrote it (edited by hand?)")
    return rec


def _distrust(path: Path, exc: ValueError) -> None:
    _log.warning("%s %s; its task is run again", path, exc)


def _canonical(data) -> str:
    # JSON round trip: tuples and lists, ints and floats as a file stores them.
    return json.dumps(json.loads(json.dumps(data)), sort_keys=True)
