"""Progress and feedback (issue 24, item 6): what a user sees while robotmpc works.

A first-use build says what it builds and about how long that takes before
it starts (robotmpc/native/locate.py); ``robotmpc simulate`` times the run
apart from any build; ``robotmpc reproduce`` draws one progress line per
stage on stderr (robotmpc/runtime/console.py `StageLines`). The one real
build here is the arm's model (the smallest library: seconds) into a
temporary directory; the other builds are stand-ins that sleep.
"""

from __future__ import annotations

import dataclasses
import io
import json
import logging
import re
import shutil
import time
from pathlib import Path

import pytest

from robotmpc.cli import main
from robotmpc.model.params import ArmParams
from robotmpc.native import locate, model_codegen
from robotmpc.native.manifest import read_manifest
from robotmpc.runtime.console import StageLines, progress, reporting


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    """A user cache of our own, so no earlier build on this machine informs an estimate."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache"


class _Events(logging.Handler):
    """The robotmpc logger's messages, in order, with what the build stand-ins append."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.events: list[str] = []

    def emit(self, record):
        self.events.append(record.getMessage())


@pytest.fixture
def events():
    handler = _Events()
    log = logging.getLogger("robotmpc")
    log.addHandler(handler)
    yield handler.events
    log.removeHandler(handler)


# (a) the line before a build ------------------------------------------------


def test_a_first_use_build_says_what_and_how_long_before_it_starts(tmp_path, own_cache, events, monkeypatch):
    """Bug caught: the only line came after the build (minutes of a blank
    terminal), or the estimate was missing or not a positive number."""
    from robotmpc import Arm

    real = model_codegen.build_arm

    def build_arm(*args, **kwargs):
        events.append("(the build starts)")
        return real(*args, **kwargs)

    monkeypatch.setattr(model_codegen, "build_arm", build_arm)
    d = tmp_path / "generated"
    Arm(ArmParams(m2=4.61), directory=d)
    before, start, after = events
    assert start == "(the build starts)"
    m = re.fullmatch(
        r"robotmpc: building the arm's model \(two links, your parameters\) into (.+) \(argument\): about (\d+) s, going by the measured table",
        before,
    )
    assert m and m[1] == str(d), before
    assert int(m[2]) >= 1
    assert (
        after.startswith("robotmpc: built the arm's model (two links, your parameters) into")
        and " s (first use" in after
    )
    # The time it took is recorded with the build, for the next estimate on this machine.
    entry = read_manifest(d)["libraries"][model_codegen.arm_prefix(ArmParams(m2=4.61))]
    took = float(re.search(r" in ([0-9.]+) s \(first use", after)[1])
    assert entry["build_seconds"] == pytest.approx(took, abs=0.06)
    est = locate.estimate_build_seconds("arm", 4, d)
    assert est.source == "earlier builds here" and est.seconds == entry["build_seconds"]


def _manifest(d: Path, entries: list[dict]) -> None:
    d.mkdir(parents=True, exist_ok=True)
    libs = {f"x{i}": e for i, e in enumerate(entries)}
    (d / "manifest.json").write_text(json.dumps({"schema": "robotmpc.generated/1", "libraries": libs}))


def test_the_estimate_prefers_this_machines_builds_to_the_table(tmp_path, own_cache):
    """Bug caught: a constant, or the table alone, whatever this machine took."""
    d = tmp_path / "g"
    table = locate.BUILD_SECONDS_TABLE
    assert locate.estimate_build_seconds("cycle", 14, d) == locate.Estimate(table["cycle"][14], "the measured table")
    # Builds recorded here, of other kinds: the table scaled by how much slower this machine was.
    _manifest(d, [{"kind": "linalg", "parameters": {"nx": 4}, "build_seconds": 3 * table["linalg"][4]}])
    est = locate.estimate_build_seconds("cycle", 14, d)
    assert est.seconds == pytest.approx(3 * table["cycle"][14]) and "scaled" in est.source
    # The same kind and size built here: its time.
    _manifest(d, [{"kind": "cycle", "parameters": {"arm": {"joints": [0] * 7}}, "build_seconds": 50.0}])
    assert locate.estimate_build_seconds("cycle", 14, d) == locate.Estimate(50.0, "earlier builds here")
    # Between measured sizes: between their times.
    between = locate.estimate_build_seconds("cycle", 13, tmp_path / "empty")
    assert table["cycle"][12] < between.seconds < table["cycle"][14] and between.source == "the measured table"
    # An earlier robotmpc version's cache on this machine counts too.
    _manifest(
        own_cache / "robotmpc" / "0123456789abcdef",
        [{"kind": "qp", "parameters": {"n_params": 2}, "build_seconds": 9.0}],
    )
    assert locate.estimate_build_seconds("qp", 2, tmp_path / "empty") == locate.Estimate(9.0, "earlier builds here")
    assert str(locate.Estimate(171.4, "x")) == "about 170 s, going by x"


