"""Runtime behaviours an audit's mutants broke with the whole suite green (issue 33, items 8-12).

- the code fingerprint behind ``--resume`` (robotmpc/runtime/taskstore.py) covers
  every C source and header, every bundled scenario and study file and the
  bundled robots' URDFs, and nothing outside the package;
- the local pool's ``max_retries`` (robotmpc/runtime/executors.py): r worker
  deaths are retried, r + 1 are the documented error (real spawned pools, the
  worker killed with a real SIGKILL);
- the study's dependence table (robotmpc/experiments/study.py): its bins
  partition the samples, a value exactly on a tercile counted once;
- a margin-map task whose window and settle check run past the base
  scenario's end gets a longer run (robotmpc/experiments/margin_map.py);
- an atomic write makes its temporary file in the target's own directory,
  whatever $TMPDIR says (robotmpc/runtime/files.py).

Oracles: the file tree itself (edits to a copy of the package), counters a
dying worker leaves on disk, numpy counting, hand-computed durations and the
scenario loader, and the file system (the directory a rename happens in, a
$TMPDIR on another file system). Only the top-level imports below run in the
spawned pool workers, so they stay light.
"""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
from pathlib import Path

import numpy as np
import pytest

# ============================================================ 8. the code fingerprint
# What a copy of the package is edited to show, per kind of file: the files
# (relative to the package) and a comment that kind of file allows.
_KINDS = {
    "c-source": ("native/csrc/*.c", "\n/* edited */\n"),
    "c-header": ("native/csrc/*.h", "\n/* edited */\n"),
    "scenario-file": ("experiments/scenario_files/*.toml", "\n# edited\n"),
    "study-file": ("experiments/study_files/*.toml", "\n# edited\n"),
    "robot-urdf": ("robots/data/*.urdf", "\n<!-- edited -->\n"),
    "python-source": ("**/*.py", "\n# edited\n"),
}


def _package() -> Path:
    import robotmpc

    return Path(robotmpc.__file__).resolve().parent


@pytest.fixture(scope="module")
def package_copy(tmp_path_factory) -> Path:
    """A copy of the package's files (no byte code) in a fresh tree: ROOT/robotmpc."""
    root = tmp_path_factory.mktemp("fingerprint")
    shutil.copytree(_package(), root / "robotmpc", ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.so"))
    return root / "robotmpc"


def _fingerprint_of(package: Path) -> str:
    """`code_fingerprint` of the tree at ``package`` (uncached: its ``__wrapped__``)."""
    from robotmpc.runtime import taskstore

    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(taskstore, "_PACKAGE", package)
        return taskstore.code_fingerprint.__wrapped__()
    finally:
        mp.undo()


def test_the_fingerprint_is_of_the_installed_package_itself():
    from robotmpc.runtime import taskstore

    assert taskstore.code_fingerprint.__wrapped__() == _fingerprint_of(_package())


@pytest.mark.parametrize("kind", _KINDS)
def test_an_edit_to_any_file_a_result_depends_on_changes_the_fingerprint(package_copy, kind):
    pattern, comment = _KINDS[kind]
    paths = sorted(package_copy.glob(pattern))
    assert paths, f"no {pattern} in the package: the test no longer sees its files"
    before = _fingerprint_of(package_copy)
    unnoticed = []
    for path in paths:
        original = path.read_bytes()
        try:
            path.write_bytes(original + comment.encode())
            if _fingerprint_of(package_copy) == before:
                unnoticed.append(str(path.relative_to(package_copy)))
        finally:
            path.write_bytes(original)
    # A new file of the kind (a new C unit, a new bundled scenario or robot) counts too.
    new = paths[0].with_name("zz_added" + paths[0].suffix)
    new.write_bytes(paths[0].read_bytes())
    try:
        if _fingerprint_of(package_copy) == before:
            unnoticed.append(f"a new {new.relative_to(package_copy)}")
    finally:
        new.unlink()
    assert _fingerprint_of(package_copy) == before  # restored: the same tree, the same fingerprint
    assert unnoticed == [], f"edits the fingerprint does not see ({len(unnoticed)} of {len(paths) + 1})"


def test_files_no_result_depends_on_leave_the_fingerprint_alone(package_copy):
    before = _fingerprint_of(package_copy)
    root = package_copy.parent
    irrelevant = [
        package_copy / "runtime" / "__pycache__" / "taskstore.cpython-311.pyc",  # byte code
        package_copy / "native" / "csrc" / "__pycache__" / "x.pyc",
        root / "setup.py",  # beside the package, not in it
        root / "tests" / "test_something.py",
        root / "generated" / "cycle.c",
        root / "generated" / "cycle.h",
        root / "scenario.toml",
    ]
    try:
        for path in irrelevant:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b"\x00 not robotmpc's source \n")
            assert _fingerprint_of(package_copy) == before, path
    finally:
        for path in irrelevant:
            path.unlink(missing_ok=True)


