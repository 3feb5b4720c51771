"""README is a user guide: short, without development history, and its Python runs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _blocks(language: str) -> list[str]:
    """README's fenced blocks of ``language`` ("" for the plain ones)."""
    blocks, current, lang = [], None, None
    for line in README.read_text(encoding="utf-8").splitlines():
        if line.startswith("```") and current is None:
            current, lang = [], line[3:].strip()
        elif line.startswith("```"):
            if lang == language:
                blocks.append("\n".join(current) + "\n")
            current = None
        elif current is not None:
            current.append(line)
    return blocks


def _python_blocks() -> list[str]:
    return _blocks("python")


def test_readme_is_a_five_minute_guide():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert 100 <= len(lines) <= 250, f"README has {len(lines)} lines"


def test_readme_has_no_development_history():
    text = README.read_text(encoding="utf-8")
    found = [
        m.group(0)
        for pattern in (r"\bissues? \d+", r"\bthis commit\b", r"\bcommit [0-9a-f]{7,}\b", r"\ban earlier run\b")
        for m in re.finditer(pattern, text, re.I)
    ]
    assert found == []
    # A hash-like word outside the placeholders <hash> (commit hashes are 7+ hex digits with a digit).
    hashes = [w for w in re.findall(r"\b[0-9a-f]{7,40}\b", text) if re.search(r"\d", w) and re.search(r"[a-f]", w)]
    assert hashes == []
    assert ".venv/bin/python benchmarks" not in text


def test_readme_names_only_commands_that_exist():
    from robotmpc.cli import parser

    commands = set(parser()._subparsers._group_actions[0].choices)
    text = README.read_text(encoding="utf-8")
    shell = "\n".join(_blocks(""))
    used = set(re.findall(r"^robotmpc (\S+)", shell, re.M)) | set(re.findall(r"`robotmpc (\w+)", text))
    assert used - {"--version"} <= commands, used - commands
    assert {"simulate", "reproduce", "report"} <= used
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    targets = set(re.findall(r"^([a-z-]+):", makefile, re.M))
    assert set(re.findall(r"^make ([a-z-]+)", shell, re.M)) <= targets


@pytest.mark.parametrize("index", range(len(_python_blocks())))
def test_readme_python_runs(index, tmp_path):
    """Each Python block of README runs as written, from an empty directory. The loop ends
    back on the plan: a wiring slip (the window shifted, the kick never removed, u_prev never
    updated) leaves an error far above the bound."""
    code = _python_blocks()[index]
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip(), "a README example prints what it shows"
    error = re.search(r"final error ([0-9.e+-]+) rad", done.stdout)
    if error:
        assert float(error.group(1)) < 1e-4
    assert index != 0 or error, "the loop example prints its final error"
