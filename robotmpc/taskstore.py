"""Task results on disk, one file each, as they finish: what makes a long run resumable.

A `TaskStore` keeps ``DIR/<id>.json`` holding ``{"task": ..., "result": ...,
"code": ...}`` for each finished task, written atomically (`robotmpc.files`),
so a run killed at any moment leaves only complete records. Opening a store
that already holds records needs ``resume=True``; a record is then reused
only if its task equals the one asked for now (same plain data) and it was
computed by the same code (``code``: a hash of the package's source and data
files, `code_fingerprint`), so a changed study file, seed or robotmpc is
refused rather than mixed in.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path

from . import files

_PACKAGE = Path(__file__).resolve().parent


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """sha256 (first 16 hex digits) of robotmpc's Python sources, C sources
    and bundled scenario and study files: what a task's result depends on
    besides the task itself."""
    h = hashlib.sha256()
    for path in sorted(p for pattern in ("**/*.py", "**/*.c", "**/*.h", "**/*.toml") for p in _PACKAGE.glob(pattern)):
        h.update(str(path.relative_to(_PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


class StoreError(ValueError):
    """A results directory that cannot be used as asked (records of another
    run, or records present without ``resume``)."""


class TaskStore:
    """Per-task records in one directory.

    Parameters
    ----------
    directory : path
        Created if missing.
    resume : bool
        Keep (and skip) the tasks already recorded there; without it a
        directory that holds records is refused.
    """

    def __init__(self, directory: str | Path, resume: bool = False):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.resume = resume
        self._records: dict[str, dict] = {}
        present = sorted(self.directory.glob("*.json"))
        if present and not resume:
            raise StoreError(
                f"{self.directory} already holds {len(present)} task record(s) of an earlier run: "
                f"pass --resume to continue it, or choose another output directory"
            )
        for path in present:
            try:
                rec = json.loads(path.read_text())
                task = rec["task"]
                rec["result"]
            except (ValueError, KeyError, TypeError):
                raise StoreError(f"{path} is not a task record (robotmpc writes them whole; was it edited?)") from None
            if not isinstance(task, dict) or f"{task.get('id')}.json" != path.name:
                raise StoreError(f"{path}: its task id does not match its file name")
            self._records[task["id"]] = rec

    def pending(self, tasks: list[dict]) -> list[dict]:
        """The tasks not yet recorded; a recorded task must equal the one given.

        Parameters
        ----------
        tasks : list of dict
            Every task of the run.

        Raises
        ------
        StoreError
            A record whose task differs (another study file, seed or option),
            or a record of a task not asked for.
        """
        asked = {t["id"]: t for t in tasks}
        for tid, rec in self._records.items():
            if tid not in asked:
                raise StoreError(
                    f"{self.directory / (tid + '.json')} is not a task of this run: "
                    f"the directory holds another run's records"
                )
            if _canonical(rec["task"]) != _canonical(asked[tid]):
                raise StoreError(
                    f"{self.directory / (tid + '.json')} was recorded for a different task "
                    f"(another study file, seed or option): resume only the same run"
                )
            if rec.get("code") != code_fingerprint():
                raise StoreError(
                    f"{self.directory / (tid + '.json')} was computed by another version of robotmpc "
                    f"(code {rec.get('code')}, now {code_fingerprint()}): remove {self.directory} "
                    f"or choose another output directory"
                )
        return [t for t in tasks if t["id"] not in self._records]

    def put(self, task: dict, result: dict) -> Path:
        """Record ``task``'s result (atomically).

        Parameters
        ----------
        task, result : dict
            Plain data.
        """
        path = self.directory / f"{task['id']}.json"
        rec = {"task": task, "result": result, "code": code_fingerprint()}
        files.write_text(path, json.dumps(rec, indent=1, allow_nan=False) + "\n")
        self._records[task["id"]] = rec
        return path

    def results(self, tasks: list[dict]) -> list[dict]:
        """The results of ``tasks``, in their order (all must be recorded).

        Parameters
        ----------
        tasks : list of dict
        """
        missing = [t["id"] for t in tasks if t["id"] not in self._records]
        if missing:
            raise StoreError(f"{len(missing)} task(s) have no record yet, e.g. {missing[0]}")
        return [self._records[t["id"]]["result"] for t in tasks]

    def __len__(self) -> int:
        return len(self._records)


def _canonical(data) -> str:
    # JSON round trip: tuples and lists, ints and floats as a file stores them.
    return json.dumps(json.loads(json.dumps(data)), sort_keys=True)