# ============================================================ 9. worker deaths and max_retries
def die_then_answer(task: dict) -> dict:
    """Kill its own worker (SIGKILL) the first ``deaths`` times it is run, then answer.

    The attempts are counted in a file, so the count survives the worker."""
    counter = Path(task["counter"])
    attempt = int(counter.read_text()) + 1 if counter.exists() else 1
    counter.write_text(str(attempt))
    if attempt <= task["deaths"]:
        os.kill(os.getpid(), signal.SIGKILL)
    return {"attempt": attempt, "pid": os.getpid()}


def _dying_task(tmp_path: Path, deaths: int) -> dict:
    return {"id": "dies", "deaths": deaths, "counter": str(tmp_path / f"attempts-{deaths}")}


def _executor(retries):
    from robotmpc.runtime.executors import LocalExecutor

    # None: LocalExecutor's default max_retries.
    return LocalExecutor(1) if retries is None else LocalExecutor(1, max_retries=retries)


@pytest.mark.parametrize("retries", [0, 2, None], ids=["max_retries=0", "max_retries=2", "default"])
def test_max_retries_worker_deaths_are_retried_and_one_more_is_the_error(tmp_path, retries):
    from robotmpc.runtime.executors import ExecutorError, LocalExecutor

    r = LocalExecutor(1).max_retries if retries is None else retries
    if retries is None:
        assert r == 3  # LocalExecutor's documented default
    # r deaths: resubmitted r times, answered by the (r + 1)-th worker.
    task = _dying_task(tmp_path, deaths=r)
    with _executor(retries) as ex:
        got = list(ex.run(die_then_answer, [task]))
        assert ex.restarts == r
    assert [(t["id"], res["attempt"]) for t, res in got] == [("dies", r + 1)]
    assert Path(task["counter"]).read_text() == str(r + 1)
    # r + 1 deaths: the run fails with the documented error, with no further attempt.
    task = _dying_task(tmp_path, deaths=r + 1)
    with _executor(retries) as ex, pytest.raises(ExecutorError, match=rf"^task dies: its worker died {r + 1} times"):
        list(ex.run(die_then_answer, [task]))
    assert Path(task["counter"]).read_text() == str(r + 1)


# ============================================================ 10. the study's dependence table
def _run(stable: bool, j: float) -> dict:
    return {"stable": stable, "J": j, "verdict": "stable" if stable else "excursion"}


def _samples(free_columns: dict, rng: np.random.Generator) -> list[dict]:
    n = len(next(iter(free_columns.values())))
    out = []
    for i in range(n):
        lm, lmt = bool(rng.integers(2)), bool(rng.integers(2))
        result = {
            "runs": {"lq": _run(True, 1.0), "lm": _run(lm, 100.0), "lmt": _run(lmt, float(rng.uniform(90, 110)))},
            "lq_margin": {"runs": 1},
        }
        out.append({"free": {k: v[i] for k, v in free_columns.items()}, "result": result})
    return out


def _numeric_columns(rng: np.random.Generator, n: int) -> dict:
    """Free choices whose terciles fall on sample values, between them, and on ties."""
    k = n // 3
    return {
        # n = 3k + 1 distinct integers: the terciles are exactly the values k and 2k.
        "on-edges": [int(v) for v in rng.permutation(np.arange(n))][: 3 * k + 1] + [0] * (n - 3 * k - 1),
        # Seven values with heavy ties: a tercile is a tied value.
        "ties": [int(v) for v in rng.choice([0, 1, 2, 3, 4, 5, 6], size=n, p=[0.05, 0.3, 0.3, 0.05, 0.1, 0.1, 0.1])],
        # Most samples on one value: both terciles on it, the middle bin empty.
        "one-value-mostly": [5.0 if rng.random() < 0.8 else float(rng.integers(10)) for _ in range(n)],
        # Continuous draws on a coarse grid (ties), and plain continuous ones.
        "grid": [float(v) for v in np.round(rng.uniform(0.5, 4.5, size=n), 1)],
        "uniform": [float(v) for v in rng.uniform(0.5, 4.5, size=n)],
        # Few values (<= 6): a bin per value; and a categorical one.
        "few": [int(v) for v in rng.integers(0, 4, size=n)],
        "channel": [str(v) for v in rng.choice(["state", "torque"], size=n)],
    }


