"""Damaged generated code is refused or rebuilt, never mapped and never a traceback (issue 19).

Every kind of damage is made on a copy of a real build, and the load runs in
a subprocess, so a regression that crashes the loader (a truncated object
mapped past its end dies of SIGBUS) fails its test instead of killing
pytest. Each refusal is checked for its exception (a GeneratedCodeError),
its one-line message (the damaged file named, what to do said), that
nothing of the directory was mapped into the process, and that no file
changed; each rebuild under ``build="auto"`` for a correct model afterwards.
A killed build's leftovers and the guard's in-process units:
tests/test_damaged_code_guard.py (this module's arm and fixtures).
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import background_job, in_background

from robotmpc import ArmParams
from robotmpc.native import manifest, model_codegen

PARAMS = {"m2": 3.7, "l2": 0.47}  # not the paper's, nor another test's: a build of this module's own
PREFIX = model_codegen.arm_prefix(ArmParams(**PARAMS))
LIB = f"lib{PREFIX}.so"


def _system_library() -> Path:
    """The C library this process runs on: any system shared object will do."""
    with open("/proc/self/maps") as fh:
        paths = [line.split()[-1] for line in fh if "/libc.so" in line or "/libc-" in line]
    return Path(paths[0]).resolve()


SYSTEM_SO = _system_library()

LOAD = """
import json, sys
from robotmpc import Arm, ArmParams, GeneratedCodeError
directory, params, build = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3]
out = {}
try:
    arm = Arm(ArmParams(**params), directory=directory, build=build)
    out["value"] = arm.inverse_dynamics([0.3, -0.2], [0.0, 0.0], [0.0, 0.0]).tolist()
except GeneratedCodeError as exc:
    out["error"], out["message"] = type(exc).__name__, str(exc)
with open("/proc/self/maps") as fh:
    out["mapped"] = sorted({line.split()[-1] for line in fh if directory in line})
print(json.dumps(out))
"""


def _drop_file_capabilities() -> None:
    """In the child, before exec: root without CAP_DAC_OVERRIDE and
    CAP_DAC_READ_SEARCH obeys file permissions like any user."""
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def _load(d: Path, build: str = "never", obey_permissions: bool = False) -> tuple[dict, str]:
    """Load the arm from ``d`` in a subprocess: (its report, its stderr)."""
    env = {k: v for k, v in os.environ.items() if k != "ROBOTMPC_GENERATED_DIR"}
    preexec = _drop_file_capabilities if obey_permissions and os.geteuid() == 0 else None
    proc = subprocess.run(
        [sys.executable, "-c", LOAD, str(d), json.dumps(PARAMS), build],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        preexec_fn=preexec,
    )
    assert proc.returncode == 0, f"the loader died (return code {proc.returncode}): {proc.stderr[-3000:]}"
    return json.loads(proc.stdout.splitlines()[-1]), proc.stderr


def _snapshot(d: Path) -> dict:
    """Every path below ``d`` with its kind, mode and content hash."""
    out = {}
    for p in sorted(d.rglob("*")):
        st = p.lstat()
        readable = p.is_file() and not p.is_symlink() and os.access(p, os.R_OK)
        data = hashlib.sha256(p.read_bytes()).hexdigest() if readable else None
        out[str(p.relative_to(d))] = (st.st_mode, st.st_size, data)
    return out


def build_own_arm(directory):
    model_codegen.build_arm(ArmParams(**PARAMS), directory=directory)


in_background("built", __name__, "build_own_arm")


def own_build(request) -> tuple[Path, list]:
    """This module's arm built once (a real compile, in the background from
    the session's start: tests/conftest.py) and its model's answer: the
    `built` fixture here and in tests/test_damaged_code_guard.py."""
    d = background_job(request, "built")
    report, _ = _load(d)
    assert "error" not in report, report
    return d, report["value"]


def copy_of(built, tmp_path: Path) -> Path:
    """A fresh copy of the build for one test to damage: the `copy` fixture
    here and in tests/test_damaged_code_guard.py."""
    return shutil.copytree(built[0], tmp_path / "g")


@pytest.fixture(scope="module")
def built(request):
    """`own_build`."""
    return own_build(request)


@pytest.fixture
def copy(built, tmp_path):
    """`copy_of`."""
    return copy_of(built, tmp_path)


def _manifest(d: Path) -> dict:
    return json.loads((d / "manifest.json").read_text())


def _edit_entry(d: Path, edit) -> None:
    m = _manifest(d)
    edit(m["libraries"][PREFIX])
    (d / "manifest.json").write_text(json.dumps(m))


def _rewrite_sha(d: Path) -> None:
    """The manifest brought up to date with a damaged object: only the
    object's own structure can tell now."""
    digest = hashlib.sha256((d / LIB).read_bytes()).hexdigest()
    _edit_entry(d, lambda e: e.__setitem__("library_sha256", digest))


