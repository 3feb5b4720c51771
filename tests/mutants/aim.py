"""Which tests aim at a mutant, and how long a suite run may take (for tests/mutants/run.py).

`aimed_tests` names the test files to run first on a mutant in ``--aimed``
mode: the mutant's own ``tests`` list when it has one, else the test files
that import the mutated module (by its dotted name, or by name from its
package), and for a C source of the cycle the test files that select the C
backend. A mutant that survives them is run on the whole suite, so the
subset only shortens the runs that kill: a survivor's verdict is always the
whole suite's.

`mutant_timeout` is the wall-clock limit of one mutant's suite run, from the
measured baseline: a fixed default (it was 900 s) was below the unmutated
suite's own time on a loaded 2-core machine, so every run aborted.
"""

from __future__ import annotations

import re
from pathlib import Path

from mutants.listing import Mutant

# A mutant's run may take this many times the baseline's (two run at once on
# two cores, and a mutant may slow a test down), and at least TIMEOUT_FLOOR.
TIMEOUT_FACTOR = 3.0
TIMEOUT_FLOOR = 120.0
# The baseline's own limit when none is given: a run that takes longer than
# an hour is not a baseline worth scaling.
BASELINE_TIMEOUT = 3600.0
LIST_TEST = "tests/test_mutants_list.py"
# A test file that runs the C cycle selects its backend by name: backend="c", or "c"
# beside "python" in a parametrization.
C_SOURCES = ("robotmpc/native/csrc/",)
C_BACKEND = re.compile(r"""backend\s*=\s*["']c["']|["']python["']\s*,\s*["']c["']""")


def mutant_timeout(baseline_seconds: float) -> float:
    """Seconds one mutant's suite run may take, given the baseline's."""
    return max(TIMEOUT_FLOOR, TIMEOUT_FACTOR * float(baseline_seconds))


def _module(file: str) -> tuple[str, str] | None:
    """``(dotted module, its package)`` of a Python file of the package, or None."""
    path = Path(file)
    if path.suffix != ".py" or not path.parts or path.parts[0] != "robotmpc":
        return None
    parts = list(path.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts), ".".join(parts[:-1])


def _test_files(root: Path) -> list[tuple[str, str]]:
    """``(path relative to root, text)`` of every tests/test_*.py but the list's own test, sorted."""
    out = []
    for path in sorted((root / "tests").glob("test_*.py")):
        relative = path.relative_to(root).as_posix()
        if relative != LIST_TEST:
            out.append((relative, path.read_text(encoding="utf-8", errors="replace")))
    return out


def aimed_tests(mutant: Mutant, root: Path) -> list[str]:
    """The test files to run first on ``mutant`` (relative to ``root``, sorted).

    Parameters
    ----------
    mutant : Mutant
    root : Path
        The repository (its ``tests/`` is searched).

    Returns
    -------
    list of str
        ``mutant.tests`` when given; else every ``tests/test_*.py`` (not the
        list's own test) that names the mutated module: ``robotmpc.a.b``
        anywhere in its text (an import, a monkeypatch target), or ``b``
        imported ``from robotmpc.a import ...``; for a C source of the cycle
        (``C_SOURCES``), every test file that selects the C backend
        (``C_BACKEND``). Empty for any other file without ``tests`` (data, a
        script): the whole suite then runs at once.
    """
    if mutant.tests:
        return sorted(mutant.tests)
    if mutant.file.startswith(C_SOURCES) and Path(mutant.file).suffix in (".c", ".h"):
        return [path for path, text in _test_files(root) if C_BACKEND.search(text)]
    names = _module(mutant.file)
    if names is None:
        return []
    module, package = names
    leaf = module.rsplit(".", 1)[-1]
    by_name = re.compile(rf"(?<![\w.]){re.escape(module)}(?![\w])")
    from_package = re.compile(rf"from\s+{re.escape(package)}\s+import\s+(\([^)]*\)|[^\n]*)") if package else None
    found = []
    for relative, text in _test_files(root):
        if by_name.search(text) or (
            from_package is not None
            and any(re.search(rf"\b{re.escape(leaf)}\b", m.group(1)) for m in from_package.finditer(text))
        ):
            found.append(relative)
    return found
