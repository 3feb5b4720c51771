"""The guard of the embedded-OSQP QP libraries: a small layout built here,
then its copies tampered with one way each (workspace, OSQP source, shared
object, parameters, shapes, description), an unbuilt layout, and a rebuild
that prunes a stale one with its OSQP copy."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from test_qp_embedded import assert_same, random_qp  # the agreement checks of the main QP tests

from robotmpc import GeneratedCodeError
from robotmpc.control import ControllerConfig
from robotmpc.control.qp_embedded import QPLibrary
from robotmpc.native.manifest import read_manifest
from robotmpc.native.qp_codegen import build_qp
from robotmpc.native.qp_describe import qp_prefix

SMALL = ControllerConfig(horizon=3)


@pytest.fixture(scope="module")
def small_build(tmp_path_factory):
    """The LM layout of a 3-step horizon, built into its own directory (a
    real build, ~2 s)."""
    d = tmp_path_factory.mktemp("qp")
    entry = build_qp(SMALL, d, n_params=1)
    return d, entry


def _copy(small_build, tmp_path):
    src, entry = small_build
    d = tmp_path / "g"
    shutil.copytree(src, d)
    return d, qp_prefix(SMALL, 1), entry


def _edit_manifest(d, prefix, edit):
    path = d / "manifest.json"
    m = json.loads(path.read_text())
    edit(m["libraries"][prefix])
    path.write_text(json.dumps(m))


def test_small_build_loads_and_solves(small_build, tmp_path):
    d, prefix, entry = _copy(small_build, tmp_path)
    lib = QPLibrary(SMALL, 1, d)
    assert lib.prefix == prefix and lib.roles == ("compact", "full")
    assert sorted(entry["functions"]) == ["compact", "full"]
    py, emb = lib.instances["full"].simplex_qp(SMALL.osqp), lib.qp("full")
    rng = np.random.default_rng(5)
    for _ in range(20):
        data = random_qp(rng, 1, 6)
        assert_same(py.solve(*data), emb.solve(*data))
    emb.release()


def _tamper_workspace(d, prefix, entry):
    src = d / f"{prefix}_full_workspace.c"
    src.write_text(src.read_text().replace("(OSQPFloat)0.10000000000000000555", "(OSQPFloat)0.2", 1))


def _tamper_osqp_source(d, prefix, entry):
    src = d / f"{prefix}_osqp" / "src" / "auxil.c"
    src.write_text(src.read_text() + "\n/* edit */\n")


def _tamper_library(d, prefix, entry):
    lib = d / entry["library"]
    lib.write_bytes(lib.read_bytes() + b"\0")


def _tamper_parameters(d, prefix, entry):
    _edit_manifest(d, prefix, lambda e: e["parameters"].__setitem__("osqp_version", "0.0.1"))


def _tamper_shapes(d, prefix, entry):
    _edit_manifest(d, prefix, lambda e: e["functions"]["full"]["dims"].__setitem__("m", 99))


def _tamper_description(d, prefix, entry):
    _edit_manifest(d, prefix, lambda e: e.__setitem__("description_hash", "0" * 64))


@pytest.mark.parametrize(
    "tamper, message",
    [
        (_tamper_workspace, r"generated source \S*_full_workspace\.c is missing or edited"),
        (_tamper_osqp_source, r"generated source \S*_osqp/src/auxil\.c is missing or edited"),
        (_tamper_library, r"does not match the manifest \(rebuilt by hand\?\)"),
        (_tamper_parameters, "was generated from another description or parameters"),
        (_tamper_shapes, r"the function shapes in \S*manifest\.json were edited since"),
        (_tamper_description, "was generated from another description or parameters"),
    ],
    ids=["workspace", "osqp-source", "library", "parameters", "shapes", "description"],
)
def test_tampered_build_is_refused(small_build, tmp_path, tamper, message):
    d, prefix, entry = _copy(small_build, tmp_path)
    tamper(d, prefix, entry)
    with pytest.raises(GeneratedCodeError, match=message):
        QPLibrary(SMALL, 1, d)


def test_unbuilt_layout_is_refused(small_build, tmp_path):
    d, _, _ = _copy(small_build, tmp_path)
    with pytest.raises(GeneratedCodeError, match="no generated qp library"):
        QPLibrary(SMALL, 2, d)  # LMT was not built there
    with pytest.raises(GeneratedCodeError, match="no generated qp library"):
        QPLibrary(ControllerConfig(horizon=3, osqp=type(SMALL.osqp)(eps_abs=1e-6)), 1, d)


def test_rebuild_is_reproducible_and_prunes(small_build, tmp_path):
    """Rebuilding gives the same sources; a build from another description
    of the QP modules is dropped with its OSQP copy."""
    d, prefix, entry = _copy(small_build, tmp_path)
    again = build_qp(SMALL, d, n_params=1)
    assert again["sources"] == entry["sources"]
    _edit_manifest(d, prefix, lambda e: e.__setitem__("description_hash", "0" * 64))
    build_qp(SMALL, d, n_params=2)
    libraries = read_manifest(d)["libraries"]
    assert prefix not in libraries and qp_prefix(SMALL, 2) in libraries
    assert not (d / f"{prefix}_osqp").exists() and not (d / entry["library"]).exists()
