"""Bad input and stale or foreign generated code fail loudly, never silently."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from robotmpc import Arm, ArmParams, GeneratedCodeError
from robotmpc import codegen

X = np.array([0.3, 0.1, 0.2, -0.1])
U = np.array([1.0, 2.0])


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((4, 1)), np.zeros(5), 0.0, [1, 2, 3, 4, 5]])
def test_wrong_state_shape(arm, bad):
    with pytest.raises(ValueError, match="shape"):
        arm.step(bad, U)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", ["x", "u"])
def test_non_finite_inputs(arm, value, where):
    x, u = X.copy(), U.copy()
    (x if where == "x" else u)[1] = value
    for call in (arm.step, arm.forward_dynamics, arm.linearize, arm.plant_step):
        with pytest.raises(ValueError, match="NaN or inf"):
            call(x, u)


def test_inverse_dynamics_bad_input(arm):
    with pytest.raises(ValueError, match="shape"):
        arm.inverse_dynamics(np.zeros(3), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="NaN or inf"):
        arm.inverse_dynamics(np.zeros(2), [0.0, np.nan], np.zeros(2))


def test_bad_out_argument(arm):
    with pytest.raises(ValueError, match="out"):
        arm.step(X, U, out=np.empty(3))
    with pytest.raises(ValueError, match="out"):
        arm.step(X, U, out=np.empty(4, dtype=np.float32))


def test_overflowing_result_is_an_error_not_garbage(arm):
    with pytest.raises(FloatingPointError):
        arm.step(np.array([0.0, 1e200, 0.0, 1e200]), U)


def test_lists_accepted(arm):
    np.testing.assert_array_equal(arm.step(list(X), list(U)), arm.step(X, U))


@pytest.fixture(scope="module")
def other_dir(tmp_path_factory):
    """A second parameter set built into its own directory (a real compile)."""
    d = tmp_path_factory.mktemp("gen")
    codegen.build_arm(ArmParams(m2=3.0, l2=0.5), directory=d)
    return d


def test_other_parameters_coexist_in_one_process(arm, other_dir):
    other = Arm(ArmParams(m2=3.0, l2=0.5), directory=other_dir)
    assert other.prefix != arm.prefix
    zero = np.zeros(2)
    tau_paper = arm.inverse_dynamics(zero, zero, zero)
    tau_other = other.inverse_dynamics(zero, zero, zero)
    assert tau_other[1] == pytest.approx(3.0 * 0.25 * 9.81, rel=1e-13)
    assert tau_paper[1] == pytest.approx(4.5 * 0.215 * 9.81, rel=1e-13)
    # The first arm still answers with its own parameters after the second loaded.
    np.testing.assert_array_equal(arm.inverse_dynamics(zero, zero, zero), tau_paper)


def test_parameters_without_build_are_refused(other_dir):
    with pytest.raises(GeneratedCodeError, match="make codegen"):
        Arm(ArmParams(m1=5.5), directory=other_dir)


def test_missing_directory_is_refused(tmp_path):
    with pytest.raises(GeneratedCodeError, match="make codegen"):
        Arm(directory=tmp_path / "nothing")


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def test_tampered_library_is_refused(other_dir, tmp_path):
    d = _copy(other_dir, tmp_path / "g")
    p = ArmParams(m2=3.0, l2=0.5)
    lib = d / f"lib{codegen.arm_prefix(p)}.so"
    lib.write_bytes(lib.read_bytes() + b"\0")
    with pytest.raises(GeneratedCodeError, match="does not match the manifest"):
        Arm(p, directory=d)


def test_edited_source_is_refused(other_dir, tmp_path):
    d = _copy(other_dir, tmp_path / "g")
    p = ArmParams(m2=3.0, l2=0.5)
    src = d / f"{codegen.arm_prefix(p)}_step.c"
    src.write_text(src.read_text() + "\n/* edit */\n")
    with pytest.raises(GeneratedCodeError, match="edited"):
        Arm(p, directory=d)


def test_manifest_from_other_casadi_is_refused(other_dir, tmp_path):
    d = _copy(other_dir, tmp_path / "g")
    p = ArmParams(m2=3.0, l2=0.5)
    m = json.loads((d / "manifest.json").read_text())
    m["libraries"][codegen.arm_prefix(p)]["casadi_version"] = "0.0.1"
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(GeneratedCodeError, match="CasADi"):
        Arm(p, directory=d)


def test_manifest_with_other_description_hash_is_refused(other_dir, tmp_path):
    d = _copy(other_dir, tmp_path / "g")
    p = ArmParams(m2=3.0, l2=0.5)
    m = json.loads((d / "manifest.json").read_text())
    m["libraries"][codegen.arm_prefix(p)]["description_hash"] = "0" * 64
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(GeneratedCodeError, match="make codegen"):
        Arm(p, directory=d)


def test_manifest_with_edited_shapes_is_refused(other_dir, tmp_path):
    """Buffers are allocated from the manifest's shapes: an edit there must not
    let the C write past them."""
    d = _copy(other_dir, tmp_path / "g")
    p = ArmParams(m2=3.0, l2=0.5)
    m = json.loads((d / "manifest.json").read_text())
    m["libraries"][codegen.arm_prefix(p)]["functions"]["step"]["outputs"] = [["x_next", [2]]]
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(GeneratedCodeError, match="shapes"):
        Arm(p, directory=d)


def test_complex_input_is_refused(arm):
    with pytest.raises(ValueError, match="real"):
        arm.step(X.astype(complex), U)


def test_manifest_records_what_was_built(arm):
    entry = arm.manifest_entry
    for key in ("description_hash", "parameters", "casadi_version", "compiler", "flags", "functions", "library_sha256"):
        assert key in entry
    assert entry["parameters"] == arm.params.to_dict()
    assert entry["functions"]["linearize"]["outputs"] == [["A", [4, 4]], ["B", [4, 2]]]
    assert entry["functions"]["inverse_dynamics"]["inputs"] == [["q", [2]], ["dq", [2]], ["ddq", [2]]]
    assert "-fPIC" in entry["flags"] and "-O2" in entry["flags"] and "-shared" in entry["flags"]


def test_params_type_checked():
    with pytest.raises(TypeError):
        Arm(params={"m1": 5.0})