def test_codegen_announces_each_library_before_building_it(tmp_path, own_cache, monkeypatch):
    """Bug caught: ``robotmpc codegen`` said nothing until a library was built."""
    from robotmpc.native import catalogue, cycle_codegen, qp_codegen

    lines = []

    def stand_in(label):
        def build(directory, cc):
            lines.append(f"(build {label})")
            return {"library": "libnone.so", "functions": {}}

        return build

    for module in (model_codegen, qp_codegen, cycle_codegen):
        monkeypatch.setattr(module, "BUILDERS", {k: stand_in(k) for k in module.BUILDERS})
    catalogue.build_all(tmp_path / "g", report=lines.append, announce=lines.append)
    n = len(model_codegen.BUILDERS) + len(qp_codegen.BUILDERS) + len(cycle_codegen.BUILDERS)
    assert len(lines) == 3 * n
    for i in range(n):
        announced, built, reported = lines[3 * i : 3 * i + 3]
        label = built[len("(build ") : -1]
        assert re.fullmatch(rf"\[{i + 1}/{n}\] building {re.escape(label)}: about \d+ s, going by .+", announced)
        assert reported.startswith(f"{label}: libnone.so")


# (b) the run's time without the build ---------------------------------------


def _copy_library(src: Path, dst: Path, prefix: str) -> None:
    """Put ``prefix``'s files and manifest entry from ``src`` into ``dst``."""
    entry = read_manifest(src)["libraries"][prefix]
    dst.mkdir(parents=True, exist_ok=True)
    for name in [*entry["sources"], entry["library"]]:
        shutil.copy2(src / name, dst / name)
    manifest = read_manifest(dst)
    manifest["libraries"][prefix] = entry
    (dst / "manifest.json").write_text(json.dumps(manifest))


def test_simulate_reports_its_run_time_without_a_first_use_build(tmp_path, own_cache, monkeypatch, capsys):
    """Bug caught: the summary's time included the compile time of the
    libraries built on first use (the controller's, built inside the run)."""
    from robotmpc.control import linalg as linalg_module
    from robotmpc.native.paths import default_directory

    src, d = default_directory(), tmp_path / "generated"
    linalg_prefix = model_codegen.linalg_prefix()
    _copy_library(src, d, model_codegen.arm_prefix(ArmParams()))  # the arm is there; the linear algebra is not
    sleep_s = 2.0

    def slow_build(directory, cc, nx, nu):
        time.sleep(sleep_s)  # a compile that takes its time
        _copy_library(src, Path(directory), linalg_prefix)

    monkeypatch.setattr(linalg_module, "build_linalg", slow_build)
    monkeypatch.setenv("ROBOTMPC_GENERATED_DIR", str(d))
    t0 = time.perf_counter()
    assert main(["simulate", "lq-late", "--backend", "python"]) == 0
    wall = time.perf_counter() - t0
    out = capsys.readouterr().out
    ran = float(re.search(r"\| periods +\| 600 in ([0-9.]+) s", out)[1])
    built = float(re.search(r"\| built first +\| ([0-9.]+) s: the controllers' linear algebra", out)[1])
    assert built >= sleep_s
    assert ran <= wall - sleep_s, out  # the build's seconds are not the run's


# (c) the progress helper -----------------------------------------------------


def _drive(lines, stage="runs", total=20):
    for i in range(total + 1):
        lines(stage, i, total, f"step {i}")


def test_stage_lines_in_a_log_are_milestones_up_to_100_percent():
    """Bug caught: nothing in a CI log or a pipe until the end, or one line per step."""
    out = io.StringIO()
    clock = iter(range(100))
    _drive(StageLines(out, tty=False, prefix="reproduce: ", clock=lambda: float(next(clock))))
    lines = out.getvalue().splitlines()
    assert lines[0] == "reproduce: runs: 0/20 (0%) started"
    assert lines[-1] == "reproduce: runs: 20/20 (100%) done in 21.0 s"
    assert 10 <= len(lines) <= 12 and all(line.startswith("reproduce: runs: ") for line in lines)
    assert "\r" not in out.getvalue()
    pct = [int(re.search(r"\((\d+)%\)", line)[1]) for line in lines]
    assert pct == sorted(pct) and all(b - a >= 10 or b == 100 for a, b in zip(pct, pct[1:], strict=False))


