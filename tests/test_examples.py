"""The examples/ folder runs, and the docs include every file of it.

Each script of examples/ runs as a user would run it: a subprocess of this
interpreter, from an empty working directory, with a timeout; an error or a
failed assertion inside the script fails its test. The C example is compiled
against the generated header and library and its commands compared with the
Python controller's; the scenario file goes through the command line. The
last test reads the docs' ``literalinclude`` directives, so that an example
no page shows (or a page showing a file that is gone) fails here.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DOCS = ROOT / "docs"
SCRIPTS = sorted(EXAMPLES.glob("*.py"))
# Seconds: a first use may build generated C (the URDF example's cycle takes ~25 s on two shared cores).
TIMEOUT = 300


def _run(args, cwd: Path, timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONHASHSEED": "0"}
    proc = subprocess.run(
        [str(a) for a in args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )
    assert proc.returncode == 0, (
        f"{' '.join(map(str, args))} exited with {proc.returncode}:\n"
        f"--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-5000:]}"
    )
    return proc


def test_the_examples_folder_has_the_tutorials_scripts():
    names = {p.name for p in SCRIPTS}
    assert {"quickstart.py", "own_loop.py", "own_robot.py", "scenario_plant.py", "study_dask.py"} <= names


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_example_script_runs(script, tmp_path):
    if script.name == "study_dask.py" and importlib.util.find_spec("distributed") is None:
        pytest.skip("needs dask.distributed (pip install '.[dask]')")
    out = _run([sys.executable, script], tmp_path).stdout
    assert out.strip(), f"{script.name} printed nothing"


def test_the_scenario_file_runs_through_the_command_line(tmp_path):
    out = _run([sys.executable, "-m", "robotmpc", "simulate", EXAMPLES / "scenario_plant.toml"], tmp_path).stdout
    assert "payload-offset-free" in out and "stable" in out


# The inputs main.c holds: a measured state, its deviation from the plan, the last torque, the window.
C_X, C_DX, C_U_PREV = [0.3, 0.0, -0.4, 0.0], [0.3, 2.0, 0.3, 2.0], [35.0, 9.0]
C_LINE = re.compile(r"cycle (\d+) code (\d+) status (\d+) alpha (\S+) beta (\S+) du (\S+) (\S+)")


def test_the_c_example_compiles_and_gives_the_python_controllers_commands(tmp_path):
    from robotmpc import LMT, Arm, ControllerConfig

    build = _run([sys.executable, EXAMPLES / "c_cycle" / "build.py"], tmp_path)
    assert "warning" not in build.stderr.lower(), build.stderr
    rows = [C_LINE.fullmatch(line) for line in _run([tmp_path / "cycle_example"], tmp_path).stdout.splitlines()]
    assert len(rows) == 5 and all(rows), rows
    ctrl = LMT(ControllerConfig(), arm=Arm())
    assert ctrl.backend == "c"
    u_prev, U = np.array(C_U_PREV), np.tile(C_U_PREV, (50, 1))
    codes = {"optimal-unconstrained": 0, "optimal-constrained": 0}  # RMPC_OK; the recoveries: RMPC_RECOVERED
    statuses = [  # rmpc_status, in the C header's order
        "optimal-unconstrained",
        "optimal-constrained",
        "infeasible-recovered",
        "solver-failed-recovered",
        "deadline-fallback",
        "rollout-ranked",
    ]
    for m in rows:
        res = ctrl.compute(C_DX, U, x=C_X, u_prev=u_prev)
        du_c = np.array([float(m[6]), float(m[7])])
        np.testing.assert_allclose(du_c, res.du, rtol=0, atol=1e-12, err_msg=f"cycle {m[1]}")
        assert abs(float(m[4]) - res.alpha) <= 1e-12 and abs(float(m[5]) - res.beta) <= 1e-12
        assert statuses[int(m[3])] == res.status.value
        assert int(m[2]) == codes.get(res.status.value, 2)
        u_prev = res.u
    assert {statuses[int(m[3])] for m in rows} >= {"optimal-constrained", "infeasible-recovered"}


_INCLUDE = re.compile(r"^(?:```|:::)\{(?:literalinclude|include)\}\s+(\S+)", re.MULTILINE)


def _included() -> dict[Path, list[Path]]:
    """Each file a docs page includes -> the pages that include it."""
    out: dict[Path, list[Path]] = {}
    for page in DOCS.rglob("*.md"):
        for target in _INCLUDE.findall(page.read_text()):
            base = DOCS if target.startswith("/") else page.parent  # Sphinx: "/" is the source directory
            out.setdefault((base / target.lstrip("/")).resolve(), []).append(page)
    return out


def test_every_example_file_is_included_by_a_docs_page():
    included = _included()
    files = [p.resolve() for p in EXAMPLES.rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    missing = [str(p.relative_to(ROOT)) for p in files if p not in included]
    assert not missing, f"examples no docs page includes (literalinclude them): {missing}"
    gone = {
        str(p.relative_to(ROOT)): [str(q.relative_to(ROOT)) for q in pages]
        for p, pages in included.items()
        if p.is_relative_to(EXAMPLES) and not p.exists()
    }
    assert not gone, f"docs pages include examples that do not exist: {gone}"
