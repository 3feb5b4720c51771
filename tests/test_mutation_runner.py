"""The mutation runner's aimed mode and its timeout (tests/mutants/run.py, aim.py).

No suite runs here: `run_suite` is replaced by a recording double, so what is
checked is which runs the runner asks for, on which files, with which limit,
and what it records. The aimed tests are found in a tree written here.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mutants import aim, run
from mutants.listing import Mutant, check_mutants
from mutants.suite import SuiteRun

PASSED = SuiteRun(0, 2.0, False, (), "")
FAILED = SuiteRun(1, 1.0, False, ("tests/test_a.py::test_x",), "")


def _mutant(file: str = "robotmpc/control/base.py", tests=()) -> Mutant:
    return Mutant("m", file, "a", "b", "why", 1, tuple(tests))


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    return tmp_path


def test_the_tests_aimed_at_a_module_are_those_that_import_it(tmp_path):
    root = _tree(
        tmp_path,
        {
            "tests/test_dotted.py": "from robotmpc.control.base import Controller\n",
            "tests/test_attribute.py": "import robotmpc\nmonkeypatch.setattr(robotmpc.control.base, 'X', 1)\n",
            "tests/test_from_package.py": "from robotmpc.control import (\n    LMT,\n    base,\n)\n",
            "tests/test_other_leaf.py": "from robotmpc.control import LMT, base_line\n",
            "tests/test_longer_name.py": "import robotmpc.control.base_x\n",
            "tests/test_unrelated.py": "from robotmpc.sim import simulate\n",
            "tests/test_mutants_list.py": "from robotmpc.control.base import Controller\n",
            "tests/helper.py": "from robotmpc.control.base import Controller\n",
        },
    )
    assert aim.aimed_tests(_mutant(), root) == [
        "tests/test_attribute.py",
        "tests/test_dotted.py",
        "tests/test_from_package.py",
    ]


def test_a_package_module_and_a_c_source_and_an_explicit_list(tmp_path):
    root = _tree(
        tmp_path,
        {
            "tests/test_pkg.py": "from robotmpc import control\n",
            "tests/test_sub.py": "from robotmpc.control import LMT\n",
        },
    )
    # robotmpc/control/__init__.py is the module robotmpc.control.
    assert aim.aimed_tests(_mutant("robotmpc/control/__init__.py"), root) == ["tests/test_pkg.py", "tests/test_sub.py"]
    assert aim.aimed_tests(_mutant("robotmpc/native/csrc/entry.c"), root) == []  # no C test: the whole suite
    assert aim.aimed_tests(_mutant("robotmpc/robots/data/panda.urdf"), root) == []  # data: the whole suite
    explicit = _mutant("robotmpc/native/csrc/entry.c", tests=["tests/test_sub.py", "tests/test_pkg.py"])
    assert aim.aimed_tests(explicit, root) == ["tests/test_pkg.py", "tests/test_sub.py"]


def test_the_tests_aimed_at_a_c_source_are_those_that_fly_the_c_backend(tmp_path):
    root = _tree(
        tmp_path,
        {
            "tests/test_keyword.py": 'LMT(arm=arm, backend="c")\n',
            "tests/test_spaced.py": "ctrl = LQ(backend = 'c')\n",
            "tests/test_pair.py": '@pytest.mark.parametrize("backend", ["python", "c"])\n',
            "tests/test_tuple.py": 'for backend in ("python", "c"):\n',
            "tests/test_python_only.py": 'LMT(backend="python")\nprint("c")\n',
            "tests/test_cli_c.py": 'run(["--backend", "cpp"])\n',
            "tests/test_mutants_list.py": 'LMT(backend="c")\n',
        },
    )
    expected = ["tests/test_keyword.py", "tests/test_pair.py", "tests/test_spaced.py", "tests/test_tuple.py"]
    for source in ("robotmpc/native/csrc/answer.c", "robotmpc/native/csrc/cycle_internal.h"):
        assert aim.aimed_tests(_mutant(source), root) == expected
    # A C file elsewhere (a benchmark harness) is not the cycle: the whole suite.
    assert aim.aimed_tests(_mutant("benchmarks/cycle_bench.c"), root) == []


@pytest.mark.parametrize(
    ("tests", "expected"),
    [
        (["tests/test_gone.py"], "does not exist"),
        (["../tests/test_a.py"], "must be a tests/test_*.py path"),
        (["tests/helper.py"], "must be a tests/test_*.py path"),
        ("tests/test_a.py", "must be a list"),
        ([3], "must be a list"),
    ],
)
def test_a_mutants_tests_key_is_checked(tmp_path, tests, expected):
    root = _tree(tmp_path / "repo", {"pkg/mod.py": "x = 1\n", "tests/test_a.py": "", "tests/helper.py": ""})
    value = repr(tests).replace("'", '"')
    listing = tmp_path / "mutants.toml"
    listing.write_text(
        f'[[mutant]]\nname = "m"\nfile = "pkg/mod.py"\nfind = "x = 1"\nreplace = "x = 2"\nwhy = "w"\ntests = {value}\n'
    )
    _, problems = check_mutants(listing, root)
    assert any(expected in p for p in problems), problems


def test_a_good_tests_key_is_read(tmp_path):
    root = _tree(tmp_path / "repo", {"pkg/mod.py": "x = 1\n", "tests/test_a.py": ""})
    listing = tmp_path / "mutants.toml"
    listing.write_text(
        '[[mutant]]\nname = "m"\nfile = "pkg/mod.py"\nfind = "x = 1"\nreplace = "x = 2"\nwhy = "w"\ntests = ["tests/test_a.py"]\n'
    )
    mutants, problems = check_mutants(listing, root)
    assert problems == [] and mutants[0].tests == ("tests/test_a.py",)


def test_the_mutant_timeout_follows_the_baseline():
    assert aim.mutant_timeout(600.0) == 1800.0
    assert aim.mutant_timeout(1.0) == aim.TIMEOUT_FLOOR


class _Suites:
    """Records every suite run asked for; answers from a script keyed by whether files were given."""

    def __init__(self, aimed_result: SuiteRun, suite_result: SuiteRun = PASSED):
        self.calls: list[tuple[str, float, list[str]]] = []
        self.aimed_result, self.suite_result = aimed_result, suite_result

    def __call__(self, snapshot, mutant, timeout, pytest_args):
        self.calls.append(("baseline" if mutant is None else mutant.name, timeout, list(pytest_args)))
        if mutant is None:
            return SuiteRun(0, 500.0, False, (), "")
        return self.aimed_result if any(a.endswith(".py") for a in pytest_args) else self.suite_result


@pytest.fixture
def snapshot(tmp_path, monkeypatch):
    root = _tree(tmp_path / "snap", {"tests/test_a.py": "from robotmpc.control.base import Controller\n"})
    monkeypatch.setattr(run.shutil, "copytree", lambda *a, **k: None)
    monkeypatch.setattr(run, "check_mutants", lambda *a, **k: ([], []))
    return root


def test_a_kill_by_the_aimed_tests_is_final_and_runs_no_whole_suite(snapshot, monkeypatch):
    suites = _Suites(FAILED)
    monkeypatch.setattr(run, "run_suite", suites)
    baseline, each, records = run._run_all(snapshot, [_mutant()], 1, None, ["-x"], aimed=True)
    assert each == aim.mutant_timeout(500.0)
    assert suites.calls == [("baseline", aim.BASELINE_TIMEOUT, ["-x"]), ("m", each, ["-x", "tests/test_a.py"])]
    assert records["m"]["killed"] and records["m"]["stage"] == "aimed"


def test_a_survivor_of_the_aimed_tests_is_decided_by_the_whole_suite(snapshot, monkeypatch):
    for whole, killed in ((PASSED, False), (FAILED, True)):
        suites = _Suites(PASSED, whole)
        monkeypatch.setattr(run, "run_suite", suites)
        _, each, records = run._run_all(snapshot, [_mutant()], 1, None, [], aimed=True)
        assert [c[2] for c in suites.calls] == [[], ["tests/test_a.py"], []]
        assert records["m"]["killed"] is killed and records["m"]["stage"] == "suite"
        assert records["m"]["seconds"] == round(PASSED.seconds + whole.seconds, 2)


def test_without_aimed_mode_and_with_a_given_timeout_the_whole_suite_runs_once(snapshot, monkeypatch):
    suites = _Suites(FAILED, PASSED)
    monkeypatch.setattr(run, "run_suite", suites)
    _, each, records = run._run_all(snapshot, [_mutant()], 1, 42.0, [], aimed=False)
    assert each == 42.0
    assert suites.calls == [("baseline", 42.0, []), ("m", 42.0, [])]
    assert not records["m"]["killed"] and records["m"]["stage"] == "suite"


# ------------------------------------------------------------------ --resume


def _previous(records, commit="c0ffee", dirty=False, mode="aimed"):
    return {"schema": run.SCHEMA, "mode": mode, "git_commit": commit, "git_dirty": dirty, "mutants": records}


def test_resume_keeps_only_verdicts_of_this_very_code():
    """A verdict stands only for the same commit, clean trees, the same mode and an unchanged patch."""
    a, b = Mutant("a", "f.py", "x", "y", "why"), Mutant("b", "f.py", "p", "q", "why")
    rec = {m.name: {"name": m.name, "patch_sha256": run.patch_sha256(m), "killed": True} for m in (a, b)}
    both = [rec["a"], rec["b"]]
    assert set(run.resumable(_previous(both), [a, b], "c0ffee", False, "aimed")) == {"a", "b"}
    assert run.resumable(_previous(both, commit="other"), [a, b], "c0ffee", False, "aimed") == {}
    assert run.resumable(_previous(both, dirty=True), [a, b], "c0ffee", False, "aimed") == {}
    assert run.resumable(_previous(both), [a, b], "c0ffee", True, "aimed") == {}
    assert run.resumable(_previous(both), [a, b], None, False, "aimed") == {}
    assert run.resumable(_previous(both, mode="suite"), [a, b], "c0ffee", False, "aimed") == {}
    assert run.resumable({**_previous(both), "schema": "x"}, [a, b], "c0ffee", False, "aimed") == {}
    edited = Mutant("a", "f.py", "x", "z", "why")  # the same name, another patch: run again
    assert set(run.resumable(_previous(both), [edited, b], "c0ffee", False, "aimed")) == {"b"}
    assert set(run.resumable(_previous(both), [b], "c0ffee", False, "aimed")) == {"b"}  # a left the list


def test_an_interrupted_run_keeps_its_verdicts_and_a_resumed_run_runs_only_the_rest(tmp_path, monkeypatch):
    """The --out file is rewritten after each verdict; --resume then asks only for the mutants
    still pending, and the final record has them all, complete."""
    names = [m.name for m in check_mutants(run.MUTANTS_FILE, run.REPO_ROOT)[0][:3]]
    out = tmp_path / "mutation.json"
    monkeypatch.setattr(run, "_git", lambda *a: "c0ffee\n" if a[0] == "rev-parse" else "")
    asked = []

    def interrupted(snapshot, mutants, jobs, timeout, pytest_args, aimed=False, on_record=None):
        asked.append([m.name for m in mutants])
        on_record(PASSED, 60.0, {mutants[0].name: run._record(mutants[0], FAILED, "aimed")})
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "_run_all", interrupted)
    argv = ["--aimed", "--out", str(out), *[w for n in names for w in ("--only", n)]]
    assert run.main(argv) == 130
    partial = json.loads(out.read_text())
    assert partial["complete"] is False and partial["pending"] == names[1:]
    assert [r["name"] for r in partial["mutants"]] == names[:1]

    def finish(snapshot, mutants, jobs, timeout, pytest_args, aimed=False, on_record=None):
        asked.append([m.name for m in mutants])
        return PASSED, 60.0, {m.name: run._record(m, FAILED, "aimed") for m in mutants}

    monkeypatch.setattr(run, "_run_all", finish)
    assert run.main([*argv, "--resume"]) == 0
    assert asked == [names, names[1:]]
    final = json.loads(out.read_text())
    assert final["complete"] is True and final["pending"] == [] and final["resumed"] == 1
    assert [r["name"] for r in final["mutants"]] == names and final["killed"] == 3
