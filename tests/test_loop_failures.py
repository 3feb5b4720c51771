"""The closed loop fails cleanly: a named stop, never a traceback (issue 11).

The expected periods and reasons are worked out by hand from the documented
rules (robotmpc/sim/simulation.py, robotmpc/sim/supervisor.py): the state bounds of
robotmpc/model/contract.py (50 rad/s), the supervisor's 20 rad/s jump bound and
its 5 faults in a row.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from robotmpc.control import LMT, LQ
from robotmpc.experiments.runs import run_record, write_json
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.plants import ModelPlant, PlantSpec
from robotmpc.sim.simulation import MEASUREMENT_FAULT, simulate
from robotmpc.sim.supervisor import MeasurementSupervisor, SupervisorConfig

LATE = next(s for s in paper_scenarios() if s.name == "lmt-late")
T = 0.01


def _run(arm, la, disturbance, duration=1.5, plant=None, controller=None, supervisor=None):
    ctrl = controller or LMT(LATE.controller_config, arm=arm, linalg=la)
    return simulate(arm, ctrl, LATE.trajectory, disturbance, duration, LATE.stability, plant, supervisor)


def test_a_kick_that_throws_the_state_out_of_range_stops_the_run_with_the_reason(arm, la, tmp_path):
    # +40 rad/s per period from t = 0.5 s: past 50 rad/s after the second period.
    res = _run(arm, la, Disturbance("state", 0.5, 0.7, (0.0, 40.0, 0.0, 40.0)))
    s = res.summary
    assert s.verdict == "diverged" and not s.stable
    assert s.stop_reason.startswith("the state left the model's range at t = 0.52 s: |x[1]| = ")
    assert s.diverged_at == pytest.approx(0.52) and s.steps == 52
    rec = run_record(LATE, res)
    path = write_json(tmp_path / "run.json", rec)  # finite to the last number
    assert json.loads(path.read_text())["summary"]["stop_reason"] == s.stop_reason


def test_a_single_measurement_spike_is_held_through_and_the_run_goes_on(arm, la):
    spike = Disturbance("measurement", 1.0, 1.005, (0.0, 30.0, 0.0, 0.0))  # one period, k = 100
    res = _run(arm, la, spike, duration=2.5)
    ref = _run(arm, la, Disturbance(), duration=2.5)
    s = res.summary
    assert s.measurement_faults == 1 and s.stop_reason is None and s.steps == 250
    assert res.trace.status[100] == MEASUREMENT_FAULT
    assert [k for k, st in enumerate(res.trace.status) if st == MEASUREMENT_FAULT] == [100]
    # The held command is the nominal torque (inside the limits here), the controller not asked.
    np.testing.assert_array_equal(res.trace.u[100], res.trace.u_nominal[100])
    np.testing.assert_array_equal(res.trace.u[:100], ref.trace.u[:100])
    assert s.verdict == "stable"


def test_a_sensor_that_stays_wrong_stops_the_run_after_five_faults(arm, la):
    res = _run(arm, la, Disturbance("measurement", 1.0, 2.0, (0.0, 30.0, 0.0, 0.0)))
    s = res.summary
    # Faults at k = 100 .. 104; the fifth stops the run before period 104 runs.
    assert s.verdict == "diverged" and s.measurement_faults == 5 and s.steps == 104
    assert s.diverged_at == pytest.approx(1.04)
    assert s.stop_reason.startswith(
        "measurement supervisor: 5 consecutive faults, the last at t = 1.04 s: the "
        "measurement jumps from the model's prediction (|x[1] - predicted| = "
    )
    assert res.trace.status[100:104] == [MEASUREMENT_FAULT] * 4


class _GlitchyPlant(ModelPlant):
    """The arm's own plant whose sensor returns NaN or a huge value at given periods."""

    def __init__(self, arm, glitches):
        super().__init__(PlantSpec(), arm.params, arm=arm)
        self.glitches, self.k = glitches, 0

    def measure(self, x):
        v = self.glitches.get(self.k)
        self.k += 1
        if v is None:
            return x
        y = x.copy()
        y[1] = v
        return y


@pytest.mark.parametrize(
    "value, reason",
    [
        (np.nan, "the measurement is not finite"),
        (1e4, "the measurement is outside the state bounds (|x[1]| = 10000 > 50)"),
    ],
)
def test_nan_and_out_of_range_measurements_are_faults_not_errors(arm, la, value, reason):
    plant = _GlitchyPlant(arm, {k: value for k in range(60, 66)})
    res = _run(arm, la, Disturbance(), plant=plant)
    assert res.summary.steps == 64 and res.summary.stop_reason.endswith(reason)