def _expected_rows(values: list, samples: list[dict], claim) -> list[tuple[int, int]]:
    """Per bin, (samples, k of ``claim``), counted with numpy: terciles of a
    numeric choice of more than six values (``<= lo``, ``(lo, hi]``, ``> hi``),
    else one bin per value."""
    _, holds, counts = claim
    flags = np.array([bool(counts(s["result"])) and bool(holds(s["result"])) for s in samples])
    numeric = all(isinstance(v, (int, float)) for v in values)
    if numeric and len(set(values)) > 6:
        v = np.asarray(values, float)
        lo, hi = np.quantile(v, [1 / 3, 2 / 3])
        masks = [v <= lo, (v > lo) & (v <= hi), v > hi]
    else:
        arr = np.asarray(values, dtype=object)
        masks = [arr == d for d in sorted(set(values), key=str)]
    return [(int(m.sum()), int((m & flags).sum())) for m in masks]


@pytest.mark.parametrize("seed,n", [(0, 31), (1, 30), (2, 32), (3, 100), (4, 301)])
def test_the_dependence_bins_partition_the_samples(seed, n):
    from robotmpc.experiments.study import claim_table, dependence

    rng = np.random.default_rng(seed)
    columns = _numeric_columns(rng, n)
    samples = _samples(columns, rng)
    claims = claim_table(("lq", "lm", "lmt"))
    table = dependence(samples, claims)
    assert sorted(table) == sorted(columns)
    for name, values in columns.items():
        rows = table[name]
        assert sum(r["samples"] for r in rows) == n, f"{name}: the bins do not partition the {n} samples"
        got = [(r["samples"], r["claims"]["lm-fails-lmt-holds"]["k"]) for r in rows]
        assert got == _expected_rows(values, samples, claims["lm-fails-lmt-holds"]), name
        assert all(r["claims"]["lm-fails-lmt-holds"]["n"] == r["samples"] for r in rows)


@pytest.mark.parametrize(
    "values,expected",
    [
        (list(range(10)), [4, 3, 3]),  # terciles exactly 3 and 6 (positions 3 and 6 of 0..9)
        ([0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7], [6, 6, 4]),  # terciles exactly 2 and 5, each tied
        ([0, 1, 2, 3, 5, 5, 5, 5, 5, 5, 5, 5, 5, 6, 7, 8], [13, 0, 3]),  # both terciles on the tied 5
        ([0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5], [3, 2, 2]),  # terciles exactly 1.5 and 2.5
    ],
)
def test_a_value_exactly_on_a_tercile_is_counted_once(values, expected):
    from robotmpc.experiments.study import claim_table, dependence

    samples = _samples({"x": values, "y": [i % 2 for i in range(len(values))]}, np.random.default_rng(7))
    rows = dependence(samples, claim_table(("lq", "lm", "lmt")))["x"]
    assert [r["samples"] for r in rows] == expected  # counted by hand


# ============================================================ 11. margin maps past the base's end
# The run must hold the settle check: from t_off + settle_time
# (StabilityCriterion.settle_from, docs/loop.md) to the run's end, which
# margin_map._window_data makes at least half a second of samples.
CHECK_SPAN = 0.5  # [s]


def _base_file(tmp_path: Path, settle_time: float, duration: float) -> Path:
    from robotmpc.experiments.bundled_scenarios import bundled_path

    text = bundled_path("lmt-late").read_text()
    assert "settle_time = 1.0 " in text and "duration = 6.0 " in text
    text = text.replace("settle_time = 1.0 ", f"settle_time = {settle_time} ").replace(
        "duration = 6.0 ", f"duration = {duration} "
    )
    path = tmp_path / f"base-{settle_time}-{duration}.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("window", [0.2, 1.0])
@pytest.mark.parametrize("settle_time,duration", [(1.0, 6.0), (2.5, 6.0), (0.3, 5.2)])
def test_a_window_past_the_base_run_gets_a_run_that_holds_its_settle_check(tmp_path, window, settle_time, duration):
    from robotmpc.experiments.margin_map import map_tasks, onset_grid
    from robotmpc.experiments.scenarios import scenario_from_dict

    base = _base_file(tmp_path, settle_time, duration)
    onsets = onset_grid(0.5, duration, 0.1)
    tasks = map_tasks(onsets, ("lq",), ("state", "torque"), window=window, bisection_steps=0, base=str(base))
    assert len(tasks) == 2 * len(onsets)
    extended = 0
    for task in tasks:
        t_off = task["t_on"] + window
        needed = t_off + settle_time + CHECK_SPAN  # by hand
        got = task["scenario"]["scenario"]["duration"]
        if needed <= duration + 1e-9:
            assert got == duration, (task["id"], got)  # fits: the base's run, as the sweep's
        else:
            extended += 1
            assert got == pytest.approx(needed, abs=1e-9), (task["id"], got)
        assert task["scenario"]["disturbance"]["t_off"] == pytest.approx(t_off, abs=1e-9)
        # The worker's own loader accepts it: the window and the settle check inside the run.
        sc = scenario_from_dict(task["scenario"], task["id"])
        assert sc.stability.settle_from(sc.disturbance.end) < sc.duration
    assert extended > 0  # the grid does reach past the base's end