def _truncate(d):
    lib = d / LIB
    lib.write_bytes(lib.read_bytes()[: lib.stat().st_size // 2])
    return lib


def _zero(d):
    (d / LIB).write_bytes(b"")
    return d / LIB


def _flip(d):
    data = bytearray((d / LIB).read_bytes())
    data[len(data) // 2] ^= 0x10
    (d / LIB).write_bytes(bytes(data))
    return d / LIB


def _cut_section_table(d):
    lib = d / LIB
    lib.write_bytes(lib.read_bytes()[:-64])  # the segments are whole; the section header table is not
    return lib


def _foreign_arm(d):
    paper = manifest.default_directory() / f"lib{model_codegen.arm_prefix(ArmParams())}.so"
    if not paper.is_file():
        pytest.skip("the paper arm is not built here (make codegen)")
    shutil.copyfile(paper, d / LIB)
    return d / LIB


def _foreign_system(d):
    shutil.copyfile(SYSTEM_SO, d / LIB)
    return d / LIB


def _other_machine(d):
    data = bytearray((d / LIB).read_bytes())
    data[18:20] = (183 if data[18:20] != b"\xb7\x00" else 62).to_bytes(2, "little")  # AArch64 (or x86-64)
    (d / LIB).write_bytes(bytes(data))
    return d / LIB


def _missing_symbol(d):
    """The object rebuilt from edited C lacking one entry point, every
    hash in the manifest brought up to date: the embedded hashes still match."""
    api = d / f"{PREFIX}_api.c"
    text = api.read_text()
    assert text.count(f"int {PREFIX}_lagrange_flat(") == 1
    api.write_text(text.replace(f"int {PREFIX}_lagrange_flat(", f"int {PREFIX}_lagrange_gone("))
    entry = _manifest(d)["libraries"][PREFIX]
    model_codegen.compile_library([d / n for n in entry["sources"] if n.endswith(".c")], d / LIB)
    _edit_entry(d, lambda e: e["sources"].__setitem__(api.name, hashlib.sha256(api.read_bytes()).hexdigest()))
    _rewrite_sha(d)
    return d / LIB


DAMAGED_OBJECTS = {
    "truncated": _truncate,
    "zero-length": _zero,
    "bit-flipped": _flip,
    "section-table-cut": _cut_section_table,
    "foreign-arm": _foreign_arm,
    "foreign-system": _foreign_system,
    "other-machine": _other_machine,
}


def _check_refused(report: dict, named: Path, todo: str, error: str = "") -> None:
    assert "error" in report, f"loaded: {report}"
    assert not error or report["error"] == error, report
    message = report["message"]
    assert "\n" not in message and str(named) in message and todo in message, message
    assert report["mapped"] == [], report  # nothing of the directory was mapped


@pytest.mark.parametrize("sha", ["manifest-kept", "sha-rewritten"])
@pytest.mark.parametrize("damage", list(DAMAGED_OBJECTS))
def test_a_damaged_object_is_refused_before_it_is_mapped(copy, damage, sha):
    """Controls (handled before issue 19): the manifest kept, its SHA-256
    tells. With it rewritten, the object's ELF structure and exports must."""
    lib = DAMAGED_OBJECTS[damage](copy)
    if sha == "sha-rewritten":
        if damage == "bit-flipped":
            pytest.skip("a flipped bit in code with its SHA-256 rewritten is a build: nothing can tell")
        _rewrite_sha(copy)
    before = _snapshot(copy)
    report, _ = _load(copy)
    _check_refused(report, lib, "robotmpc codegen", "GeneratedCodeError")
    if sha == "sha-rewritten":
        assert "is not the library" in report["message"], report
    assert _snapshot(copy) == before


@pytest.fixture(scope="module")
def lacking_entry_point(built, tmp_path_factory):
    """A copy of the build damaged by `_missing_symbol` (its one compile made
    once for the module)."""
    d = shutil.copytree(built[0], tmp_path_factory.mktemp("lacking") / "g")
    _missing_symbol(d)
    return d


@pytest.fixture
def copy_lacking(lacking_entry_point, tmp_path):
    """A fresh copy of `lacking_entry_point` for one test, and its object."""
    d = shutil.copytree(lacking_entry_point, tmp_path / "g")
    return d, d / LIB


def test_an_object_lacking_an_entry_point_is_refused_before_it_is_mapped(copy_lacking):
    copy, lib = copy_lacking
    report, _ = _load(copy)
    _check_refused(report, lib, "robotmpc codegen", "GeneratedCodeError")
    assert f"does not export {PREFIX}_lagrange_flat" in report["message"]


def _typo_symbol(e):
    e["functions"]["step"]["flat_symbol"] += "x"


def _typo_shape(e):
    e["functions"]["step"]["outputs"] = [["x_next", [2]]]


@pytest.mark.parametrize("edit", [_typo_symbol, _typo_shape], ids=["symbol", "shape"])
def test_a_mistyped_symbol_or_shape_is_refused_before_the_object_is_mapped(copy, edit):
    _edit_entry(copy, edit)
    report, _ = _load(copy)
    _check_refused(report, copy / "manifest.json", "robotmpc codegen", "GeneratedCodeError")


def _manifest_truncated(d):
    (d / "manifest.json").write_bytes((d / "manifest.json").read_bytes()[:500])


DAMAGED_MANIFESTS = {
    "truncated": _manifest_truncated,
    "empty": lambda d: (d / "manifest.json").write_bytes(b""),
    "not-an-object": lambda d: (d / "manifest.json").write_text("[]"),
    "not-text": lambda d: (d / "manifest.json").write_bytes(b"\xff\xfe\x00garbage"),
}


@pytest.mark.parametrize("damage", list(DAMAGED_MANIFESTS))
def test_a_damaged_manifest_is_refused(copy, damage):
    DAMAGED_MANIFESTS[damage](copy)
    before = _snapshot(copy)
    report, _ = _load(copy)
    _check_refused(report, copy / "manifest.json", "set it aside", "DamagedManifestError")
    assert _snapshot(copy) == before


ENTRY_DAMAGE = {
    "missing-field": lambda e: e.pop("library_sha256"),
    "sources-a-list": lambda e: e.__setitem__("sources", list(e["sources"])),
    "parameters-a-string": lambda e: e.__setitem__("parameters", "m2=3.7"),
    "library-elsewhere": lambda e: e.update(
        library=str(SYSTEM_SO), library_sha256=hashlib.sha256(SYSTEM_SO.read_bytes()).hexdigest()
    ),
    "source-outside": lambda e: e["sources"].__setitem__("../outside.c", "0" * 64),
    "function-not-a-mapping": lambda e: e["functions"].__setitem__("step", "step"),
}


@pytest.mark.parametrize("damage", list(ENTRY_DAMAGE))
def test_an_entry_lacking_a_field_or_of_a_wrong_type_is_refused(copy, damage):
    _edit_entry(copy, ENTRY_DAMAGE[damage])
    before = _snapshot(copy)
    report, _ = _load(copy)
    _check_refused(report, copy / "manifest.json", "robotmpc codegen", "GeneratedCodeError")
    assert f"the entry {PREFIX} in" in report["message"] and "is damaged" in report["message"]
    assert not any(SYSTEM_SO.name in m for m in report["mapped"])
    assert _snapshot(copy) == before


@pytest.mark.parametrize("which", ["object", "source", "manifest"])
@pytest.mark.parametrize("build", ["never", "auto"])
def test_a_directory_in_place_of_a_file_is_refused_under_every_policy(copy, which, build):
    path = {"object": copy / LIB, "source": copy / f"{PREFIX}_step.c", "manifest": copy / "manifest.json"}[which]
    path.unlink()
    path.mkdir()
    before = _snapshot(copy)
    report, _ = _load(copy, build)
    _check_refused(report, path, "remove it", "UnusableFileError")
    assert _snapshot(copy) == before  # no build was tried: none could replace a directory


@pytest.mark.parametrize("which", ["object", "source", "manifest"])
def test_an_unreadable_file_is_refused_under_every_policy(copy, which):
    path = {"object": copy / LIB, "source": copy / f"{PREFIX}_step.c", "manifest": copy / "manifest.json"}[which]
    path.chmod(0)
    before = _snapshot(copy)
    try:
        for build in ("never", "auto"):
            report, _ = _load(copy, build, obey_permissions=True)
            _check_refused(report, path, "chmod a+r", "UnusableFileError")
        assert _snapshot(copy) == before
    finally:
        path.chmod(0o644)


def _rebuilt(copy, built, damaged: Path) -> str:
    report, err = _load(copy, "auto")
    assert report.get("value") == built[1], report  # the model is this arm's again
    assert report["mapped"] == [str(copy / LIB)] and "built the arm's model" in err, err
    assert str(damaged) in err  # the log line says what was refused
    entry = _manifest(copy)["libraries"][PREFIX]
    assert entry["library_sha256"] == hashlib.sha256((copy / LIB).read_bytes()).hexdigest()
    return err


@pytest.mark.parametrize("damage", ["truncated", "foreign-system", "other-machine"])
def test_a_damaged_object_with_its_sha_rewritten_is_rebuilt_under_auto(built, copy, damage):
    lib = DAMAGED_OBJECTS[damage](copy)
    _rewrite_sha(copy)
    _rebuilt(copy, built, lib)


def test_an_object_lacking_an_entry_point_is_rebuilt_under_auto(built, copy_lacking):
    copy, lib = copy_lacking
    _rebuilt(copy, built, lib)


def test_a_damaged_entry_is_rebuilt_under_auto(built, copy):
    _edit_entry(copy, ENTRY_DAMAGE["missing-field"])
    _rebuilt(copy, built, copy / "manifest.json")


def test_a_damaged_manifest_is_set_aside_and_rebuilt_under_auto(built, copy):
    _manifest_truncated(copy)
    damaged = (copy / "manifest.json").read_bytes()
    err = _rebuilt(copy, built, copy / "manifest.json")
    assert "set the damaged manifest" in err
    assert (copy / "manifest.json.damaged").read_bytes() == damaged  # kept for a person to look at
    assert set(_manifest(copy)["libraries"]) == {PREFIX}
