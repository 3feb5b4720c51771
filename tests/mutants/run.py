"""Curated mutation testing: does the test suite notice these defects?

Each mutant in ``tests/mutants/mutants.toml`` is a small textual patch. For
every mutant this script copies the repository to a temporary directory,
applies the patch there (the working tree is never touched), runs the whole
test suite on the copy and records whether the suite failed ("killed") or
passed ("survived").

Usage
-----
::

    python tests/mutants/run.py [--out PATH] [--jobs N] [--only NAME ...] [--aimed]
                                [--timeout SECONDS] [--pytest-args ARGS] [--list] [--resume]

``make mutate`` runs it with the project's virtual environment, in
``--aimed`` mode. It takes about an hour on two shared cores and is not part
of ``make test``.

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
--aimed
    Run each mutant first on the test files aimed at it (its ``tests`` key,
    or the test files that import its module: `mutants.aim.aimed_tests`),
    and on the whole suite only if it survives them. A kill by the subset is
    a kill (a test failed); a survivor's verdict is the whole suite's. Each
    record says which ``stage`` decided it.
--timeout SECONDS
    Wall-clock limit of one suite run. By default the baseline may take up
    to an hour (`mutants.aim.BASELINE_TIMEOUT`) and each mutant's run
    ``max(120 s, 3 x the baseline's time)`` (`mutants.aim.mutant_timeout`),
    so the limit follows the machine's measured speed. A mutant whose suite
    times out counts as killed and is recorded with ``"timeout": true``.
--pytest-args ARGS
    Extra arguments for pytest, one shell-quoted string (e.g. ``"-x"``).
--resume
    Keep the verdicts the ``--out`` file already holds for this commit (a
    clean tree, the same mode, each mutant's patch unchanged: `resumable`)
    and run only the other mutants. The file is rewritten after every
    mutant, so a run cut short (a session's end, an interrupt) loses only
    the mutants in flight; the baseline runs again.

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
``total``, ``survivors`` (names), ``baseline_seconds``, ``timeout_seconds``
(one mutant run's limit), ``mode`` (``"suite"`` or ``"aimed"``),
``git_commit`` (or null), ``git_dirty`` (whether the working tree, untracked
files included, differed from that commit, or null), ``complete`` (false
while mutants are pending: ``pending`` names them), ``resumed`` (how many
verdicts an earlier run of this commit gave) and ``mutants``, a list
(in file order) of objects with ``name``, ``file``, ``why``, ``patch_sha256``, ``killed``,
``failing_tests`` (sorted pytest node ids), ``returncode`` (null after a
timeout), ``seconds`` (of every run of it), ``timeout`` and ``stage``
(``"aimed"``: killed by its aimed tests; ``"suite"``: decided by the whole
suite).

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
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for the `mutants` package

from mutants.aim import BASELINE_TIMEOUT, aimed_tests, mutant_timeout  # noqa: E402
from mutants.listing import MUTANTS_FILE, REPO_ROOT, STALE_HINT, Mutant, RunnerError, check_mutants  # noqa: E402
from mutants.suite import CHILDREN, SuiteRun, run_suite  # noqa: E402

SCHEMA = "robotmpc.mutation/1"
COPY_IGNORE = shutil.ignore_patterns(".git", ".venv", "results", "__pycache__", ".pytest_cache", "*.egg-info")
EXIT_ALL_KILLED, EXIT_SURVIVORS, EXIT_BAD_LIST, EXIT_BASELINE_FAILED, EXIT_RUNNER_ERROR = 0, 1, 2, 3, 4


def _git(*args: str) -> str | None:
    try:
        proc = subprocess.run(["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return proc.stdout if proc.returncode == 0 else None


def patch_sha256(mutant: Mutant) -> str:
    """SHA-256 of what a mutant changes (its file, text, replacement and count)."""
    text = json.dumps([mutant.file, mutant.find, mutant.replace, mutant.count])
    return hashlib.sha256(text.encode()).hexdigest()


def resumable(previous: dict, mutants: list[Mutant], commit: str | None, dirty: bool | None, mode: str) -> dict:
    """The records of ``previous`` (an earlier ``--out``) that still stand, by name.

    Only a record of this very code counts: the earlier run's commit equals
    ``commit``, neither tree was dirty, the mode is the same and the
    mutant's patch (`patch_sha256`) is unchanged. Anything else is run again.
    """
    if previous.get("schema") != SCHEMA or previous.get("mode") != mode:
        return {}
    if commit is None or previous.get("git_commit") != commit or dirty is not False:
        return {}
    if previous.get("git_dirty") is not False:
        return {}
    patches = {m.name: patch_sha256(m) for m in mutants}
    return {
        r["name"]: r
        for r in previous.get("mutants", [])
        if isinstance(r, dict) and r.get("name") in patches and r.get("patch_sha256") == patches[r["name"]]
    }


def _write(path: Path, result: dict) -> None:
    """Write the record atomically (a file beside it, then renamed over it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _record(mutant: Mutant, run: SuiteRun, stage: str = "suite", seconds: float | None = None) -> dict:
    return {
        "name": mutant.name,
        "file": mutant.file,
        "why": mutant.why,
        "patch_sha256": patch_sha256(mutant),
        "killed": not run.passed,
        "failing_tests": list(run.failing_tests),
        "returncode": run.returncode,
        "seconds": round(run.seconds if seconds is None else seconds, 2),
        "timeout": run.timeout,
        "stage": stage,
    }


def _run_mutant(snapshot: Path, mutant: Mutant, timeout: float, pytest_args: list[str], aimed: bool) -> dict:
    """One mutant's record: its aimed tests first when ``aimed`` (and it has
    any), then the whole suite unless they killed it."""
    spent = 0.0
    if aimed:
        files = aimed_tests(mutant, snapshot)
        if files:
            first = run_suite(snapshot, mutant, timeout, [*pytest_args, *files])
            if not first.passed:
                return _record(mutant, first, "aimed")
            spent = first.seconds
    run = run_suite(snapshot, mutant, timeout, pytest_args)
    return _record(mutant, run, "suite", spent + run.seconds)


def _describe(record: dict) -> str:
    verdict = ("KILLED  " if record["killed"] else "SURVIVED") + (" (aimed)" if record.get("stage") == "aimed" else "")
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
    p.add_argument(
        "--timeout", type=_positive_float, default=None, help="seconds per suite run (default: 3 x the baseline's)"
    )
    p.add_argument("--aimed", action="store_true", help="run each mutant's aimed tests first, the suite if it survives")
    p.add_argument("--pytest-args", default="", help="extra pytest arguments, one shell-quoted string")
    p.add_argument("--resume", action="store_true", help="keep the --out file's verdicts for this commit, run the rest")
    return p


def _run_all(
    snapshot: Path,
    mutants: list[Mutant],
    jobs: int,
    timeout: float | None,
    pytest_args: list[str],
    aimed: bool = False,
    on_record=None,
) -> int | tuple[SuiteRun, float, dict[str, dict]]:
    """Snapshot the working tree, run the baseline, then the mutants.

    Returns an exit status if the run must stop (the list no longer matches
    the snapshot, the baseline fails), else the baseline, one mutant run's
    timeout (``timeout``, or `mutant_timeout` of the baseline's time) and
    the records by mutant name. ``on_record(baseline, each, records)`` runs
    after every mutant's verdict (the progressive ``--out``).
    """
    shutil.copytree(REPO_ROOT, snapshot, ignore=COPY_IGNORE, symlinks=True)
    # The snapshot is what runs: it must still match the list.
    _, problems = check_mutants(MUTANTS_FILE, snapshot)
    if problems:
        for problem in problems:
            print(problem, file=sys.stderr)
        print("the working tree changed while it was being copied; " + STALE_HINT, file=sys.stderr)
        return EXIT_BAD_LIST
    limit = BASELINE_TIMEOUT if timeout is None else timeout
    print(f"baseline: the unmutated suite in a copy (timeout {limit:.0f} s) ...", flush=True)
    baseline = run_suite(snapshot, None, limit, pytest_args)
    if not baseline.passed:
        what = "timed out" if baseline.timeout else f"failed (exit {baseline.returncode})"
        print(baseline.log_tail, file=sys.stderr)
        print(
            f"baseline {what} after {baseline.seconds:.1f} s; failing: {list(baseline.failing_tests)}\n"
            "the unmutated suite must pass, or every mutant looks killed: aborting",
            file=sys.stderr,
        )
        return EXIT_BASELINE_FAILED
    each = mutant_timeout(baseline.seconds) if timeout is None else timeout
    print(
        f"baseline passed in {baseline.seconds:.1f} s; {len(mutants)} mutant(s), {jobs} at a time, "
        f"{'aimed tests first, ' if aimed else ''}timeout {each:.0f} s each",
        flush=True,
    )
    records: dict[str, dict] = {}
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(_run_mutant, snapshot, m, each, pytest_args, aimed): m for m in mutants}
        try:
            for future in as_completed(futures):
                mutant = futures[future]
                records[mutant.name] = future.result()
                print(_describe(records[mutant.name]), flush=True)
                if on_record is not None:
                    on_record(baseline, each, records)
        except (RunnerError, OSError, KeyboardInterrupt) as exc:
            # Stop the other suites before the pool waits for its workers.
            pool.shutdown(wait=False, cancel_futures=True)
            CHILDREN.kill_all()
            if isinstance(exc, OSError):
                raise RunnerError(f"{type(exc).__name__}: {exc}") from exc
            raise
    return baseline, each, records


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
    commit = commit.strip() if commit else None
    status = _git("status", "--porcelain")
    dirty = None if status is None else bool(status.strip())
    mode = "aimed" if args.aimed else "suite"
    kept: dict[str, dict] = {}
    if args.resume and args.out.is_file():
        try:
            kept = resumable(json.loads(args.out.read_text(encoding="utf-8")), mutants, commit, dirty, mode)
        except (OSError, ValueError) as exc:
            print(f"--resume: {args.out} is not a record ({exc}): running every mutant", file=sys.stderr)
        print(f"resuming: {len(kept)} verdict(s) of commit {commit} kept from {args.out}", flush=True)
    pending = [m for m in mutants if m.name not in kept]

    def result_of(baseline: SuiteRun, each: float, records: dict[str, dict]) -> dict:
        done = {**kept, **records}
        ordered = [done[m.name] for m in mutants if m.name in done]
        survivors = [r["name"] for r in ordered if not r["killed"]]
        return {
            "schema": SCHEMA,
            "killed": len(ordered) - len(survivors),
            "total": len(ordered),
            "survivors": survivors,
            "baseline_seconds": round(baseline.seconds, 2),
            "timeout_seconds": round(each, 1),
            "mode": mode,
            "git_commit": commit,
            "git_dirty": dirty,
            "complete": len(ordered) == len(mutants),
            "pending": [m.name for m in mutants if m.name not in done],
            "resumed": len(kept),
            "mutants": ordered,
        }

    def progress(baseline, each, records):
        _write(args.out, result_of(baseline, each, records))

    snapshot_dir = Path(tempfile.mkdtemp(prefix="robotmpc-mutation-snapshot-"))
    try:
        outcome = _run_all(
            snapshot_dir / "repo", pending, args.jobs, args.timeout, pytest_args, args.aimed, on_record=progress
        )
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
    baseline, each, records = outcome
    result = result_of(baseline, each, records)
    survivors = result["survivors"]
    _write(args.out, result)
    print(
        f"mutation score: {result['killed']}/{result['total']} killed"
        + (f"; survivors: {', '.join(survivors)}" if survivors else "")
        + f" (results in {args.out})"
    )
    return EXIT_ALL_KILLED if not survivors else EXIT_SURVIVORS


if __name__ == "__main__":
    sys.exit(main())
