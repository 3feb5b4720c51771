"""Shared fixtures: the compiled paper arm and its in-process CasADi twin,
the libraries and results several modules read, and the background jobs."""

from __future__ import annotations

import importlib
import json
import os
import pkgutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import robotmpc
from robotmpc import Arm, ArmParams, robots
from robotmpc.control import CycleLinearAlgebra
from robotmpc.model.symbolic import build_functions


def import_the_package() -> list[str]:
    """Import every module of robotmpc (but its ``__main__``, the command line), and
    return their names.

    Hypothesis mixes into the values it draws the literals of every local module
    already imported (not site-packages, not tests), so with ``derandomize=True`` a
    test's examples still changed with the modules the tests before it had
    imported: a property test's outcome depended on the order the suite ran in.
    With the whole package imported before the first draw, the pool is the same
    for every test, and its examples depend on the test and the source alone."""
    names = []
    for info in pkgutil.walk_packages(robotmpc.__path__, "robotmpc."):
        if info.name.rsplit(".", 1)[-1] != "__main__":
            importlib.import_module(info.name)
            names.append(info.name)
    return names


import_the_package()


@pytest.fixture(scope="session")
def params() -> ArmParams:
    return ArmParams()


@pytest.fixture(scope="session")
def arm(params) -> Arm:
    return Arm(params)


@pytest.fixture(scope="module")
def panda():
    """The bundled Panda (`robots.load`), once per module (tests/test_robot_control.py,
    tests/test_robot_scenarios.py)."""
    return robots.load("panda")


@pytest.fixture(scope="session")
def la() -> CycleLinearAlgebra:
    """The generated controller linear algebra (shared; it keeps no state
    between calls except its fallback counter)."""
    return CycleLinearAlgebra()


@pytest.fixture(scope="session")
def sym(params):
    """The CasADi functions the generated C was emitted from, evaluated in-process."""
    return build_functions(params, prefix="sym")


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """States spread over the working range: any angle, rates up to 3 rad/s."""
    x = np.empty((n, 4))
    x[:, [0, 2]] = rng.uniform(-np.pi, np.pi, size=(n, 2))
    x[:, [1, 3]] = rng.uniform(-3.0, 3.0, size=(n, 2))
    return x


def random_arm_point(rng: np.random.Generator):
    """A state (any angles, rates up to 2 rad/s) and a torque inside the
    paper's limits, for linearisations over the working range."""
    x = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi), rng.uniform(-2, 2)])
    u = np.array([rng.uniform(-90, 90), rng.uniform(-15, 15)])
    return x, u


def run_reproduce(directory: Path) -> None:
    """`robotmpc reproduce` with the sweep (the robustness study has its own
    tests) into the empty ``directory``."""
    from robotmpc.experiments.reproduce import reproduce

    reproduce(directory, with_sweep=True, progress=False, with_robustness=False)


@pytest.fixture(scope="session")
def reproduced(request):
    """`run_reproduce`, once for the session and in the background from its
    start (about 2 minutes of one core, needed by tests/test_claims.py early
    on): (output directory, the results as its ``results.json`` holds them)."""
    out = background_job(request, "reproduced")
    return out, json.loads((out / "results.json").read_text())


# ------------------------------------------------------------------ background jobs
# Work that needs nothing of the suite and runs in a process of its own (a
# real build of generated C, the wheel's install into a fresh venv) starts
# when the session does, at a lower priority: the suite runs on one core and
# the job on the other, and the fixture that needs its result waits for it
# (a test then runs exactly as if the fixture had done the work itself). A
# job starts only when a collected test uses its fixture; one still running
# when the session ends is killed with its process group.
_BACKGROUND: dict[str, tuple[str, str, int]] = {}
TESTS_DIR = Path(__file__).resolve().parent


def in_background(fixture: str, module: str, function: str, niceness: int = 5) -> None:
    """Run ``module.function(directory)`` (a module of tests/) in a process
    started with the session when a collected test uses ``fixture``; that
    fixture takes its directory from `background_job`. The later the suite
    needs the result, the higher ``niceness``: the jobs started together
    then finish about in the order they are needed."""
    _BACKGROUND[fixture] = (module, function, niceness)


class BackgroundJob:
    """One registered job's process and the directory it writes into."""

    def __init__(self, name: str, module: str, function: str, niceness: int, directory: Path):
        self.name, self.directory = name, directory
        self.log = directory.parent / f"{directory.name}.log"
        code = (
            "import sys; sys.path.insert(0, sys.argv[1]); import importlib; "
            "getattr(importlib.import_module(sys.argv[2]), sys.argv[3])(__import__('pathlib').Path(sys.argv[4]))"
        )
        with open(self.log, "wb") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", code, str(TESTS_DIR), module, function, str(directory)],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                preexec_fn=lambda: os.nice(niceness),
            )

    def wait(self, timeout: float = 1800) -> Path:
        """The job's directory once it has finished; its log on a failure."""
        try:  # a test waits for it now: its priority back to the suite's, where allowed
            os.setpriority(os.PRIO_PGRP, self.proc.pid, os.getpriority(os.PRIO_PROCESS, 0))
        except OSError:
            pass
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            raise
        assert code == 0, f"background job {self.name} failed ({code}):\n{self.log.read_text()[-5000:]}"
        return self.directory

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


