"""The stress benchmark (robotmpc/bench/stress.py), a short run: its JSON and its zeros.

The counts are checked against what the injected cases must give (every
fault handled, no escaped exception, no poisoned twin); a real bug in the
loop, the contract or the solver health shows up here as a nonzero count.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from robotmpc.bench import stress


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("stress") / "stress.json"
    proc = subprocess.run(
        [sys.executable, "-m", "robotmpc.cli", "stress", "--cycles", "6000", "--seed", "3", "--json", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "non_finite_commands: 0" in proc.stdout
    # OSQP printed nothing into the loop (it prints "ERROR in ..." and "... not quasidefinite" when fed bad data).
    printed = proc.stdout + proc.stderr
    assert "ERROR" not in printed and "quasidefinite" not in printed, printed[:2000]
    return json.loads(out.read_text())


def test_the_report_has_the_schema_and_its_keys(report):
    assert report["schema"] == "robotmpc.stress/1" and report["seed"] == 3 and report["cycles"] >= 6000
    assert set(report["faults"]) == set(stress.FAULTS)
    for key in (
        "non_finite_commands",
        "exceptions_escaped",
        "poisoned_controllers",
        "infeasible_claimed_feasible",
        "lost_records",
        "deadline_fallbacks",
    ):
        assert isinstance(report[key], int)
    for policy in ("saturate", "soft"):
        c = report["cycle_us"][policy]
        assert c["calls"] > 0 and 0 < c["p50"] <= c["p99"] <= c["max"]
    by = report["deadline_fallbacks_by_policy"]
    assert set(by) <= {"saturate", "soft"} and sum(by.values()) == report["deadline_fallbacks"]


def test_nothing_escapes_and_every_fault_is_handled(report):
    assert report["exceptions_escaped"] == 0, report["escaped"]
    for key in ("non_finite_commands", "poisoned_controllers", "infeasible_claimed_feasible", "lost_records"):
        assert report[key] == 0, key
    for kind, c in report["faults"].items():
        assert c["injected"] > 0 and c["handled"] == c["injected"], (kind, c)
    assert report["python_pipeline_runs"] > 0 and report["runs"] > report["python_pipeline_runs"]  # both backends
    assert report["stopped_runs"] > 0  # amplitudes past divergence were flown, and stopped cleanly


def test_the_same_seed_gives_the_same_cases():
    a = [stress.random_case(np.random.default_rng(9)) for _ in range(3)]
    b = [stress.random_case(np.random.default_rng(9)) for _ in range(3)]
    assert a == b and a[0] != stress.random_case(np.random.default_rng(10))


def test_a_bad_cycle_count_is_one_line_and_exit_2(capsys):
    assert stress.main(["--cycles", "0"]) == 2
    assert capsys.readouterr().err.startswith("robotmpc stress: error: cycles must be a positive integer")
