"""Running the test suite on one copy of the repository, isolated (for tests/mutants/run.py).

`run_suite` copies the snapshot, applies a mutant (or none: the baseline),
checks that the copy imports its own ``robotmpc`` and generated code, runs
pytest there with a timeout and reads the failing tests from its JUnit
report. `CHILDREN` tracks the suite processes so that the runner can kill
every one of them when it is stopped.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from mutants.listing import Mutant, RunnerError

# The list's own test would fail on every mutated copy (see the Notes of run.py).
LIST_TEST = "tests/test_mutants_list.py"
ISOLATION_CHECK = (
    "import robotmpc, robotmpc.native.manifest as c; print(robotmpc.__file__); print(c.REPO_ROOT); "
    "print(c.default_directory())"
)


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
        proc = subprocess.run(
            [sys.executable, "-c", ISOLATION_CHECK], cwd=copy, env=env, capture_output=True, text=True, timeout=300
        )
    except subprocess.TimeoutExpired:
        raise RunnerError(f"importing robotmpc in the copy {copy} took over 300 s") from None
    if proc.returncode != 0:
        raise RunnerError(f"cannot import robotmpc in the copy {copy}:\n{proc.stderr.strip()}")
    labels = ("robotmpc.__file__", "robotmpc.native.manifest.REPO_ROOT", "the generated directory")
    lines = proc.stdout.strip().splitlines()[-len(labels) :]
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
        candidate = Path(*parts[: i - 1], parts[i - 1] + ".py")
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
    failed = {
        _node_id(case.get("classname", ""), case.get("name", ""), root)
        for case in tree.iter("testcase")
        if case.find("failure") is not None or case.find("error") is not None
    }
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
        cmd = [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            f"--junitxml={junit}",
            f"--basetemp={tmp / 'pytest-tmp'}",
            f"--ignore={LIST_TEST}",
            *pytest_args,
        ]
        start = time.monotonic()
        with open(log, "wb") as out:
            proc = CHILDREN.start(
                cmd, cwd=copy, env=env, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
            )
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
