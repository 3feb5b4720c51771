"""`robotmpc reproduce` where MuJoCo is missing (issue 19, item 2).

MuJoCo is a dependency, so a plain install runs the whole job (the wheel
test runs it); a platform without MuJoCo's wheel still gets the paper's
runs and claims, and one line that says what was skipped and how to get it.
"""

from __future__ import annotations

import logging
import sys

from robotmpc.experiments.reproduce import reproduce


def test_reproduce_without_mujoco_runs_the_paper_and_says_what_it_skipped(tmp_path, monkeypatch, caplog):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    with caplog.at_level(logging.WARNING, logger="robotmpc"):
        res = reproduce(tmp_path, with_sweep=False, progress=False, with_robustness=True)
    assert "robustness" not in res
    assert "pip install mujoco" in res["robustness_skipped"]
    skipped = [r for r in caplog.records if "skipped" in r.getMessage()]
    assert len(skipped) == 1 and "MuJoCo" in skipped[0].getMessage()
    assert not (tmp_path / "robustness.json").exists()
    assert "Not run: the robustness study needs MuJoCo" in (tmp_path / "results.md").read_text()
    assert len(res["runs"]) == 6 and res["claims"]
