"""Study files and what a study samples (robotmpc/experiments/study_file.py), and the margin bisection (robotmpc/experiments/tasks.py).

Oracles: a synthetic threshold for the bisection, the quintic's own formula
and the arm's inverse dynamics for the sampled plans, and hand-written bad
files, each of which must be refused naming the file and the key.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from robotmpc.experiments.study_file import DEFAULT_STUDY, StudyError, draw_sample, load_study
from robotmpc.experiments.tasks import largest_rejected


# ------------------------------------------------------------------ bisection
@pytest.mark.parametrize("threshold", [0.0371, 0.29, 1.7, 5.0])
def test_the_bisection_brackets_a_known_threshold(threshold):
    calls = []

    def stable_at(a):
        calls.append(a)
        return a <= threshold

    r = largest_rejected(stable_at, start=0.1, cap=12.8, steps=8)
    lo, hi = r["bracket"]
    assert lo <= threshold < hi and r["margin"] == lo and not r["censored"]
    assert hi - lo <= max(0.1, threshold) / 2**8 * 2 + 1e-15
    assert r["runs"] == len(calls) and calls[0] == 0.0


def test_the_bisection_says_censored_and_void():
    assert largest_rejected(lambda a: True, 0.1, 0.8, 5) == {
        "margin": 0.8,
        "bracket": [0.8, None],
        "censored": True,
        "stable_at_zero": True,
        "runs": 5,
    }
    r = largest_rejected(lambda a: False, 0.1, 0.8, 5)
    assert r["margin"] == 0.0 and not r["stable_at_zero"] and r["runs"] == 1


# ------------------------------------------------------------------ sampling
def test_a_sample_depends_on_its_index_and_seed_only(small_file, arm):
    st = load_study(small_file)
    alone = draw_sample(st, 4, arm)
    in_order = [draw_sample(st, i, arm) for i in range(5)][4]
    assert alone == in_order
    assert draw_sample(st, 3, arm)["free"] != alone["free"]  # each index its own draw
    assert draw_sample(st.with_counts(seed=12), 4, arm)["free"] != alone["free"]
    f = alone["free"]
    assert -1.0 <= f["q1_start"] <= -0.5 and 2.0 <= f["duration"] <= 3.0 and f["horizon"] in (2, 50)
    assert 300.0 <= f["ml_factor"] <= 3000.0 and f["channel"] in ("state", "torque")


def test_every_sampled_plan_keeps_its_torques_inside_the_margin(small_file, arm):
    st = load_study(small_file)
    for i in range(6):
        sc = draw_sample(st, i, arm)["scenario"]
        q0, q1 = np.array(sc["trajectory"]["q_start"]), np.array(sc["trajectory"]["q_end"])
        t0, T = sc["trajectory"]["t_start"], sc["trajectory"]["duration"]
        # The quintic's own formula, worked here (not robotmpc.sim.trajectory's).
        for t in np.arange(t0, t0 + T, 0.01):
            s = (t - t0) / T
            pos = q0 + (q1 - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
            vel = (q1 - q0) * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
            acc = (q1 - q0) * (60 * s - 180 * s**2 + 120 * s**3) / T**2
            u = arm.inverse_dynamics(pos, vel, acc)
            assert np.all(np.abs(u) <= 0.8 * np.array([90.0, 15.0]) + 1e-9), (i, t, u)


def test_the_bundled_study_loads():
    st = load_study()
    assert st.source == str(DEFAULT_STUDY) and st.samples >= 100 and "mpc" in st.controllers


BAD = [
    ("[study]\nname='x'\nsamples=3\nbogus=1\n", r"unknown key 'bogus' in \[study\]"),
    ("[study]\nname='x'\nsamples=-3\n", r"\[study\] samples must be an integer >= 1"),
    (
        "[disturbance]\nchannel = {choice = []}\n",
        r"\[disturbance\] channel = \{choice = \.\.\.\} needs a non-empty list",
    ),
    (
        "[controller]\nml_factor = {uniform = [10.0, 1.0]}\n",
        r"\[controller\] ml_factor = \{uniform = \[10.0, 1.0\]\} is empty",
    ),
    ("[controller]\nml_factor = {gaussian = [10.0, 1.0]}\n", r"\[controller\] ml_factor must be a constant or one of"),
    ("[controller]\nwarp = 9\n", r"unknown key 'warp' in \[controller\]"),
    ("[controller]\nhorizon = {choice = [0, 5]}\n", r"a sampled scenario is not valid"),
    ("[disturbance]\nonset = 1.5\n", r"\[disturbance\] onset is a fraction"),
    ("[galaxy]\nx = 1\n", r"unknown section \[galaxy\]"),
]


@pytest.mark.parametrize("patch,message", BAD)
def test_a_bad_study_file_names_the_file_and_the_key(tmp_path, small_study, patch, message):
    import tomllib

    data = tomllib.loads(small_study)
    for section, table in tomllib.loads(patch).items():
        data.setdefault(section, {}).update(table)
    import tomli_w

    p = tmp_path / "bad.toml"
    p.write_text(tomli_w.dumps(data))
    with pytest.raises(StudyError, match=message) as info:
        load_study(p)
    assert str(p) in str(info.value)


def test_the_cli_turns_a_bad_study_file_into_one_line(tmp_path, small_study):
    p = tmp_path / "bad.toml"
    p.write_text(small_study.replace("samples = 6", "samples = -6"))
    proc = subprocess.run(
        [sys.executable, "-m", "robotmpc.cli", "study", str(p), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert str(p) in proc.stderr and "samples" in proc.stderr
