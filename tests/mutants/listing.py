"""The curated mutant list: reading, validating and applying it.

`check_mutants` reads ``tests/mutants/mutants.toml`` and checks every entry
against the code (keys, kebab-case names, files, ``find`` occurring exactly
``count`` times); `Mutant.apply` patches a copy of the repository. The
runner (`run.py`, ``make mutate``) and the list's own test
(``tests/test_mutants_list.py``) both use it.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
MUTANTS_FILE = Path(__file__).resolve().with_name("mutants.toml")
REQUIRED_KEYS = ("name", "file", "find", "replace", "why")
OPTIONAL_KEYS = ("count", "tests")
NAME_PATTERN = re.compile(r"[a-z0-9]+(?:-[a-z0-9]+)*")
STALE_HINT = "stale mutant: code moved? update tests/mutants/mutants.toml"


class RunnerError(RuntimeError):
    """The runner cannot run a suite faithfully (isolation or patching failed)."""


@dataclass(frozen=True)
class Mutant:
    """One curated mutant: replace ``find`` (occurring ``count`` times) by
    ``replace`` in ``file``. ``tests``: the test files aimed at it, run first
    in ``--aimed`` mode (`mutants.aim.aimed_tests`; empty: found by import)."""

    name: str
    file: str
    find: str
    replace: str
    why: str
    count: int = 1
    tests: tuple[str, ...] = ()

    def apply(self, root: Path) -> None:
        """Patch the copy of the repository at ``root``.

        Raises
        ------
        RunnerError
            If ``find`` does not occur exactly ``count`` times there.
        """
        path = root / self.file
        text = path.read_text(encoding="utf-8")
        found = text.count(self.find)
        if found != self.count:
            raise RunnerError(
                f"mutant {self.name}: `find` occurs {found} times in the copy of {self.file}, expected {self.count}"
            )
        path.write_text(text.replace(self.find, self.replace), encoding="utf-8")


# ----------------------------------------------------------------- validation


def _check_entry(index: int, entry, root: Path) -> tuple[Mutant | None, list[str]]:
    """One entry of the list: the mutant, or None and what is wrong with it."""
    label = f"mutant #{index + 1}"
    if not isinstance(entry, dict):
        return None, [f"{label}: not a table"]
    if isinstance(entry.get("name"), str):
        label = f"{label} ({entry['name']!r})"
    problems = []
    missing = [k for k in REQUIRED_KEYS if k not in entry]
    if missing:
        problems.append(f"{label}: missing key(s) {', '.join(missing)}")
    unknown = sorted(set(entry) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if unknown:
        problems.append(f"{label}: unknown key(s) {', '.join(unknown)}")
    for key in REQUIRED_KEYS:
        if key in entry and not isinstance(entry[key], str):
            problems.append(f"{label}: `{key}` must be a string")
        elif key in entry and key != "replace" and not entry[key].strip():
            problems.append(f"{label}: `{key}` is empty")
    count = entry.get("count", 1)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        problems.append(f"{label}: `count` must be an integer >= 1, not {count!r}")
    tests = entry.get("tests", [])
    if not isinstance(tests, list) or not all(isinstance(t, str) for t in tests):
        problems.append(f"{label}: `tests` must be a list of test file paths")
    else:
        for test in tests:
            where = Path(test)
            if where.is_absolute() or ".." in where.parts or not where.name.startswith("test_"):
                problems.append(f"{label}: `tests` entry {test!r} must be a tests/test_*.py path in the repository")
            elif not (root / where).is_file():
                problems.append(f"{label}: `tests` entry {test} does not exist")
    if problems:
        return None, problems
    mutant = Mutant(
        entry["name"],
        entry["file"],
        entry["find"],
        entry["replace"],
        entry["why"],
        count,
        tuple(entry.get("tests", [])),
    )
    if not NAME_PATTERN.fullmatch(mutant.name):
        problems.append(f"{label}: name is not kebab-case (a-z, 0-9, single dashes)")
    if mutant.replace == mutant.find:
        problems.append(f"{label}: `replace` equals `find`, the mutant changes nothing")
    relative = Path(mutant.file)
    if relative.is_absolute() or ".." in relative.parts:
        problems.append(f"{label}: file {mutant.file!r} must be relative to the repository root, inside it")
    elif not (root / relative).is_file():
        problems.append(f"{label}: file {mutant.file} does not exist")
    else:
        found = (root / relative).read_text(encoding="utf-8").count(mutant.find)
        if found != mutant.count:
            problems.append(f"{label}: `find` occurs {found} times in {mutant.file}, expected {mutant.count}")
    return (None if problems else mutant), problems


def check_mutants(path: Path = MUTANTS_FILE, root: Path = REPO_ROOT) -> tuple[list[Mutant], list[str]]:
    """Read and validate a mutant list against the code under ``root``.

    Parameters
    ----------
    path : Path
        The TOML list (``[[mutant]]`` tables).
    root : Path
        The repository the ``file`` keys are relative to.

    Returns
    -------
    mutants : list of Mutant
        The valid entries, in file order.
    problems : list of str
        One line per problem (empty if the whole list is valid): a missing,
        unknown or mistyped key, a duplicate or non-kebab-case name, a missing
        file, a ``find`` not occurring exactly ``count`` times, ``replace``
        equal to ``find``, a ``tests`` entry that is not an existing test file.
    """
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        return [], [f"{path}: cannot read the mutant list: {exc}"]
    problems = [f"{path}: unknown top-level key {key!r}" for key in sorted(set(data) - {"mutant"})]
    entries = data.get("mutant", [])
    if not isinstance(entries, list) or not entries:
        return [], problems + [f"{path}: no [[mutant]] entries"]
    mutants, seen = [], set()
    for index, entry in enumerate(entries):
        name = entry.get("name") if isinstance(entry, dict) else None
        if isinstance(name, str):
            if name in seen:
                problems.append(f"mutant #{index + 1}: duplicate name {name!r}")
            seen.add(name)
        mutant, entry_problems = _check_entry(index, entry, Path(root))
        problems.extend(entry_problems)
        if mutant is not None:
            mutants.append(mutant)
    return mutants, problems