def test_an_extended_margin_run_really_checks_its_settling(tmp_path):
    """The last onset of the 6 s base with a 2.5 s settle time: the run goes
    on to 5.0 + 0.2 + 2.5 + 0.5 = 8.2 s and its verdict reads the error there."""
    from robotmpc.experiments import tasks as tasks_module
    from robotmpc.experiments.margin_map import map_tasks

    base = _base_file(tmp_path, 2.5, 6.0)
    (task,) = map_tasks([5.0], ("lq",), ("state",), window=0.2, bisection_steps=0, base=str(base))
    assert task["scenario"]["scenario"]["duration"] == pytest.approx(8.2, abs=1e-9)
    res = tasks_module._worker().run(task["scenario"], "lq", task["id"])  # undisturbed (amplitude 0)
    t = np.asarray(res.trace.t)
    assert t[-1] >= 5.2 + 2.5 + 0.4  # the run lasted past the settle check's start, by its span
    assert res.summary.verdict == "stable"


# ============================================================ 12. where atomic writes make their temporaries
@pytest.fixture
def other_fs_tmpdir(monkeypatch, tmp_path):
    """$TMPDIR (and tempfile's) on another file system than ``tmp_path``: /dev/shm."""
    if not os.path.isdir("/dev/shm") or not os.access("/dev/shm", os.W_OK):
        pytest.skip("no writable /dev/shm")
    elsewhere = Path(tempfile.mkdtemp(prefix="robotmpc-tmpdir-", dir="/dev/shm"))
    if os.stat(elsewhere).st_dev == os.stat(tmp_path).st_dev:
        shutil.rmtree(elsewhere)
        pytest.skip("/dev/shm is on the same file system as the test's directory")
    monkeypatch.setenv("TMPDIR", str(elsewhere))
    monkeypatch.setenv("TEMP", str(elsewhere))
    monkeypatch.setenv("TMP", str(elsewhere))
    monkeypatch.setattr(tempfile, "tempdir", None)  # read the environment again
    assert tempfile.gettempdir() == str(elsewhere)
    yield elsewhere
    shutil.rmtree(elsewhere, ignore_errors=True)


def _writes(tmp_path: Path):
    """(name, write, target whose directory the rename must happen in)."""
    from robotmpc.runtime import files
    from robotmpc.runtime.taskstore import TaskStore

    def through_atomic_path(p):
        with files.atomic_path(p) as tmp:
            tmp.write_bytes(b"whole\n")

    real_dir = tmp_path / "real"
    real_dir.mkdir()
    (real_dir / "linked.json").write_text("old\n")
    link_dir = tmp_path / "links"
    link_dir.mkdir()
    (link_dir / "link.json").symlink_to(real_dir / "linked.json")
    store = TaskStore(tmp_path / "store")
    return [
        ("write_text", lambda: files.write_text(tmp_path / "a.json", "{}\n"), tmp_path / "a.json"),
        ("write_bytes-new-dir", lambda: files.write_bytes(tmp_path / "new" / "b.bin", b"\x00"), tmp_path / "new/b.bin"),
        ("atomic_path", lambda: through_atomic_path(tmp_path / "c.png"), tmp_path / "c.png"),
        ("replace-existing", lambda: files.write_text(tmp_path / "a.json", "{ }\n"), tmp_path / "a.json"),
        ("through-a-link", lambda: files.write_text(link_dir / "link.json", "new\n"), real_dir / "linked.json"),
        ("task-record", lambda: store.put({"id": "t1"}, {"x": 1}), tmp_path / "store" / "t1.json"),
    ]


def test_an_atomic_write_makes_its_temporary_beside_the_target_whatever_tmpdir(tmp_path, other_fs_tmpdir, monkeypatch):
    renames = []
    real_replace = os.replace

    def recording_replace(src, dst, *args, **kwargs):
        renames.append((Path(src), Path(dst)))
        return real_replace(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", recording_replace)
    out = tmp_path / "out"
    out.mkdir()
    for name, write, target in _writes(out):
        renames.clear()
        write()  # a temporary on the other file system could not be renamed: EXDEV
        assert len(renames) == 1, name
        src, dst = renames[0]
        assert dst == target, name
        assert src.parent == target.parent, f"{name}: the temporary was made in {src.parent}, not beside {target}"
        assert os.stat(target.parent).st_dev == os.stat(target).st_dev
        assert not src.exists() and target.is_file(), name
        assert not any(p.name.startswith(".") for p in target.parent.iterdir()), f"{name}: a temporary was left"
    assert (out / "links" / "link.json").is_symlink()  # the link stays a link; its target was replaced
    assert (out / "real" / "linked.json").read_text() == "new\n"
    assert list(other_fs_tmpdir.iterdir()) == []  # nothing ever went through $TMPDIR
