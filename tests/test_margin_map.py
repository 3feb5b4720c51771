"""The margin map (robotmpc/experiments/margin_map.py) against the paper sweep's pinned limits.

The sweep (robotmpc/experiments/sweep.py, pinned in tests/pinned/paper.toml) brackets
each controller's stability boundary on the paper's two windows with its own
grid and bisection; the map, at the same onsets, must bracket the same
boundary.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from robotmpc.experiments.margin_map import map_tasks, margin_map, onset_grid
from robotmpc.runtime.executors import LocalExecutor

PINNED = tomllib.loads((Path(__file__).parent / "pinned" / "paper.toml").read_text())
# The small map every test here reads: the paper's two onsets, the state channel.
SMALL_MAP = {"onsets": [0.75, 3.2], "controllers": ("lq", "lm", "lmt"), "channels": ("state",), "bisection_steps": 7}


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("map")
    with LocalExecutor(2) as ex:
        m = margin_map(out, ex, **SMALL_MAP, show_progress=False)
    return out, m


@pytest.mark.parametrize("window,onset", [("early", 0.75), ("late", 3.2)])
@pytest.mark.parametrize("ctrl", ["lq", "lm", "lmt"])
def test_the_map_brackets_the_sweeps_pinned_boundary(small_map, window, onset, ctrl):
    _, m = small_map
    e = m["channels"]["state"]
    i = m["onsets"].index(onset)
    lo, hi = e["brackets"][ctrl][i]
    pinned = PINNED["sweep"][window][ctrl]
    assert lo < pinned["unstable_at"] and hi > pinned["limit"], (lo, hi, pinned)
    assert e["margins"][ctrl][i] == lo and hi - lo < 0.01


def test_the_map_files_and_the_difference(small_map):
    out, m = small_map
    on_disk = json.loads((out / "map.json").read_text())
    assert on_disk["schema"] == "robotmpc.map/1" and on_disk["onsets"] == [0.75, 3.2]
    e = on_disk["channels"]["state"]
    assert e["lmt_minus_lm"] == [b - a for a, b in zip(e["margins"]["lm"], e["margins"]["lmt"])]
    assert (out / "map.png").stat().st_size > 10_000
    md = (out / "map.md").read_text()
    assert "| 0.75 (early) |" in md and "| 3.20 (late) |" in md
    assert len(list((out / "tasks").glob("*.json"))) == 6


def test_a_resumed_map_reruns_nothing_and_gives_the_same_map(small_map):
    out, m = small_map
    with LocalExecutor(1) as ex:
        again = margin_map(out, ex, **SMALL_MAP, resume=True, show_progress=False)
    assert again["run_info"]["tasks_run_now"] == 0
    assert again["channels"] == m["channels"]


def test_the_cli_map_runs_the_torque_channel_and_the_mpc(tmp_path):
    out = tmp_path / "m"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "robotmpc.cli",
            "map",
            "--out",
            str(out),
            "--onsets",
            "3.2:3.2:0.1",
            "--controllers",
            "lmt,mpc",
            "--channels",
            "torque",
            "--bisection-steps",
            "2",
            "--workers",
            "2",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "map.json").read_text())
    e = m["channels"]["torque"]
    assert e["shape"] == [90.0, 15.0] and set(e["margins"]) == {"lmt", "mpc"}
    assert all(v > 0 for v in e["margins"]["lmt"] + e["margins"]["mpc"])
    assert "map.json" in proc.stdout


def test_the_onset_grid_and_bad_options():
    assert onset_grid(0.5, 5.0, 0.1)[:4] == [0.5, 0.6, 0.7, 0.75] and onset_grid(0.5, 5.0, 0.1)[-1] == 5.0
    assert len(onset_grid(0.5, 5.0, 0.1)) == 47  # 46 on the grid, and the paper's early onset
    assert len(onset_grid(0.5, 5.0, 0.1, paper=False)) == 46 and onset_grid(1.0, 2.0, 0.5) == [1.0, 1.5, 2.0]
    with pytest.raises(ValueError, match="onsets need"):
        onset_grid(1.0, 0.5, 0.1)
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        map_tasks([1.0], controllers=("pid",))
    with pytest.raises(ValueError, match="before the motion starts"):
        map_tasks([0.1])
    proc = subprocess.run(
        [sys.executable, "-m", "robotmpc.cli", "map", "--out", "x", "--onsets", "1:2"], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "START:STOP:STEP" in proc.stderr
