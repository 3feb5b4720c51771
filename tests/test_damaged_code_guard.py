"""The guard against damaged generated code in process, and a killed build's leftovers (issue 19).

What tests/test_damaged_code.py does not load in a subprocess: the leftovers
of a build killed mid-way (the compile's temporary directory, the manifest's
temporary file) are never loaded and a build removes them; a symbol the
library lacks is a GeneratedCodeError naming it; the ELF check names what is
wrong; the manifest is written readable by the other users of a build. On
that module's own arm, built once in the background (its `built` and `copy`
fixtures).
"""

from __future__ import annotations

import ctypes
import os
import time
from pathlib import Path

import pytest
from test_damaged_code import LIB, PARAMS, PREFIX, _load, _rewrite_sha, _snapshot, _truncate, copy_of, own_build

from robotmpc import ArmParams, GeneratedCodeError
from robotmpc.native import manifest
from robotmpc.native.shared_object import NativeFunction, SharedObjectError, check_shared_object


@pytest.fixture(scope="module")
def built(request):
    """tests/test_damaged_code.py's arm and its model's answer (`own_build`)."""
    return own_build(request)


@pytest.fixture
def copy(built, tmp_path):
    """A fresh copy of the build for one test to damage (`copy_of`)."""
    return copy_of(built, tmp_path)


def _leftovers(d: Path) -> list[Path]:
    """What a build killed mid-way leaves: the compile's temporary directory
    (objects, a half-linked library) and the manifest's temporary file."""
    tmp = d / "tmpk1ll3d"
    tmp.mkdir()
    (tmp / "0_step.o").write_bytes(b"\x7fELF" + b"\0" * 60)
    (tmp / LIB).write_bytes((d / LIB).read_bytes()[:1000])
    (d / ".manifest.k1ll3d").write_text('{"schema": "robotmpc.gen')
    old = time.time() - 2 * 3600
    for p in [*tmp.iterdir(), tmp, d / ".manifest.k1ll3d"]:
        os.utime(p, (old, old))
    return [tmp, d / ".manifest.k1ll3d"]


def test_leftovers_of_a_killed_build_are_never_loaded_and_a_build_removes_them(built, copy):
    leftovers = _leftovers(copy)
    before = _snapshot(copy)
    report, _ = _load(copy)  # under never: loads the manifest's object, touches nothing
    assert report["value"] == built[1] and report["mapped"] == [str(copy / LIB)]
    assert _snapshot(copy) == before
    _truncate(copy)
    _rewrite_sha(copy)
    report, err = _load(copy, "auto")
    assert report.get("value") == built[1], report
    assert "removed 2 leftovers of killed builds" in err
    assert not any(p.exists() for p in leftovers)


# In-process units of the guard.


def test_a_symbol_the_library_lacks_is_a_generated_code_error_naming_it(built):
    lib, entry = manifest.load_library(PREFIX, "arm", ArmParams(**PARAMS).to_dict(), built[0])
    with pytest.raises(manifest.MissingSymbolError, match=rf"^{built[0] / LIB} has no symbol {PREFIX}_nothing: "):
        getattr(lib, f"{PREFIX}_nothing")
    assert not hasattr(lib, f"{PREFIX}_nothing")  # still an AttributeError to hasattr
    plain = ctypes.CDLL(str(built[0] / LIB))
    spec = dict(entry["functions"]["step"], flat_symbol=f"{PREFIX}_gone")
    with pytest.raises(GeneratedCodeError, match=rf"{built[0] / LIB} lacks the entry point of step"):
        NativeFunction(plain, spec, "step")


def test_the_elf_check_names_what_is_wrong(built):
    data = (built[0] / LIB).read_bytes()
    flat = f"{PREFIX}_step_flat"
    check_shared_object(data, [flat])  # the control
    cases = {
        b"": "is empty",
        data[:10]: "is not an ELF shared object",
        b"#!/bin/sh\n" + data[10:]: "is not an ELF shared object",
        data[:4] + b"\x01" + data[5:]: "is a 32-bit object, this process is 64-bit",
        data[:100]: "is truncated: the program header table ends at byte",
        data[: len(data) - 1]: "is truncated: the section header table ends at byte",
    }
    for bad, message in cases.items():
        with pytest.raises(SharedObjectError, match=message):
            check_shared_object(bad, [flat])
    with pytest.raises(SharedObjectError, match=f"does not export {PREFIX}_nothing"):
        check_shared_object(data, [flat, f"{PREFIX}_nothing"])


def test_the_manifest_is_written_readable_by_the_other_users_of_a_build(tmp_path):
    manifest.write_manifest(tmp_path, {"schema": manifest.MANIFEST_SCHEMA, "libraries": {}})
    mode = (tmp_path / "manifest.json").stat().st_mode & 0o777
    assert mode == 0o666 & ~manifest._umask()  # mkstemp's 0600 hid it from every other user
