"""Inputs that set how much work a command is are bounded before any is done
(issue 19, item 3): the map's onset grid, a study's samples, tries and
bisection steps, a plant's delay, the arm's period and substeps, a run's
periods.

Each past its bound must raise `robotmpc.model.contract.InputError` naming the
argument and the bound, from the loading or task-building function, before
any model is built or run (the cases here are chosen so that the code before
this fix, which accepted them, still returns quickly instead of running).
"""

from __future__ import annotations

import pytest

from robotmpc.experiments import scenarios as scenarios_mod
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.margin_map import MAX_ONSETS, map_tasks, onset_grid
from robotmpc.experiments.scenario_schema import ScenarioError
from robotmpc.experiments.scenarios import MAX_SUBSTEPS, MIN_DT, load_scenario
from robotmpc.experiments.study_file import MAX_SAMPLES, MAX_TRIES, StudyError, load_study
from robotmpc.experiments.tasks import MAX_BISECTION_STEPS
from robotmpc.model.contract import InputError
from robotmpc.sim.plants import PlantSpec
from robotmpc.sim.plants.base import MAX_DELAY_PERIODS

LMT_LATE = (PAPER_SCENARIO_DIR / "lmt-late.toml").read_text()


def _refused(exc_info, argument: str, bound) -> None:
    exc = exc_info.value
    assert exc.argument == argument and exc.bound == bound, (exc.argument, exc.bound)
    assert str(bound) in str(exc) or f"{bound:g}" in str(exc)
    assert "\n" not in str(exc)


# ------------------------------------------------------------------ the map
def test_an_onset_grid_past_its_bound_is_refused_before_it_is_built():
    assert len(onset_grid(0.0, 99.99, 0.01, paper=False)) == MAX_ONSETS  # the bound itself is fine
    with pytest.raises(InputError) as e:
        onset_grid(0.0, 1000.0, 0.01)  # 100_001 onsets
    _refused(e, "onsets", MAX_ONSETS)
    for start, stop, step in ((0.5, 5.0, 1e-9), (0.5, float("inf"), 0.1), (0.0, 5.0, 5e-324)):
        with pytest.raises(InputError, match="MAX_ONSETS"):
            onset_grid(start, stop, step)


def test_map_tasks_bound_the_onsets_and_the_bisection_steps():
    with pytest.raises(InputError) as e:
        map_tasks([3.2] * (MAX_ONSETS + 1), controllers=("lm",), channels=("state",))
    _refused(e, "onsets", MAX_ONSETS)
    with pytest.raises(InputError) as e:
        map_tasks([3.2], controllers=("lm",), channels=("state",), bisection_steps=10**9)
    _refused(e, "bisection_steps", MAX_BISECTION_STEPS)
    assert len(map_tasks([3.2], ("lm",), ("state",), bisection_steps=MAX_BISECTION_STEPS)) == 1


