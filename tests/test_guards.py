"""Bad input and stale or foreign generated code fail loudly, never silently."""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest
from conftest import background_job, in_background

from robotmpc import Arm, ArmParams, GeneratedCodeError
from robotmpc.control import CycleLinearAlgebra
from robotmpc.control.linalg import riccati_scipy
from robotmpc.native import manifest, model_codegen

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


def test_an_absurd_state_is_refused_by_the_contract(arm):
    from robotmpc.model.contract import InputError

    with pytest.raises(InputError, match=r"^x is outside its bound: \|x\[1\]\| = 1e\+200 > 50"):
        arm.step(np.array([0.0, 1e200, 0.0, 1e200]), U)
    with pytest.raises(InputError, match=r"^u is outside its bound: \|u\[0\]\| = 20000 > 10000"):
        arm.linearize(X, np.array([2e4, 0.0]))
    with pytest.raises(InputError, match=r"^ddq is outside its bound"):
        arm.inverse_dynamics(X[[0, 2]], X[[1, 3]], np.array([0.0, 2e4]))
    with pytest.raises(InputError, match=r"^x must be real numbers"):
        arm.step([True, False, True, False], U)


def test_overflowing_result_is_an_error_not_garbage(arm):
    """Past the contract's bounds (switched off here) the generated C's own
    check stops a non-finite result."""
    fn = arm._step
    bounds = fn.bounds
    fn.bounds = [None] * len(bounds)
    try:
        with pytest.raises(FloatingPointError):
            arm.step(np.array([0.0, 1e200, 0.0, 1e200]), U)
    finally:
        fn.bounds = bounds


def test_lists_accepted(arm):
    np.testing.assert_array_equal(arm.step(list(X), list(U)), arm.step(X, U))


OTHER = ArmParams(m2=3.0, l2=0.5)


def build_other(directory):
    model_codegen.build_arm(OTHER, directory=directory)


in_background("other_dir", __name__, "build_other")


@pytest.fixture(scope="module")
def other_dir(request):
    """A second parameter set built into its own directory (a real compile,
    in the background from the session's start: tests/conftest.py)."""
    return background_job(request, "other_dir")


def test_other_parameters_coexist_in_one_process(arm, other_dir):
    other = Arm(OTHER, directory=other_dir)
    assert other.prefix != arm.prefix
    zero = np.zeros(2)
    tau_paper = arm.inverse_dynamics(zero, zero, zero)
    tau_other = other.inverse_dynamics(zero, zero, zero)
    assert tau_other[1] == pytest.approx(3.0 * 0.25 * 9.81, rel=1e-13)
    assert tau_paper[1] == pytest.approx(4.5 * 0.215 * 9.81, rel=1e-13)
    # The first arm still answers with its own parameters after the second loaded.
    np.testing.assert_array_equal(arm.inverse_dynamics(zero, zero, zero), tau_paper)


# One test per check of `manifest.load_library`, in the order the checks run.
# Each tampers with exactly one thing, and its `match` is that check's own
# message, so an earlier check firing instead (or none) fails the test.


