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

Every step runs in subprocesses and needs nothing of the rest of the suite,
so the whole sequence (`install_and_run`) runs in the background from the
session's start (tests/conftest.py, `in_background`); each step's outcome
is recorded and the tests below check them in order, as the steps ran.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest
from conftest import background_job, in_background

ROOT = Path(__file__).resolve().parents[1]
PINNED = tomllib.loads((ROOT / "tests" / "pinned" / "paper.toml").read_text())


def _run(argv, **kwargs) -> dict:
    """One step: its command's return code and output (JSON, for the tests)."""
    proc = subprocess.run([str(a) for a in argv], capture_output=True, text=True, **kwargs)
    return {"returncode": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr}


def install_and_run(d: Path) -> None:
    """Build the wheel, install it into a fresh venv and run it from an empty
    directory; ``d/steps.json`` records every step up to the first that failed."""
    steps = {}

    def record(name, step):
        steps[name] = step
        (d / "steps.json").write_text(json.dumps(steps))
        return step["returncode"] == 0

    out = d / "wheel"
    out.mkdir()
    if not record("wheel", _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", out, ROOT])):
        return
    (path,) = out.glob("robotmpc-*.whl")
    env_dir = d / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    # Every step runs without the caller's PYTHONPATH: a PYTHONPATH holding the tree (as the
    # mutation runner's copies set it) has the wheel's build's egg-info on it, and pip took
    # robotmpc for installed and installed nothing.
    env = {k: v for k, v in os.environ.items() if k not in ("ROBOTMPC_GENERATED_DIR", "PYTHONPATH", "VIRTUAL_ENV")}
    env["XDG_CACHE_HOME"] = str(d / "cache")
    if not record("install", _run([py, "-m", "pip", "install", "--quiet", path], env=env)):
        return
    work = d / "empty"
    work.mkdir()
    where = [
        py,
        "-c",
        "import robotmpc, robotmpc.native.locate as l; print(robotmpc.__file__); "
        "print(l.checkout_root()); print(l.generated_directory()[1])",
    ]
    if not record("where", _run(where, cwd=work, env=env)):
        return
    reproduce = [env_dir / "bin" / "robotmpc", "reproduce", "--no-sweep", "--no-robustness", "--out", "results"]
    if not record("reproduce", _run(reproduce, cwd=work, env=env, timeout=900)):
        return
    # The MuJoCo plant, from the plain install: lmt-late with [plant] engine = "mujoco".
    late = (ROOT / "robotmpc" / "experiments" / "scenario_files" / "lmt-late.toml").read_text()
    (work / "mujoco.toml").write_text(late.replace("[controller]", '[plant]\nengine = "mujoco"\n\n[controller]', 1))
    simulate = [env_dir / "bin" / "robotmpc", "simulate", "mujoco.toml", "--out", "mujoco.json"]
    if not record("simulate", _run(simulate, cwd=work, env=env, timeout=300)):
        return
    # Any robot from a plain install: the bundled ones listed, the Panda run on the C backend.
    if not record("robots", _run([env_dir / "bin" / "robotmpc", "robots", "--json"], cwd=work, env=env)):
        return
    # On the checkout's generated/ (make codegen built the Panda's model and cycle; the installed
    # package's description hash is the checkout's, so they load): the first-use build is shown
    # above for the paper arm and in tests/test_robots.py for a URDF, and the Panda's costs ~35 s.
    panda = [env_dir / "bin" / "robotmpc", "simulate", "panda-lmt-late", "--out", "panda.json"]
    generated = {**env, "ROBOTMPC_GENERATED_DIR": str(ROOT / "generated")}
    record("panda", _run(panda, cwd=work, env=generated, timeout=600))


in_background("installed", __name__, "install_and_run", niceness=15)


@pytest.fixture(scope="module")
def installed(request) -> tuple[Path, dict]:
    """The directory of `install_and_run` and its steps."""
    d = background_job(request, "installed")
    return d, json.loads((d / "steps.json").read_text())


@pytest.fixture(scope="module")
def wheel(installed) -> Path:
    d, steps = installed
    proc = steps["wheel"]
    assert proc["returncode"] == 0, proc["stdout"] + proc["stderr"]
    (path,) = (d / "wheel").glob("robotmpc-*.whl")
    return path


def test_the_wheel_carries_the_data_and_the_generator_but_no_objects(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for stem in ("lq-late", "lmt-early"):
        assert f"robotmpc/experiments/scenario_files/{stem}.toml" in names
    assert "robotmpc/experiments/study_files/free-choices.toml" in names
    for src in ("cycle.c", "entry.c", "cycle_internal.h", "qp_polish.c"):
        assert f"robotmpc/native/csrc/{src}" in names
    assert "robotmpc/native/model_codegen.py" in names and "robotmpc/native/locate.py" in names
    assert not [n for n in names if n.endswith(".so") or n.startswith("generated/")]


def test_the_installed_wheel_reproduces_the_paper_from_an_empty_directory(wheel, installed):
    d, steps = installed
    env_dir, work = d / "venv", d / "empty"
    proc = steps["install"]
    assert proc["returncode"] == 0, proc["stdout"] + proc["stderr"]
    where = steps["where"]
    assert where["returncode"] == 0, where["stderr"]
    file, root, origin = where["stdout"].splitlines()
    assert str(env_dir) in file and root == "None" and origin == "user cache"
    proc = steps["reproduce"]
    assert proc["returncode"] == 0, proc["stdout"] + proc["stderr"]
    # first use: said before the build, logged after it with where it went
    assert re.search(r"building the arm's model \(the paper arm\) into .* \(user cache\): about \d+ s", proc["stderr"])
    assert re.search(r"built the arm's model \(the paper arm\) into .* \(user cache\) in [0-9.]+ s", proc["stderr"])
    results = json.loads((work / "results" / "results.json").read_text())
    for run in results["runs"]:
        pinned = PINNED["scenarios"][run["scenario"]]
        assert run["summary"]["verdict"] == pinned["verdict"]
        assert run["summary"]["J"] == pytest.approx(pinned["J"], rel=1e-6)
    assert (work / "results" / "results.md").is_file()
    # The MuJoCo plant, from the plain install: lmt-late with [plant] engine = "mujoco" (install_and_run).
    proc = steps["simulate"]
    assert proc["returncode"] == 0, proc["stdout"] + proc["stderr"]
    record = json.loads((work / "mujoco.json").read_text())
    assert record["config"]["plant"]["engine"] == "mujoco" and record["summary"]["verdict"] == "stable"
    assert not list(work.rglob("MUJOCO_LOG.TXT"))
    assert list((d / "cache" / "robotmpc").glob("*/lib*.so"))


def test_the_installed_wheel_lists_the_robots_and_runs_the_panda_on_the_c_backend(wheel, installed):
    d, steps = installed
    names = zipfile.ZipFile(wheel).namelist()
    for f in ("paper.urdf", "panda.urdf", "ur5.urdf", "LICENSE-panda-Apache-2.0.txt"):
        assert f"robotmpc/robots/data/{f}" in names
    proc = steps["robots"]
    assert proc["returncode"] == 0, proc["stdout"] + proc["stderr"]
    listed = {r["name"]: r["dof"] for r in json.loads(proc["stdout"])["robots"]}
    assert listed == {"paper": 2, "panda": 7, "ur5": 6}
    proc = steps["panda"]
    assert proc["returncode"] == 0, proc["stdout"] + proc["stderr"]
    assert "built" not in proc["stderr"]  # loaded from make codegen's build, nothing rebuilt
    record = json.loads((d / "empty" / "panda.json").read_text())
    assert record["config"]["backend"] == "c" and record["robot"] == "panda"
    assert record["summary"]["verdict"] == "stable" and len(record["joints"]) == 7