def test_a_torque_beyond_the_model_stops_the_run_through_the_plant(arm, la):
    res = _run(arm, la, Disturbance("torque", 0.5, 0.6, (1e4, 0.0)))
    s = res.summary
    assert s.verdict == "diverged" and s.diverged_at == pytest.approx(0.51)
    assert s.stop_reason.startswith("the plant could not go on at t = 0.50 s: u is outside its bound")


def test_a_controller_that_cannot_go_on_stops_the_run(arm, la):
    class Failing(LQ):
        def compute(self, *a, **k):
            if len(self.seen) == 7:
                raise FloatingPointError("the arm's model overflowed")
            self.seen.append(1)
            return super().compute(*a, **k)

    ctrl = Failing(LATE.controller_config, arm=arm, linalg=la)
    ctrl.seen = []
    res = _run(arm, la, Disturbance(), controller=ctrl)
    assert res.summary.steps == 7 and res.summary.diverged_at == pytest.approx(0.07)
    assert res.summary.stop_reason == "the controller could not go on at t = 0.07 s: the arm's model overflowed"


def test_the_supervisor_config_is_checked_and_recorded(arm):
    with pytest.raises(ValueError, match=r"^supervisor.max_consecutive must be >= 1"):
        SupervisorConfig(max_consecutive=0)
    with pytest.raises(ValueError, match=r"^supervisor.jump_bound must be positive"):
        SupervisorConfig(jump_bound=(0.25, 0.0, 0.25, 20.0))
    sup = MeasurementSupervisor(arm, SupervisorConfig(max_consecutive=2))
    sup.reset(np.zeros(4))
    assert sup.check(np.zeros(4)) is None
    assert not sup.reject() and sup.reject()  # the second in a row stops
    assert SupervisorConfig().to_dict()["max_consecutive"] == 5


def test_the_cli_reports_a_diverged_run_and_writes_its_record(tmp_path):
    from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR

    text = (PAPER_SCENARIO_DIR / "lmt-late.toml").read_text()
    assert "amplitude = [0.0, 0.32, 0.0, 0.32]" in text
    path = tmp_path / "kick.toml"
    path.write_text(text.replace("amplitude = [0.0, 0.32, 0.0, 0.32]", "amplitude = [0.0, 40.0, 0.0, 40.0]"))
    out = tmp_path / "run.json"
    proc = subprocess.run(
        [sys.executable, "-m", "robotmpc.cli", "simulate", str(path), "--out", str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    rec = json.loads(out.read_text())
    assert rec["summary"]["verdict"] == "diverged"
    assert rec["summary"]["stop_reason"].startswith("the state left the model's range")


def test_a_scenario_file_sets_the_supervisor_and_the_deadline(arm, tmp_path):
    """[supervisor] and [controller] deadline_us reach the loop and the run record."""
    from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
    from robotmpc.experiments.runs import run_record, run_scenario
    from robotmpc.experiments.scenario_schema import ScenarioError
    from robotmpc.experiments.scenarios import load_scenario

    text = (PAPER_SCENARIO_DIR / "lmt-late.toml").read_text()
    text = text.replace('[disturbance]\nchannel = "state"', '[disturbance]\nchannel = "measurement"')
    assert 'channel = "measurement"' in text
    text = text.replace("amplitude = [0.0, 0.32, 0.0, 0.32]", "amplitude = [0.0, 30.0, 0.0, 0.0]")
    f = tmp_path / "s.toml"
    f.write_text(text + "\n[supervisor]\nmax_consecutive = 2\njump_bound = [0.25, 20.0, 0.25, 20.0]\n")
    sc = load_scenario(f)
    assert sc.supervisor.max_consecutive == 2
    res = run_scenario(sc, arm)
    # The window opens at t = 3.2 s: faults at k = 320, 321; the second stops the run before period 321.
    assert res.summary.measurement_faults == 2 and res.summary.steps == 321
    assert res.summary.stop_reason.startswith("measurement supervisor: 2 consecutive faults")
    rec = run_record(sc, res)
    assert rec["config"]["supervisor"]["max_consecutive"] == 2 and rec["config"]["deadline_us"] == 1000.0
    f.write_text(text + "\n[supervisor]\nmax_consecutive = 0\n")
    with pytest.raises(ScenarioError, match=r"\[supervisor\] supervisor.max_consecutive must be >= 1"):
        load_scenario(f)
    f.write_text(text.replace('policy = "saturate"', 'policy = "saturate"\ndeadline_us = 50.0'))
    with pytest.raises(ScenarioError, match=r"\[controller\] deadline_us must be >= 150"):
        load_scenario(f)
