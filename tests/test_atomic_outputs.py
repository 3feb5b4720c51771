"""Every file the project writes is whole or absent (robotmpc/runtime/files.py), even under SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from robotmpc.runtime import files

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_END = b"IEND\xaeB`\x82"


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "r.json"
    files.write_text(target, '{"old": 1}\n')
    with pytest.raises(RuntimeError, match="midway"):
        with files.atomic_path(target) as tmp:
            tmp.write_text('{"new": ')
            raise RuntimeError("midway")
    assert target.read_text() == '{"old": 1}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]
    files.write_bytes(tmp_path / "sub" / "b.bin", b"\x00\x01")  # parents made, as the writers expect
    assert (tmp_path / "sub" / "b.bin").read_bytes() == b"\x00\x01"


def _complete(path):
    """Whole by its format: JSON parses, a PNG has its signature and end chunk, text is non-empty."""
    data = path.read_bytes()
    if path.suffix == ".json":
        json.loads(data)
    elif path.suffix == ".png":
        assert data.startswith(PNG_SIGNATURE) and data.endswith(PNG_END), path
    else:
        assert data, path


@pytest.mark.parametrize("when", ["first-record", "later"])
def test_a_killed_reproduce_leaves_only_complete_files(tmp_path, when):
    out = tmp_path / "results"
    proc = subprocess.Popen(
        [sys.executable, "-m", "robotmpc.cli", "reproduce", "--no-sweep", "--no-robustness", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        target = 1 if when == "first-record" else 4
        while time.monotonic() < deadline and proc.poll() is None:
            records = [p for p in out.glob("**/*.json") if not p.name.startswith(".")] if out.exists() else []
            if len(records) >= target:
                break
            time.sleep(0.005)
        assert proc.poll() is None, "reproduce ended before it could be killed"
        if when == "later":
            time.sleep(0.3)  # somewhere inside the next run or figure
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    present = [p for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")]
    assert present, "nothing was written before the kill"
    for p in present:
        _complete(p)


# Modules that write generated sources or build inputs (rebuilt on demand, guarded by the manifest's hashes).
_GENERATORS = {
    "model_codegen.py",
    "qp_codegen.py",
    "cycle_codegen.py",
    "qp_tracing.py",
    "manifest.py",
    "floor.py",
    "files.py",
}


def test_every_output_goes_through_the_atomic_writer():
    """No module of the package writes a file another way (a plain
    write_text, savefig, json.dump or open for writing)."""
    import ast
    from pathlib import Path

    import robotmpc

    offenders = []
    for path in Path(robotmpc.__file__).parent.rglob("*.py"):
        if path.name in _GENERATORS:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Call):
                continue
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if isinstance(f, ast.Attribute) and name in ("write_text", "write_bytes", "savefig", "dump"):
                into_tmp = any(isinstance(a, ast.Name) and a.id == "tmp" for a in node.args)  # inside atomic_path
                if not (isinstance(f.value, ast.Name) and f.value.id in ("files", "tmp")) and not into_tmp:
                    offenders.append(f"{path.name}:{node.lineno} {name}")
            if name == "open" and any(
                isinstance(a, ast.Constant) and isinstance(a.value, str) and "w" in a.value
                for a in node.args[1:] + [k.value for k in node.keywords]
            ):
                offenders.append(f"{path.name}:{node.lineno} open")
    assert not offenders, offenders