def test_the_map_command_says_so_in_one_line(tmp_path, capsys):
    from robotmpc.cli import main

    with pytest.raises(InputError):  # first the function the command calls (fast on any code)
        onset_grid(0.0, 1000.0, 0.01)
    assert main(["map", "--out", str(tmp_path / "m"), "--onsets", "0.5:5.0:1e-9"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "MAX_ONSETS = 10000" in err and "onsets" in err
    assert not (tmp_path / "m").exists()  # nothing started


# ------------------------------------------------------------------ the study
def _study(tmp_path, text):
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


def test_a_study_of_too_many_samples_is_refused(small_file, small_study, tmp_path):
    st = load_study(small_file)
    assert st.with_counts(samples=MAX_SAMPLES).samples == MAX_SAMPLES
    with pytest.raises(InputError) as e:
        st.with_counts(samples=10**9)  # study --samples 1000000000
    _refused(e, "samples", MAX_SAMPLES)
    assert isinstance(e.value, StudyError) and "--samples" in str(e.value)
    with pytest.raises(StudyError, match=r"\[study\] samples must be <= 100000") as e:
        load_study(_study(tmp_path, small_study.replace("samples = 6", "samples = 1000000000")))
    _refused(e, "samples", MAX_SAMPLES)


@pytest.mark.parametrize(
    "section,line,argument,bound",
    [
        ("[trajectory]", "max_tries = 1000000000", "max_tries", MAX_TRIES),
        ("[margin]", "bisection_steps = 1000000000", "bisection_steps", MAX_BISECTION_STEPS),
        ("[plant]", "delay_periods = 1000000000000", "plant.delay_periods", MAX_DELAY_PERIODS),
        ("[plant]", "delay_periods = {choice = [0, 1000000000000]}", "plant.delay_periods", MAX_DELAY_PERIODS),
    ],
)
def test_a_study_file_past_a_bound_is_refused_at_load(small_study, tmp_path, section, line, argument, bound):
    text = small_study.replace("bisection_steps = 3\n", "") if "bisection" in line else small_study
    if section in text:
        text = text.replace(f"{section}\n", f"{section}\n{line}\n", 1)
    else:
        text += f"\n{section}\n{line}\n"
    with pytest.raises(StudyError) as e:
        load_study(_study(tmp_path, text))
    assert isinstance(e.value, InputError), e.value
    _refused(e, argument, bound)
    assert str(tmp_path / "study.toml") in str(e.value)


def test_a_study_on_a_base_with_a_tiny_period_is_refused(small_study, tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(LMT_LATE + "\n[arm]\ndt = 1e-9\n")
    text = small_study.replace(
        'controllers = ["lq", "lm", "lmt"]', f'controllers = ["lq", "lm", "lmt"]\nbase = "{base}"'
    )
    with pytest.raises(StudyError) as e:
        load_study(_study(tmp_path, text))
    assert isinstance(e.value, InputError)
    _refused(e, "arm.dt", MIN_DT)


# ------------------------------------------------------------------ scenario files
@pytest.mark.parametrize(
    "table,argument,bound",
    [
        ("[plant]\ndelay_periods = 1000000000000", "plant.delay_periods", MAX_DELAY_PERIODS),
        ("[arm]\ndt = 1e-9", "arm.dt", MIN_DT),
        ("[arm]\nsubsteps = 100000", "arm.substeps", MAX_SUBSTEPS),
        ("[arm]\nplant_substeps = 100000", "arm.plant_substeps", MAX_SUBSTEPS),
    ],
)
def test_a_scenario_past_a_bound_is_refused_at_load(tmp_path, capsys, table, argument, bound):
    path = tmp_path / "s.toml"
    path.write_text(LMT_LATE + "\n" + table + "\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert isinstance(e.value, InputError), e.value
    _refused(e, argument, bound)
    assert str(path) in str(e.value) and f"[{argument.split('.')[0]}]" in str(e.value)
    from robotmpc.cli import main

    assert main(["simulate", str(path)]) == 2  # robotmpc simulate: one line, nothing run
    out = capsys.readouterr()
    assert out.out == "" and out.err.count("\n") == 1 and argument.split(".")[1] in out.err


def test_the_bounds_themselves_are_accepted(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(LMT_LATE + f"\n[plant]\ndelay_periods = {MAX_DELAY_PERIODS}\n[arm]\ndt = {MIN_DT!r}\n")
    sc = load_scenario(path)
    assert sc.plant.delay_periods == MAX_DELAY_PERIODS and sc.arm.dt == MIN_DT
    assert PlantSpec(delay_periods=MAX_DELAY_PERIODS).delay_periods == MAX_DELAY_PERIODS
    with pytest.raises(InputError, match="plant.delay_periods must be <= MAX_DELAY_PERIODS"):
        PlantSpec(delay_periods=MAX_DELAY_PERIODS + 1)


# ------------------------------------------------------------------ one run
def test_a_run_of_too_many_periods_is_refused_before_it_starts(arm, la):
    from robotmpc.experiments.runs import make_controller
    from robotmpc.sim.simulation import MAX_PERIODS, ClosedLoop

    assert scenarios_mod.MAX_DURATION / MIN_DT <= MAX_PERIODS  # every scenario's run fits
    sc = load_scenario(PAPER_SCENARIO_DIR / "lmt-late.toml")
    ctrl = make_controller("lq", sc, arm, la)
    with pytest.raises(InputError) as e:
        ClosedLoop(arm, ctrl, sc.trajectory, sc.disturbance, duration=(MAX_PERIODS + 1000) * arm.dt)
    _refused(e, "duration", MAX_PERIODS)