def _sha256(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def _manifest(d) -> dict:
    return json.loads((d / "manifest.json").read_text())


def _write_manifest(d, m: dict) -> None:
    (d / "manifest.json").write_text(json.dumps(m))


def _other_copy(other_dir, tmp_path):
    """A copy of the other arm's build, its prefix and its manifest entry."""
    d = _copy(other_dir, tmp_path / "g")
    prefix = model_codegen.arm_prefix(OTHER)
    return d, prefix, _manifest(d)["libraries"][prefix]


def test_untampered_copy_loads(other_dir, tmp_path):
    """The control of the tests below: copying alone trips no check."""
    d, prefix, _ = _other_copy(other_dir, tmp_path)
    assert Arm(OTHER, directory=d).prefix == prefix


def test_missing_directory_is_refused(tmp_path):
    with pytest.raises(GeneratedCodeError, match=r"manifest\.json missing"):
        Arm(directory=tmp_path / "nothing", build="never")


def test_manifest_of_other_schema_is_refused(other_dir, tmp_path):
    d, _, _ = _other_copy(other_dir, tmp_path)
    m = _manifest(d)
    m["schema"] = "robotmpc.generated/0"
    _write_manifest(d, m)
    with pytest.raises(GeneratedCodeError, match=r"has schema 'robotmpc\.generated/0', expected"):
        Arm(OTHER, directory=d, build="never")


def test_parameters_without_build_are_refused(other_dir):
    p = ArmParams(m1=5.5)
    with pytest.raises(
        GeneratedCodeError, match=rf"no generated arm library {model_codegen.arm_prefix(p)} for these parameters"
    ):
        Arm(p, directory=other_dir, build="never")


def test_manifest_with_other_description_hash_is_refused(other_dir, tmp_path):
    d, prefix, _ = _other_copy(other_dir, tmp_path)
    m = _manifest(d)
    m["libraries"][prefix]["description_hash"] = "0" * 64
    _write_manifest(d, m)
    with pytest.raises(GeneratedCodeError, match="was generated from another description or parameters"):
        Arm(OTHER, directory=d, build="never")


def test_manifest_with_edited_parameters_is_refused(other_dir, tmp_path):
    """Same description hash, other parameters recorded: only the parameter
    comparison can tell (the library itself embeds the right hash)."""
    d, prefix, entry = _other_copy(other_dir, tmp_path)
    m = _manifest(d)
    m["libraries"][prefix]["parameters"]["m2"] = 99.0
    _write_manifest(d, m)
    assert m["libraries"][prefix]["description_hash"] == entry["description_hash"]
    with pytest.raises(GeneratedCodeError, match="was generated from another description or parameters"):
        Arm(OTHER, directory=d, build="never")


def test_manifest_from_other_casadi_is_refused(other_dir, tmp_path):
    d, prefix, _ = _other_copy(other_dir, tmp_path)
    m = _manifest(d)
    m["libraries"][prefix]["casadi_version"] = "0.0.1"
    _write_manifest(d, m)
    with pytest.raises(GeneratedCodeError, match=r"was generated with CasADi 0\.0\.1, this is"):
        Arm(OTHER, directory=d, build="never")


def test_missing_source_is_refused(other_dir, tmp_path):
    d, prefix, _ = _other_copy(other_dir, tmp_path)
    (d / f"{prefix}_step.c").unlink()
    with pytest.raises(GeneratedCodeError, match=rf"generated source \S*{prefix}_step\.c is missing or edited"):
        Arm(OTHER, directory=d, build="never")


def test_edited_source_is_refused(other_dir, tmp_path):
    d, prefix, _ = _other_copy(other_dir, tmp_path)
    src = d / f"{prefix}_step.c"
    src.write_text(src.read_text() + "\n/* edit */\n")
    with pytest.raises(GeneratedCodeError, match=rf"generated source \S*{prefix}_step\.c is missing or edited"):
        Arm(OTHER, directory=d, build="never")


def test_missing_library_is_refused(other_dir, tmp_path):
    d, prefix, _ = _other_copy(other_dir, tmp_path)
    (d / f"lib{prefix}.so").unlink()
    with pytest.raises(GeneratedCodeError, match=rf"shared object \S*lib{prefix}\.so is missing"):
        Arm(OTHER, directory=d, build="never")


def test_tampered_library_is_refused(other_dir, tmp_path):
    d, prefix, _ = _other_copy(other_dir, tmp_path)
    lib = d / f"lib{prefix}.so"
    lib.write_bytes(lib.read_bytes() + b"\0")
    with pytest.raises(GeneratedCodeError, match=r"does not match the manifest \(rebuilt by hand\?\)"):
        Arm(OTHER, directory=d, build="never")


def test_library_embedding_other_description_hash_is_refused(other_dir, tmp_path):
    """A library rebuilt from edited C, with the manifest's source and library
    hashes brought up to date: only the hash compiled into it can tell."""
    d, prefix, entry = _other_copy(other_dir, tmp_path)
    real = entry["description_hash"]
    assert real == manifest.description_hash("arm", OTHER.to_dict())
    fake = hashlib.sha256(b"another description").hexdigest()
    api = d / f"{prefix}_api.c"
    line = f'{prefix}_description_hash(void) {{ return "{real}"; }}'
    text = api.read_text()
    assert text.count(line) == 1
    api.write_text(text.replace(line, line.replace(real, fake)))
    library = d / entry["library"]
    model_codegen.compile_library([d / name for name in entry["sources"] if name.endswith(".c")], library)
    m = _manifest(d)
    edited = m["libraries"][prefix]
    edited["sources"][api.name] = _sha256(api)
    edited["library_sha256"] = _sha256(library)
    _write_manifest(d, m)
    # Every earlier check now passes, and the later one (spec hash) would too.
    assert edited["description_hash"] == real and edited["parameters"] == OTHER.to_dict()
    assert all(_sha256(d / name) == digest for name, digest in edited["sources"].items())
    assert _sha256(library) == edited["library_sha256"]
    data = library.read_bytes()
    assert fake.encode() in data and real.encode() not in data
    assert manifest.spec_hash(edited["functions"]).encode() in data
    with pytest.raises(GeneratedCodeError, match=rf"lib{prefix}\.so embeds another description hash"):
        Arm(OTHER, directory=d, build="never")
    # Refused from its bytes, before it was mapped: it never ran (ctypes never unmaps what it loaded).
    with open("/proc/self/maps") as fh:
        assert str(library.resolve()) not in fh.read()


def test_manifest_with_edited_shapes_is_refused(other_dir, tmp_path):
    """Buffers are allocated from the manifest's shapes: an edit there must not
    let the C write past them."""
    d, prefix, _ = _other_copy(other_dir, tmp_path)
    m = _manifest(d)
    m["libraries"][prefix]["functions"]["step"]["outputs"] = [["x_next", [2]]]
    _write_manifest(d, m)
    with pytest.raises(GeneratedCodeError, match=r"the function shapes in \S*manifest\.json were edited since"):
        Arm(OTHER, directory=d, build="never")


# The controllers' linear algebra goes through the same loader.


@pytest.fixture(scope="module")
def linalg_dir(tmp_path_factory):
    """The built linalg library (sources, shared object, its manifest entry
    alone) copied into its own directory: no compile."""
    src = manifest.default_directory()
    prefix = model_codegen.linalg_prefix()
    built = manifest.read_manifest(src)
    assert prefix in built["libraries"], "linalg library not built: run `make codegen`"
    entry = built["libraries"][prefix]
    d = tmp_path_factory.mktemp("linalg")
    for name in [*entry["sources"], entry["library"]]:
        shutil.copy2(src / name, d / name)
    _write_manifest(d, {"schema": built["schema"], "libraries": {prefix: entry}})
    return d


def test_linalg_copy_loads(linalg_dir):
    la = CycleLinearAlgebra(linalg_dir)
    A, B = np.diag([0.9, 0.8, 0.7, 0.6]), np.vstack([np.eye(2), np.eye(2)])
    K, P = la.riccati(A, B, np.eye(4), np.eye(2))
    K_ref, P_ref = riccati_scipy(A, B, np.eye(4), np.eye(2))
    np.testing.assert_allclose(P, P_ref, rtol=1e-8)
    assert la.fallbacks == 0


def _tamper_linalg_library(d, prefix, entry):
    lib = d / entry["library"]
    lib.write_bytes(lib.read_bytes() + b"\0")


def _tamper_linalg_source(d, prefix, entry):
    src = d / f"{prefix}_riccati.c"
    src.write_text(src.read_text() + "\n/* edit */\n")


def _tamper_linalg_parameters(d, prefix, entry):
    m = _manifest(d)
    m["libraries"][prefix]["parameters"]["doubling_steps"] += 1
    _write_manifest(d, m)


def _tamper_linalg_shapes(d, prefix, entry):
    m = _manifest(d)
    m["libraries"][prefix]["functions"]["riccati"]["outputs"][0][1] = [1, 4]
    _write_manifest(d, m)


@pytest.mark.parametrize(
    "tamper, message",
    [
        (_tamper_linalg_library, r"does not match the manifest \(rebuilt by hand\?\)"),
        (_tamper_linalg_source, r"generated source \S*_riccati\.c is missing or edited"),
        (_tamper_linalg_parameters, "was generated from another description or parameters"),
        (_tamper_linalg_shapes, r"the function shapes in \S*manifest\.json were edited since"),
    ],
    ids=["library", "source", "parameters", "shapes"],
)
def test_tampered_linalg_is_refused(linalg_dir, tmp_path, tamper, message):
    d = _copy(linalg_dir, tmp_path / "linalg")
    prefix = model_codegen.linalg_prefix()
    tamper(d, prefix, _manifest(d)["libraries"][prefix])
    with pytest.raises(GeneratedCodeError, match=message):
        CycleLinearAlgebra(d, build="never")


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


def test_every_c_file_a_cycle_library_compiles_is_in_its_description_hash(tmp_path, monkeypatch):
    """A C file of csrc/ left out of the hash would let a stale cycle library load after it changed."""
    from robotmpc.native import description
    from robotmpc.native.cycle_codegen import CSRC, cycle_parameters

    copy = tmp_path / "robotmpc"
    shutil.copytree(description.PACKAGE_ROOT, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(description, "PACKAGE_ROOT", copy)
    parameters = cycle_parameters(ArmParams())
    before = description.description_hash("cycle", parameters)
    for name in CSRC:
        path = copy / "native" / "csrc" / name
        original = path.read_bytes()
        path.write_bytes(original + b"\n/* edited */\n")
        assert description.description_hash("cycle", parameters) != before, name
        path.write_bytes(original)
    assert description.description_hash("cycle", parameters) == before