def test_stage_lines_on_a_terminal_redraw_one_line_in_place():
    """Bug caught: a new line per step on a terminal, or a line never ended."""
    out = io.StringIO()
    lines = StageLines(out, tty=True, clock=lambda: 0.0)
    _drive(lines, "runs")
    _drive(lines, "sweep", 5)
    text = out.getvalue()
    assert text.count("\n") == 2  # one finished line per stage
    first, second = text.split("\n")[:2]
    assert first.count("\r") == 21 and first.rstrip("\x1b[K").endswith("step 20")
    assert "runs [####################] 20/20 100%" in first and second.startswith("\rsweep [")


def test_a_log_line_clears_the_line_drawn_first(events):
    out = io.StringIO()
    lines = StageLines(out, tty=True, clock=lambda: 0.0)
    lines("runs", 1, 4)
    logging.getLogger("robotmpc").warning("robotmpc: building something")
    assert out.getvalue().endswith("\r\x1b[K")  # the log line starts at column 0
    lines.close()
    assert "robotmpc: building something" in events


def test_quiet_stage_lines_print_nothing():
    for tty in (True, False):
        out = io.StringIO()
        _drive(StageLines(out, quiet=True, tty=tty))
        assert out.getvalue() == ""


def test_reporting_routes_library_progress_bars_to_the_callback():
    """Library functions draw `progress` bars and never print: inside
    `reporting`, a bar's steps go to the callback under the stage's name."""
    told = []
    with reporting(lambda *a: told.append(a), "robustness"):
        for description in ("robustness", "sweep", "sweep"):
            with progress(2, description) as bar:
                bar.advance(note="a")
                bar()
        with progress(3, "payload limits") as bar:  # an upper bound: it ends at 100% anyway
            bar()
    labels = list(dict.fromkeys(t[0] for t in told))
    assert labels == ["robustness", "robustness (sweep)", "robustness (sweep 2)", "robustness (payload limits)"]
    assert told[:3] == [("robustness", 0, 2, ""), ("robustness", 1, 2, "a"), ("robustness", 2, 2, "")]
    assert told[-1] == ("robustness (payload limits)", 3, 3, "")
    with reporting(lambda *a: told.append(a)), progress(1, "off", enabled=False) as bar:
        bar()
    assert told[-1][0] != "off"  # a bar not enabled is not told either
    with reporting(lambda *a: told.append(a)), progress(1, "panda runs") as bar:  # no stage: the bar's own name
        bar()
    assert told[-1] == ("panda runs", 1, 1, "")


# (d) robotmpc reproduce -----------------------------------------------------


def test_reproduce_shows_a_progress_line_per_stage_on_stderr(tmp_path, monkeypatch, capsys):
    """Bug caught: ``robotmpc reproduce --no-sweep`` ran for minutes with no
    output until the claims. The six paper runs are cut to 0.3 s of
    simulated time each and their figures left out, to keep this fast; the
    stages are the real ones."""
    from robotmpc.experiments import reproduce as rp

    real = rp.run_scenario
    monkeypatch.setattr(rp, "run_scenario", lambda sc, *a: real(dataclasses.replace(sc, duration=0.3), *a))
    monkeypatch.setattr(rp, "plot_run", lambda record, path: Path(path))  # the figures take seconds each
    assert main(["reproduce", "--no-sweep", "--no-robustness", "--out", str(tmp_path / "r")]) == 0
    out, err = capsys.readouterr()
    stages = [line for line in err.splitlines() if line.startswith("reproduce: ")]
    assert stages[0] == "reproduce: runs: 0/6 (0%) started"
    assert "reproduce: runs: 3/6 (50%) after" in "\n".join(stages)
    assert re.search(r"^reproduce: runs: 6/6 \(100%\) done in [0-9.]+ s$", err, re.M)
    assert re.search(r"^reproduce: claims: 1/1 \(100%\) done in", err, re.M)
    assert "wrote" in out and "reproduce:" not in out  # the claims on stdout, the progress on stderr
    capsys.readouterr()
    assert main(["reproduce", "--no-sweep", "--no-robustness", "--quiet", "--out", str(tmp_path / "q")]) == 0
    out, err = capsys.readouterr()
    assert "reproduce: " not in err and "wrote" in out  # --quiet: no progress, the claims still print