@pytest.fixture(scope="session", autouse=True)
def background_jobs(request, tmp_path_factory):
    """The registered jobs some collected test needs, started now."""
    used = {name for item in request.session.items for name in item.fixturenames}
    jobs = {
        name: BackgroundJob(name, module, function, niceness, tmp_path_factory.mktemp(name))
        for name, (module, function, niceness) in _BACKGROUND.items()
        if name in used
    }
    yield jobs
    for job in jobs.values():
        job.stop()


def background_job(request, fixture: str) -> Path:
    """The directory of ``fixture``'s job, waited for (started here when the
    session did not start it, e.g. a test selected by hand)."""
    jobs = request.getfixturevalue("background_jobs")
    if fixture not in jobs:
        module, function, niceness = _BACKGROUND[fixture]
        jobs[fixture] = BackgroundJob(
            fixture, module, function, niceness, request.getfixturevalue("tmp_path_factory").mktemp(fixture)
        )
    return jobs[fixture].wait()


def build_payload_arm(directory: Path) -> None:
    """The paper arm with a 1 kg payload lumped into link 2 and its C cycle in
    the paper's layout, built by `robotmpc.experiments.robustness.ideal_arm`
    into the empty ``directory`` (its build-when-missing path: the arm's and
    the cycle's real builds)."""
    from robotmpc import ArmParams
    from robotmpc.experiments.robustness import ideal_arm

    ideal_arm(ArmParams(), 1.0, directory)


in_background("payload_arm_dir", "conftest", "build_payload_arm", niceness=10)
in_background("reproduced", "conftest", "run_reproduce", niceness=0)


@pytest.fixture(scope="session")
def payload_arm_dir(request):
    """A directory holding the compiled arm with a 1 kg payload lumped into
    link 2 and its cycle (`build_payload_arm`, ~30 s, in the background),
    shared by the tests that need them: the payload plant of
    tests/test_offset_free.py, the ideal controller of tests/test_robustness.py."""
    return background_job(request, "payload_arm_dir")


# A small study (robotmpc/experiments/study_file.py): six samples, short plans, three bisection steps.
SMALL_STUDY = """
[study]
name = "small"
description = "a small study for the tests"
samples = 6
seed = 11
controllers = ["lq", "lm", "lmt"]

[margin]
bisection_steps = 3

[trajectory]
q1_start = {uniform = [-1.0, -0.5]}
q2_start = {uniform = [0.3, 0.8]}
q1_end = {uniform = [0.5, 1.0]}
q2_end = {uniform = [-1.0, -0.5]}
duration = {uniform = [2.0, 3.0]}

[disturbance]
channel = {choice = ["state", "torque"]}
onset = {uniform = [0.0, 0.9]}
amplitude_factor = {uniform = [0.9, 1.6]}

[controller]
ml_factor = {log_uniform = [300.0, 3000.0]}
horizon = {choice = [2, 50]}
"""


@pytest.fixture(scope="session")
def small_study() -> str:
    """The text of a small study file (tests/test_study.py, tests/test_study_file.py)."""
    return SMALL_STUDY


@pytest.fixture(scope="session")
def small_file(tmp_path_factory, small_study):
    """`small_study` written to a file."""
    p = tmp_path_factory.mktemp("study") / "small.toml"
    p.write_text(small_study)
    return p


@pytest.fixture(scope="session")
def small_study_run(small_file, tmp_path_factory, arm):
    """The small study run once on one local worker: (its directory, its
    report). Read, or copied before a change, by tests/test_study.py and
    tests/test_resume.py; no test writes into it."""
    from robotmpc.experiments.study import run_study
    from robotmpc.experiments.study_file import load_study
    from robotmpc.runtime.executors import LocalExecutor

    out = tmp_path_factory.mktemp("small_study_run")
    with LocalExecutor(1) as ex:
        return out, run_study(load_study(small_file), out, ex, arm=arm, show_progress=False)


# A small margin map: the late onset, the state channel, two bisection steps.
SMALL_MAP = {"onsets": [3.2], "controllers": ("lm", "lmt"), "channels": ("state",), "bisection_steps": 2}


@pytest.fixture(scope="session")
def small_map_run(tmp_path_factory):
    """`SMALL_MAP` run once on one local worker: (its directory, the map).
    Read, or copied before a change, by tests/test_resume.py and
    tests/test_study.py; no test writes into it."""
    from robotmpc.experiments.margin_map import margin_map
    from robotmpc.runtime.executors import LocalExecutor

    out = tmp_path_factory.mktemp("small_map_run")
    with LocalExecutor(1) as ex:
        return out, margin_map(out, ex, **SMALL_MAP, show_progress=False)
