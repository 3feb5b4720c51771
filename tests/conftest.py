"""Shared fixtures: the compiled paper arm and its in-process CasADi twin."""

from __future__ import annotations

import numpy as np
import pytest

from robotmpc import Arm, ArmParams
from robotmpc.control import CycleLinearAlgebra
from robotmpc.model.symbolic import build_functions


@pytest.fixture(scope="session")
def params() -> ArmParams:
    return ArmParams()


@pytest.fixture(scope="session")
def arm(params) -> Arm:
    return Arm(params)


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


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory):
    """`robotmpc reproduce` with the sweep (the robustness study has its own
    tests), run once for the session: (output directory, results dict). About 20 s."""
    from robotmpc.experiments.reproduce import reproduce

    out = tmp_path_factory.mktemp("results")
    return out, reproduce(out, with_sweep=True, progress=False, with_robustness=False)


@pytest.fixture(scope="session")
def payload_arm_dir(params, tmp_path_factory):
    """A directory holding the compiled arm with a 1 kg payload lumped into
    link 2 (one real build, ~4 s, shared by the tests that need it)."""
    from robotmpc.build.codegen import build_arm
    from robotmpc.sim.plants import lumped_payload

    directory = tmp_path_factory.mktemp("payload_arm")
    build_arm(lumped_payload(params, 1.0), directory=directory)
    return directory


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
