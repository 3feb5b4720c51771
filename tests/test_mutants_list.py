"""The curated mutant list (tests/mutants/mutants.toml) matches the code.

Fast: nothing is mutated and no suite runs here. This fails as soon as code
moves under a mutant (its ``find`` text no longer occurs exactly ``count``
times), so the list is updated with the code rather than at the next
``make mutate``. The runner leaves this file out of its suite runs (it would
fail on every mutated copy).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from mutants import run, suite

GOOD_FILE = "pkg/mod.py"
GOOD_TEXT = "def f(x):\n    if x > 0:\n        return 1\n    return 0  # zero\n    return 0  # zero\n"


def _entry(**overrides) -> dict:
    entry = {
        "name": "positive-check-off",
        "file": GOOD_FILE,
        "find": "if x > 0:",
        "replace": "if True:",
        "why": "the sign test disabled",
    }
    entry.update(overrides)
    return {k: v for k, v in entry.items() if v is not None}


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _write_list(tmp_path: Path, *entries: dict) -> tuple[Path, Path]:
    root = tmp_path / "repo"
    (root / "pkg").mkdir(parents=True)
    (root / GOOD_FILE).write_text(GOOD_TEXT)
    blocks = ["[[mutant]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in e.items()) for e in entries]
    path = tmp_path / "mutants.toml"
    path.write_text("\n".join(blocks))
    return path, root


def test_shipped_list_is_valid():
    mutants, problems = run.check_mutants(run.MUTANTS_FILE, run.REPO_ROOT)
    assert problems == [], "\n".join(problems + [run.STALE_HINT])
    assert mutants, "the shipped list has no mutants"


def test_shipped_list_finds_occur_exactly_count_times_and_names_are_unique():
    # The same property as above, stated directly on the files.
    mutants, _ = run.check_mutants(run.MUTANTS_FILE, run.REPO_ROOT)
    names = [m.name for m in mutants]
    assert len(names) == len(set(names))
    for m in mutants:
        assert (run.REPO_ROOT / m.file).read_text().count(m.find) == m.count, m.name


def test_runner_paths_point_at_this_repository():
    assert run.REPO_ROOT == Path(__file__).resolve().parents[1]
    assert run.MUTANTS_FILE.is_file()


def test_validator_accepts_a_good_list(tmp_path):
    path, root = _write_list(
        tmp_path, _entry(), _entry(name="zero-return-changed", find="return 0  # zero", replace="return 2", count=2)
    )
    mutants, problems = run.check_mutants(path, root)
    assert problems == []
    assert [m.name for m in mutants] == ["positive-check-off", "zero-return-changed"]
    assert mutants[1].count == 2


@pytest.mark.parametrize(
    "entries, expected",
    [
        pytest.param([_entry(find="if x >= 0:")], "occurs 0 times", id="stale-find"),
        pytest.param([_entry(find="return 0  # zero")], "occurs 2 times", id="find-not-unique"),
        pytest.param([_entry(find="if x > 0:", count=2)], "occurs 1 times", id="wrong-count"),
        pytest.param([_entry(), _entry(find="return 0  # zero", count=2)], "duplicate name", id="duplicate-name"),
        pytest.param([_entry(file="pkg/gone.py")], "does not exist", id="missing-file"),
        pytest.param([_entry(file="../outside.py")], "inside it", id="file-outside-repo"),
        pytest.param([_entry(replace="if x > 0:")], "changes nothing", id="replace-equals-find"),
        pytest.param([_entry(why=None)], "missing key(s) why", id="missing-key"),
        pytest.param([_entry(fnd="typo")], "unknown key(s) fnd", id="unknown-key"),
        pytest.param([_entry(name="Positive_Check")], "kebab-case", id="bad-name"),
        pytest.param([_entry(count=0)], "integer >= 1", id="zero-count"),
        pytest.param([_entry(count=True)], "integer >= 1", id="bool-count"),
        pytest.param([_entry(find="")], "`find` is empty", id="empty-find"),
    ],
)
def test_validator_rejects(tmp_path, entries, expected):
    path, root = _write_list(tmp_path, *entries)
    _, problems = run.check_mutants(path, root)
    assert any(expected in p for p in problems), problems


def test_validator_rejects_unreadable_and_empty_lists(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[mutant]\nname = 1\n")
    assert any("cannot read" in p for p in run.check_mutants(bad, tmp_path)[1])
    empty = tmp_path / "empty.toml"
    empty.write_text("# nothing\n")
    assert any("no [[mutant]] entries" in p for p in run.check_mutants(empty, tmp_path)[1])


def test_main_refuses_a_stale_list_before_running_anything(tmp_path, monkeypatch, capsys):
    path, root = _write_list(tmp_path, _entry(find="if x >= 0:"))
    monkeypatch.setattr(run, "MUTANTS_FILE", path)
    monkeypatch.setattr(run, "REPO_ROOT", root)

    def no_suite(*args, **kwargs):
        raise AssertionError("a suite ran although the list is stale")

    monkeypatch.setattr(run, "run_suite", no_suite)
    assert run.main(["--out", str(tmp_path / "out.json")]) == run.EXIT_BAD_LIST
    assert run.STALE_HINT in capsys.readouterr().err
    assert not (tmp_path / "out.json").exists()


def test_mutant_apply_replaces_every_occurrence_and_rechecks(tmp_path):
    _, root = _write_list(tmp_path, _entry())
    run.Mutant("m", GOOD_FILE, "return 0  # zero", "return 2", "why", count=2).apply(root)
    assert (root / GOOD_FILE).read_text().count("return 2") == 2
    with pytest.raises(run.RunnerError, match="occurs 0 times"):
        run.Mutant("m", GOOD_FILE, "return 0  # zero", "return 2", "why", count=2).apply(root)


def test_junit_failures_become_node_ids(tmp_path):
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_a.py").write_text("")
    junit = tmp_path / "junit.xml"
    junit.write_text(
        '<?xml version="1.0" encoding="utf-8"?><testsuites><testsuite name="pytest">'
        '<testcase classname="tests.test_a" name="test_ok"/>'
        '<testcase classname="tests.test_a" name="test_bad[1.5-x]"><failure message="boom"/></testcase>'
        '<testcase classname="tests.test_a.TestK" name="test_err"><error message="fixture"/></testcase>'
        '<testcase classname="tests.test_a" name="test_skip"><skipped message="no"/></testcase>'
        '<testcase classname="" name="tests.test_b"><error message="collection failure"/></testcase>'
        "</testsuite></testsuites>"
    )
    assert suite.failing_tests(junit, tmp_path) == [
        "tests/test_a.py::TestK::test_err",
        "tests/test_a.py::test_bad[1.5-x]",
        "tests/test_b.py",
    ]
    assert suite.failing_tests(tmp_path / "missing.xml", tmp_path) == []


def test_child_env_drops_the_generated_dir_override(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBOTMPC_GENERATED_DIR", str(run.REPO_ROOT / "generated"))
    env = suite._child_env(tmp_path)
    assert "ROBOTMPC_GENERATED_DIR" not in env
    assert env["PYTHONPATH"] == str(tmp_path)


def test_isolation_check_refuses_a_copy_that_imports_other_code(tmp_path):
    # No robotmpc/ in this "copy": the import falls through to the installed
    # (editable) package outside it, which the check must refuse.
    with pytest.raises(run.RunnerError, match="outside the copy"):
        suite._check_isolation(tmp_path, suite._child_env(tmp_path))
