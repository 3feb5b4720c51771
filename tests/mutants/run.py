"""Curated mutation testing: does the test suite notice these defects?

Each mutant in ``tests/mutants/mutants.toml`` is a small textual patch. For
every mutant this script copies the repository to a temporary directory,
applies the patch there (the working tree is never touched), runs the whole
test suite on the copy and records whether the suite failed ("killed") or
passed ("survived").

Usage
-----
::

    python tests/mutants/run.py [--out PATH] [--jobs N] [--only NAME ...]
                                [--timeout SECONDS] [--pytest-args ARGS] [--list]

``make mutate`` runs it with the project's virtual environment. It takes
minutes and is not part of ``make test``.

Options
-------
--out PATH
    Where to write the JSON results (default ``results/mutation.json``,
    relative to the current directory); the parent directory is created.
--jobs N
    Mutants run in parallel (default 2).
--only NAME
    Run only this mutant; repeatable. The whole list is still validated.
--list
    Print every mutant's name and why, then exit.
--timeout SECONDS
    Wall-clock limit of one suite run (default 900). A mutant whose suite
    times out counts as killed and is recorded with ``"timeout": true``.
--pytest-args ARGS
    Extra arguments for pytest, one shell-quoted string (e.g. ``"-x"``).

Exit status
-----------
0
    Every mutant run was killed.
1
    At least one mutant survived.
2
    Bad command line, or the mutant list is invalid (a stale mutant: the
    code moved under it). Nothing was run.
3
    The unmutated suite fails (or times out) in a copy: every mutant would
    look killed, so none is run.
4
    The runner could not do its job faithfully (the copy imports the
    package from elsewhere, a patch no longer applies to the snapshot).

Output
------
JSON (indent 1) with schema ``robotmpc.mutation/1``: ``schema``, ``killed``,
``total``, ``survivors`` (names), ``baseline_seconds``, ``git_commit`` (or
null), ``git_dirty`` (whether the working tree, untracked files included,
differed from that commit, or null) and ``mutants``, a list (in file order) of objects with ``name``,
``file``, ``why``, ``killed``, ``failing_tests`` (sorted pytest node ids),
``returncode`` (null after a timeout), ``seconds`` and ``timeout``.

Notes
-----
The working tree is copied once into a snapshot (without ``.git``,
``.venv``, ``results``, caches and ``*.egg-info``; with ``generated/`` and
its compiled shared objects, which the package finds at
``<repo>/generated``), so the baseline and every mutant see the same code
even while the working tree is being edited. Every suite run gets its own
copy of the snapshot and runs with that copy as the current directory and
as ``PYTHONPATH``, and without ``ROBOTMPC_GENERATED_DIR``, so the copy's
``robotmpc`` and ``generated/`` are used rather than the editable install
of the working tree. This is checked in every copy before its suite runs.

``tests/test_mutants_list.py`` is left out of every suite run: it checks
that each ``find`` text occurs in the code, so it would fail on any mutated
copy and "kill" every mutant by itself.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for the `mutants` package

from mutants.listing import MUTANTS_FILE, REPO_ROOT, STALE_HINT, Mutant, RunnerError, check_mutants  # noqa: E402

SCHEMA = "robotmpc.mutation/1"
# The list's own test would fail on every mutated copy (see Notes).
LIST_TEST = "tests/test_mutants_list.py"
COPY_IGNORE = shutil.ignore_patterns(".git", ".venv", "results", "__pycache__", ".pytest_cache", "*.egg-info")
ISOLATION_CHECK = ("import robotmpc, robotmpc.manifest as c; print(robotmpc.__file__); print(c.REPO_ROOT); "
                   "print(c.default_directory())")

EXIT_ALL_KILLED, EXIT_SURVIVORS, EXIT_BAD_LIST, EXIT_BASELINE_FAILED, EXIT_RUNNER_ERROR = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class SuiteRun:
    """What one run of the suite gave."""

    returncode: int | None
    seconds: float
    timeout: bool
    failing_tests: tuple[str, ...]
    log_tail: str

    @property
    def passed(self) -> bool:
        return not self.timeout and self.returncode == 0


# ------------------------------------------------------------------ running

class _Children:
    """The suite processes currently running, so they can be killed (by their
    process group, which each one leads) if the runner stops early."""

    def __init__(self):
        self._lock = threading.Lock()
        self._procs: set[subprocess.Popen] = set()
        self._closed = False

    def start(self, cmd: list[str], **kwargs) -> subprocess.Popen:
        """Start ``cmd`` in a new session (its own process group)."""
        with self._lock:
            if self._closed:
                raise RunnerError("the runner is stopping")
            proc = subprocess.Popen(cmd, start_new_session=True, **kwargs)
            self._procs.add(proc)
        return proc

    def discard(self, proc: subprocess.Popen) -> None:
        with self._lock:
            self._procs.discard(proc)

    def kill_all(self) -> None:
        """Kill every running suite and refuse to start new ones."""
        with self._lock:
            self._closed = True
            procs = list(self._procs)
        for proc in procs:
            _kill_group(proc)


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


CHILDREN = _Children()


def _child_env(copy: Path) -> dict[str, str]:
    env = dict(os.environ)
    # It would send the copy's package back to the working tree's generated code.
    env.pop("ROBOTMPC_GENERATED_DIR", None)
    env["PYTHONPATH"] = str(copy)
    return env


def _check_isolation(copy: Path, env: dict[str, str]) -> None:
    """Refuse unless the copy imports its own ``robotmpc`` (not the editable
    install of the working tree) and finds its own ``generated/``."""
    try:
        proc = subprocess.run([sys.executable, "-c", ISOLATION_CHECK], cwd=copy, env=env, capture_output=True,
                              text=True, timeout=300)
    except subprocess.TimeoutExpired:
        raise RunnerError(f"importing robotmpc in the copy {copy} took over 300 s") from None
    if proc.returncode != 0:
        raise RunnerError(f"cannot import robotmpc in the copy {copy}:\n{proc.stderr.strip()}")
    labels = ("robotmpc.__file__", "robotmpc.manifest.REPO_ROOT", "the generated directory")
    lines = proc.stdout.strip().splitlines()[-len(labels):]
    if len(lines) != len(labels):
        raise RunnerError(f"the isolation check printed {proc.stdout!r}, expected {len(labels)} paths")
    base = copy.resolve()
    for label, line in zip(labels, lines):
        if not Path(line).resolve().is_relative_to(base):
            raise RunnerError(f"{label} is {line}, outside the copy {base}: the suite would test other code")


def _node_id(classname: str, name: str, root: Path) -> str:
    """A pytest-ish node id from a JUnit test case: the longest dotted prefix
    of ``classname`` that is a file under ``root`` becomes its path."""
    if not classname:
        # Collection errors: the name is the module, dotted.
        module = Path(*name.split("."))
        return module.with_name(module.name + ".py").as_posix() if name else "<unknown>"
    parts = classname.split(".")
    for i in range(len(parts), 0, -1):
        candidate = Path(*parts[:i - 1], parts[i - 1] + ".py")
        if (root / candidate).is_file():
            return "::".join([candidate.as_posix(), *parts[i:], name])
    return f"{classname}::{name}"


def failing_tests(junit: Path, root: Path) -> list[str]:
    """Node ids of the failing or erroring test cases of a JUnit XML report
    (sorted); empty if there is no readable report."""
    try:
        tree = ET.parse(junit)
    except (OSError, ET.ParseError):
        return []
    failed = {_node_id(case.get("classname", ""), case.get("name", ""), root)
              for case in tree.iter("testcase")
              if case.find("failure") is not None or case.find("error") is not None}
    return sorted(failed)


def _tail(path: Path, lines: int = 40) -> str:
    try:
        return "\n".join(path.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def run_suite(snapshot: Path, mutant: Mutant | None, timeout: float, pytest_args: list[str]) -> SuiteRun:
    """Copy ``snapshot``, apply ``mutant`` (None: the baseline), check the
    copy imports itself, run the suite on it, and clean up."""
    label = mutant.name if mutant else "baseline"
    tmp = Path(tempfile.mkdtemp(prefix=f"robotmpc-mutant-{label}-"))
    try:
        copy = tmp / "repo"
        shutil.copytree(snapshot, copy, symlinks=True)
        env = _child_env(copy)
        # Checked before patching, so that a mutant which breaks the import
        # is killed by the suite rather than taken for an isolation failure.
        _check_isolation(copy, env)
        if mutant is not None:
            mutant.apply(copy)
        junit = tmp / "junit.xml"
        log = tmp / "pytest.log"
        # Its own --basetemp: parallel sessions must not share /tmp/pytest-of-<user>.
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={junit}",
               f"--basetemp={tmp / 'pytest-tmp'}", f"--ignore={LIST_TEST}", *pytest_args]
        start = time.monotonic()
        with open(log, "wb") as out:
            proc = CHILDREN.start(cmd, cwd=copy, env=env, stdout=out, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL)
            try:
                returncode, timed_out = proc.wait(timeout=timeout), False
            except subprocess.TimeoutExpired:
                _kill_group(proc)
                returncode, timed_out = None, True
            finally:
                CHILDREN.discard(proc)
        seconds = time.monotonic() - start
        return SuiteRun(returncode, seconds, timed_out, tuple(failing_tests(junit, copy)), _tail(log))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _git(*args: str) -> str | None:
    try:
        proc = subprocess.run(["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return proc.stdout if proc.returncode == 0 else None


def _record(mutant: Mutant, run: SuiteRun) -> dict:
    return {
        "name": mutant.name,
        "file": mutant.file,
        "why": mutant.why,
        "killed": not run.passed,
        "failing_tests": list(run.failing_tests),
        "returncode": run.returncode,
        "seconds": round(run.seconds, 2),
        "timeout": run.timeout,
    }


def _describe(record: dict) -> str:
    verdict = "KILLED  " if record["killed"] else "SURVIVED"
    if record["timeout"]:
        detail = f"timeout after {record['seconds']:.0f} s"
    else:
        detail = f"{len(record['failing_tests'])} failing, {record['seconds']:.1f} s"
    return f"{verdict} {record['name']} ({detail})"


# --------------------------------------------------------------------- main

def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, not {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, not {value}")
    return value


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="Run the curated mutants of tests/mutants/mutants.toml.")
    p.add_argument("--out", type=Path, default=Path("results/mutation.json"), help="JSON results file")
    p.add_argument("--jobs", type=_positive_int, default=2, help="mutants run in parallel (default 2)")
    p.add_argument("--only", action="append", metavar="NAME", help="run only this mutant (repeatable)")
    p.add_argument("--list", action="store_true", help="print the mutants' names and why, then exit")
    p.add_argument("--timeout", type=_positive_float, default=900.0, help="seconds per suite run (default 900)")
    p.add_argument("--pytest-args", default="", help="extra pytest arguments, one shell-quoted string")
    return p


def _run_all(snapshot: Path, mutants: list[Mutant], jobs: int, timeout: float,
             pytest_args: list[str]) -> int | tuple[SuiteRun, dict[str, dict]]:
    """Snapshot the working tree, run the baseline, then the mutants.

    Returns an exit status if the run must stop (the list no longer matches
    the snapshot, the baseline fails), else the baseline and the records by
    mutant name.
    """
    shutil.copytree(REPO_ROOT, snapshot, ignore=COPY_IGNORE, symlinks=True)
    # The snapshot is what runs: it must still match the list.
    _, problems = check_mutants(MUTANTS_FILE, snapshot)
    if problems:
        for problem in problems:
            print(problem, file=sys.stderr)
        print("the working tree changed while it was being copied; " + STALE_HINT, file=sys.stderr)
        return EXIT_BAD_LIST
    print(f"baseline: the unmutated suite in a copy (timeout {timeout:.0f} s) ...", flush=True)
    baseline = run_suite(snapshot, None, timeout, pytest_args)
    if not baseline.passed:
        what = "timed out" if baseline.timeout else f"failed (exit {baseline.returncode})"
        print(baseline.log_tail, file=sys.stderr)
        print(f"baseline {what} after {baseline.seconds:.1f} s; failing: {list(baseline.failing_tests)}\n"
              "the unmutated suite must pass, or every mutant looks killed: aborting", file=sys.stderr)
        return EXIT_BASELINE_FAILED
    print(f"baseline passed in {baseline.seconds:.1f} s; {len(mutants)} mutant(s), {jobs} at a time", flush=True)
    records: dict[str, dict] = {}
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(run_suite, snapshot, m, timeout, pytest_args): m for m in mutants}
        try:
            for future in as_completed(futures):
                mutant = futures[future]
                records[mutant.name] = _record(mutant, future.result())
                print(_describe(records[mutant.name]), flush=True)
        except (RunnerError, OSError, KeyboardInterrupt) as exc:
            # Stop the other suites before the pool waits for its workers.
            pool.shutdown(wait=False, cancel_futures=True)
            CHILDREN.kill_all()
            if isinstance(exc, OSError):
                raise RunnerError(f"{type(exc).__name__}: {exc}") from exc
            raise
    return baseline, records


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        pytest_args = shlex.split(args.pytest_args)
    except ValueError as exc:
        print(f"--pytest-args: {exc}", file=sys.stderr)
        return EXIT_BAD_LIST
    mutants, problems = check_mutants(MUTANTS_FILE, REPO_ROOT)
    if problems:
        for problem in problems:
            print(problem, file=sys.stderr)
        print(STALE_HINT, file=sys.stderr)
        return EXIT_BAD_LIST
    if args.list:
        width = max(len(m.name) for m in mutants)
        for m in mutants:
            print(f"{m.name:<{width}}  {m.why}")
        return EXIT_ALL_KILLED
    if args.only:
        unknown = sorted(set(args.only) - {m.name for m in mutants})
        if unknown:
            print(f"--only: no mutant named {', '.join(unknown)} (see --list)", file=sys.stderr)
            return EXIT_BAD_LIST
        mutants = [m for m in mutants if m.name in args.only]

    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain")
    snapshot_dir = Path(tempfile.mkdtemp(prefix="robotmpc-mutation-snapshot-"))
    try:
        outcome = _run_all(snapshot_dir / "repo", mutants, args.jobs, args.timeout, pytest_args)
    except (RunnerError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_RUNNER_ERROR
    except KeyboardInterrupt:
        CHILDREN.kill_all()
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        shutil.rmtree(snapshot_dir, ignore_errors=True)
    if isinstance(outcome, int):
        return outcome
    baseline, records = outcome

    ordered = [records[m.name] for m in mutants]
    survivors = [r["name"] for r in ordered if not r["killed"]]
    result = {
        "schema": SCHEMA,
        "killed": len(ordered) - len(survivors),
        "total": len(ordered),
        "survivors": survivors,
        "baseline_seconds": round(baseline.seconds, 2),
        "git_commit": commit.strip() if commit else None,
        "git_dirty": None if status is None else bool(status.strip()),
        "mutants": ordered,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    print(f"mutation score: {result['killed']}/{result['total']} killed"
          + (f"; survivors: {', '.join(survivors)}" if survivors else "") + f" (results in {args.out})")
    return EXIT_ALL_KILLED if not survivors else EXIT_SURVIVORS


if __name__ == "__main__":
    sys.exit(main())
