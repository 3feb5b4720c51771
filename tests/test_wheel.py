"""A real wheel, installed into a fresh virtual environment, run outside the checkout.

`pip wheel` builds it from this tree; a new venv installs it (and its
dependencies, MuJoCo among them, and no extra); from an empty directory,
with no checkout on sys.path and a temporary user cache, `robotmpc
reproduce --no-sweep --no-robustness` builds the generated C on first use
and reproduces the pinned paper runs, and a scenario on the MuJoCo plant
runs from the same plain install (issue 19: the robustness study of
`reproduce` stopped there with an ImportError; the study itself is tested
in-process, tests/test_robustness.py, and its C builds would double this
test's 5 minutes).
A package-data entry missing from pyproject.toml fails here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PINNED = tomllib.loads((ROOT / "tests" / "pinned" / "paper.toml").read_text())


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(out), str(ROOT)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (path,) = out.glob("robotmpc-*.whl")
    return path


def test_the_wheel_carries_the_data_and_the_generator_but_no_objects(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for stem in ("lq-late", "lmt-early"):
        assert f"robotmpc/experiments/scenario_files/{stem}.toml" in names
    assert "robotmpc/experiments/study_files/free-choices.toml" in names
    for src in ("cycle.c", "entry.c", "cycle_internal.h", "qp_polish.c"):
        assert f"robotmpc/build/csrc/{src}" in names
    assert "robotmpc/build/codegen.py" in names and "robotmpc/build/locate.py" in names
    assert not [n for n in names if n.endswith(".so") or n.startswith("generated/")]


def test_the_installed_wheel_reproduces_the_paper_from_an_empty_directory(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    proc = subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(wheel)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    work = tmp_path / "empty"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("ROBOTMPC_GENERATED_DIR", "PYTHONPATH", "VIRTUAL_ENV")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    where = subprocess.run(
        [
            str(py),
            "-c",
            "import robotmpc, robotmpc.build.locate as l; print(robotmpc.__file__); "
            "print(l.checkout_root()); print(l.generated_directory()[1])",
        ],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
    )
    assert where.returncode == 0, where.stderr
    file, root, origin = where.stdout.splitlines()
    assert str(env_dir) in file and root == "None" and origin == "user cache"
    proc = subprocess.run(
        [str(env_dir / "bin" / "robotmpc"), "reproduce", "--no-sweep", "--no-robustness", "--out", "results"],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "built the arm's model into" in proc.stderr and "(user cache)" in proc.stderr  # first use, logged
    results = json.loads((work / "results" / "results.json").read_text())
    for run in results["runs"]:
        pinned = PINNED["scenarios"][run["scenario"]]
        assert run["summary"]["verdict"] == pinned["verdict"]
        assert run["summary"]["J"] == pytest.approx(pinned["J"], rel=1e-6)
    assert (work / "results" / "results.md").is_file()
    # The MuJoCo plant, from the plain install: lmt-late with [plant] engine = "mujoco".
    late = (ROOT / "robotmpc" / "experiments" / "scenario_files" / "lmt-late.toml").read_text()
    (work / "mujoco.toml").write_text(late.replace("[controller]", '[plant]\nengine = "mujoco"\n\n[controller]', 1))
    proc = subprocess.run(
        [str(env_dir / "bin" / "robotmpc"), "simulate", "mujoco.toml", "--out", "mujoco.json"],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    record = json.loads((work / "mujoco.json").read_text())
    assert record["config"]["plant"]["engine"] == "mujoco" and record["summary"]["verdict"] == "stable"
    assert not list(work.rglob("MUJOCO_LOG.TXT"))
    assert list((tmp_path / "cache" / "robotmpc").glob("*/lib*.so"))
