"""Where generated code is found, and its build on first use (robotmpc/native/locate.py).

The builds here are real (gcc, the arm's model: a few seconds each); the
cache is a temporary directory (XDG_CACHE_HOME), and "not a checkout" is
simulated by replacing `checkout_root`, since the tests themselves run from
one. The installed-wheel test (tests/test_wheel.py) runs the same path with
no checkout at all.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

from robotmpc import Arm, GeneratedCodeError
from robotmpc.model.params import ArmParams
from robotmpc.native import locate, paths
from robotmpc.native.manifest import NotBuiltError
from robotmpc.native.model_codegen import arm_prefix


@pytest.fixture
def no_checkout(tmp_path, monkeypatch):
    """robotmpc as if installed: no checkout, the user cache in tmp_path."""
    monkeypatch.setattr(paths, "checkout_root", lambda: None)
    monkeypatch.delenv("ROBOTMPC_GENERATED_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache" / "robotmpc" / locate.cache_key()


def test_the_resolution_order(tmp_path, monkeypatch, no_checkout):
    assert locate.generated_directory(tmp_path / "a") == (tmp_path / "a", "argument")
    assert locate.generated_directory(None) == (no_checkout, "user cache")
    monkeypatch.setenv("ROBOTMPC_GENERATED_DIR", str(tmp_path / "env"))
    assert locate.generated_directory(None) == (tmp_path / "env", "environment")
    assert locate.generated_directory(tmp_path / "a")[1] == "argument"
    monkeypatch.delenv("ROBOTMPC_GENERATED_DIR")
    monkeypatch.setattr(paths, "checkout_root", lambda: tmp_path / "repo")
    assert locate.generated_directory(None) == (tmp_path / "repo" / "generated", "checkout")


def test_the_cache_key_names_one_description():
    key = locate.cache_key()
    assert len(key) == 16 and int(key, 16) >= 0 and key == locate.cache_key()
    root = Path(__file__).resolve().parents[1]
    assert locate.checkout_root() == root  # the tests run from the checkout


def test_first_use_builds_into_the_cache_once_and_logs_it(no_checkout, caplog):
    params = ArmParams(m2=4.7)  # not the paper's: nothing else shares this build
    with caplog.at_level(logging.WARNING, logger="robotmpc"):
        arm = Arm(params)
    lines = [r.getMessage() for r in caplog.records if "built the arm's model" in r.getMessage()]
    assert len(lines) == 1 and str(no_checkout) in lines[0] and "(user cache)" in lines[0]
    assert "first use: no build was there" in lines[0] and " s (first use" in lines[0]
    assert (no_checkout / f"lib{arm_prefix(params)}.so").is_file()
    # The model really is this arm: gravity torque at rest, worked by hand (uniform rods).
    q = [0.3, -0.2]
    g, m1, m2, l1, lc1, lc2 = 9.81, 5.0, 4.7, 0.43, 0.215, 0.215
    import math

    tau2 = m2 * g * lc2 * math.cos(q[0] + q[1])
    tau1 = (m1 * lc1 + m2 * l1) * g * math.cos(q[0]) + tau2
    assert arm.inverse_dynamics(q, [0.0, 0.0], [0.0, 0.0]) == pytest.approx([tau1, tau2], rel=1e-12)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="robotmpc"):
        Arm(params)
    assert not caplog.records  # built once: the second load finds it


def test_a_stale_object_is_refused_under_never_and_rebuilt_under_auto(no_checkout, caplog):
    from robotmpc.native.model_codegen import build_arm

    params = ArmParams(m2=4.8)
    build_arm(params, directory=no_checkout)  # built, not loaded: this process must not map the file we edit
    lib = no_checkout / f"lib{arm_prefix(params)}.so"
    lib.write_bytes(lib.read_bytes() + b"\0")  # rebuilt by someone else, or half-written
    with pytest.raises(GeneratedCodeError, match="does not match the manifest"):
        Arm(params, build="never")
    with caplog.at_level(logging.WARNING, logger="robotmpc"):
        arm = Arm(params)
    assert any("the build there was refused" in r.getMessage() for r in caplog.records)
    entry = json.loads((no_checkout / "manifest.json").read_text())["libraries"][arm.prefix]
    assert entry["library_sha256"] == __import__("hashlib").sha256(lib.read_bytes()).hexdigest()


def test_never_refuses_a_missing_build(tmp_path):
    with pytest.raises(NotBuiltError, match="manifest.json missing"):
        Arm(directory=tmp_path / "empty", build="never")
    assert not (tmp_path / "empty").exists()  # nothing written either
    with pytest.raises(ValueError, match="build must be one of"):
        Arm(build="sometimes")


def test_a_missing_compiler_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(locate.BuildError, match="looked for 'no-such-cc' on PATH"):
        Arm(ArmParams(m2=4.9), directory=tmp_path / "d")


RACER = """
import logging, sys
logging.basicConfig(level=logging.WARNING, format="%(message)s")
from robotmpc import Arm, ArmParams
arm = Arm(ArmParams(m2=5.1), directory=sys.argv[1])
print(arm.inverse_dynamics([0.3, -0.2], [0.0, 0.0], [0.0, 0.0]).tolist())
"""


def test_two_processes_racing_build_once_and_both_load(tmp_path):
    d = tmp_path / "race"
    env = {k: v for k, v in os.environ.items() if k != "ROBOTMPC_GENERATED_DIR"}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", RACER, str(d)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert outs[0][0] == outs[1][0]  # the same model in both
    built = [err for _, err in outs if "built the arm's model" in err]
    assert len(built) == 1, outs  # one build: the other process waited on the lock and loaded it
    assert len(list(d.glob("lib*.so"))) == 1
