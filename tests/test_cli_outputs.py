"""Where outputs go (issue 19): pipes, devices, links and directories as
targets, the umask, output paths checked before a long run, malformed run
records, one-line usage errors."""

from __future__ import annotations

import copy
import json
import os
import select
import stat
import threading
from pathlib import Path

import pytest

from robotmpc.cli import main
from robotmpc.runtime import files


@pytest.fixture(scope="module")
def record(tmp_path_factory) -> dict:
    """A real lmt-late run record, written by ``robotmpc simulate --out``."""
    out = tmp_path_factory.mktemp("rec") / "run.json"
    assert main(["simulate", "lmt-late", "--out", str(out)]) == 0
    return json.loads(out.read_text())


def _one_error_line(err: str, prog: str) -> None:
    assert err.startswith(f"{prog}: error: ") and err.count("\n") == 1 and err.endswith("\n"), err


@pytest.fixture
def umask():
    """Set the umask for one test, restored after it."""
    old = os.umask(0o022)
    os.umask(old)
    yield os.umask
    os.umask(old)


# ------------------------------------------------------------------ 1. special targets
class _FifoReader(threading.Thread):
    """Reads a FIFO (opened here, without blocking) until told to stop; a
    writer that never comes (the FIFO replaced by a file) does not hang it."""

    def __init__(self, path: Path):
        super().__init__(daemon=True)
        self.fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        self.data = bytearray()
        self.stop = threading.Event()

    def run(self):
        try:
            while True:
                stopping = self.stop.is_set()
                ready, _, _ = select.select([self.fd], [], [], 0.05)
                chunk = os.read(self.fd, 1 << 16) if ready else b""
                self.data += chunk
                if stopping and not chunk:
                    return
        finally:
            os.close(self.fd)


def test_out_to_a_fifo_writes_through_it(tmp_path, capsys):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    reader = _FifoReader(fifo)
    reader.start()
    try:
        rc = main(["simulate", "lmt-late", "--out", str(fifo)])
    finally:
        reader.stop.set()
        reader.join(timeout=30)
    assert rc == 0, capsys.readouterr().err
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode), "the FIFO was replaced"
    rec = json.loads(bytes(reader.data))
    assert rec["schema"] == "robotmpc.run/1" and len(rec["trace"]["t"]) == 600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe.json"]  # no temporary left


@pytest.mark.skipif(not stat.S_ISCHR(os.stat("/dev/null").st_mode), reason="no /dev/null device here")
def test_out_and_plot_to_dev_null_write_through_it(tmp_path, record, capsys):
    assert main(["simulate", "lmt-late", "--out", "/dev/null", "--plot", "/dev/null"]) == 0
    run = tmp_path / "run.json"
    run.write_text(json.dumps(record))
    assert main(["plot", str(run), "--out", "/dev/null"]) == 0
    files.write_bytes("/dev/null", b"x")
    assert stat.S_ISCHR(os.lstat("/dev/null").st_mode)
    assert "wrote run record /dev/null" in capsys.readouterr().out


@pytest.mark.skipif(
    not os.path.exists("/dev/full") or not stat.S_ISCHR(os.stat("/dev/full").st_mode), reason="no /dev/full here"
)
def test_out_to_dev_full_is_a_one_line_error_and_stays_a_device(capsys):
    assert main(["simulate", "lmt-late", "--out", "/dev/full"]) == 2
    err = capsys.readouterr().err
    _one_error_line(err, "robotmpc simulate")
    assert "No space left on device" in err
    assert stat.S_ISCHR(os.lstat("/dev/full").st_mode)


def test_a_symlink_stays_a_link_and_its_target_is_replaced(tmp_path, umask, capsys):
    umask(0o022)
    real = tmp_path / "data" / "real.json"
    real.parent.mkdir()
    real.write_text("old\n")
    os.chmod(real, 0o640)
    link = tmp_path / "link.json"
    link.symlink_to(Path("data") / "real.json")
    assert main(["simulate", "lmt-late", "--out", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == str(Path("data") / "real.json")
    assert json.loads(real.read_text())["schema"] == "robotmpc.run/1"
    assert stat.S_IMODE(os.stat(real).st_mode) == 0o640  # the replaced file keeps its mode
    assert sorted(p.name for p in real.parent.iterdir()) == ["real.json"]
    # A dangling link: its target is created.
    dangling = tmp_path / "dangling.txt"
    dangling.symlink_to(tmp_path / "new.txt")
    files.write_text(dangling, "made\n")
    assert dangling.is_symlink() and (tmp_path / "new.txt").read_text() == "made\n"


def test_a_directory_target_is_refused_in_one_line_before_the_run(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    assert main(["simulate", "lmt-late", "--out", str(d)]) == 2
    out, err = capsys.readouterr()
    _one_error_line(err, "robotmpc simulate")
    assert f"cannot write {d}: it is a directory" in err and out == ""  # refused before the run
    assert d.is_dir() and list(d.iterdir()) == []
    link = tmp_path / "to-dir.json"
    link.symlink_to(d)
    assert main(["simulate", "lmt-late", "--plot", str(link)]) == 2
    assert f"cannot write {link} (a link to {d}): it is a directory" in capsys.readouterr().err
    with pytest.raises(files.OutputPathError, match="is a directory"):
        files.write_text(d, "x")


def test_check_target_applies_the_same_rules(tmp_path):
    import socket

    assert files.check_target(tmp_path / "new" / "deeper" / "r.json") == tmp_path / "new" / "deeper" / "r.json"
    (tmp_path / "f").write_text("x")
    files.check_target(tmp_path / "f")
    with pytest.raises(files.OutputPathError, match="a part of its directory is a file"):
        files.check_target(tmp_path / "f" / "r.json")
    sock_path = tmp_path / "s.sock"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(sock_path))
        with pytest.raises(files.OutputPathError, match="it is a socket"):
            files.check_target(sock_path)
        with pytest.raises(OSError, match="it is a socket"):
            files.write_text(sock_path, "x")
    os.mkfifo(tmp_path / "p")
    assert files.check_target(tmp_path / "p") == tmp_path / "p"  # written through, no reader needed to check


# ------------------------------------------------------------------ 2. the umask
@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_outputs_follow_the_umask(tmp_path, umask, mask, mode):
    umask(mask)
    files.write_text(tmp_path / "a.txt", "x")
    files.write_bytes(tmp_path / "sub" / "b.bin", b"x")
    assert main(["simulate", "lmt-late", "--out", str(tmp_path / "run.json")]) == 0
    for name in ("a.txt", "sub/b.bin", "run.json"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == mode, name


def test_a_replaced_file_keeps_its_mode(tmp_path, umask):
    umask(0o077)
    target = tmp_path / "r.txt"
    target.write_text("old")
    os.chmod(target, 0o664)
    files.write_text(target, "new")
    assert target.read_text() == "new" and stat.S_IMODE(os.stat(target).st_mode) == 0o664


# ------------------------------------------------------------------ 3. outputs checked before a long run
def test_stress_and_bench_refuse_a_directory_before_running(tmp_path, capsys, monkeypatch):
    import robotmpc.bench.latency
    import robotmpc.bench.stress

    def never(*a, **k):
        raise AssertionError("the run started")

    monkeypatch.setattr(robotmpc.bench.stress, "stress", never)
    monkeypatch.setattr(robotmpc.bench.latency, "run", never)
    for argv, prog in (
        (["stress", "--cycles", "5", "--json", str(tmp_path)], "robotmpc stress"),
        (["stress", f"--json={tmp_path}"], "robotmpc stress"),
        (["bench", "--cycles", "5", "--json", str(tmp_path)], "robotmpc bench"),
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        _one_error_line(err, prog)
        assert f"cannot write {tmp_path}: it is a directory" in err


# ------------------------------------------------------------------ 4. malformed run records
def _drop(*keys):
    def edit(r):
        d = r
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]

    return edit


def _set(value, *keys):
    def edit(r):
        d = r
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value(d[keys[-1]]) if callable(value) else value

    return edit


@pytest.mark.parametrize(
    "edit, message",
    [
        (_drop("trace"), "the key 'trace' is missing"),
        (_drop("trace", "x"), "the key trace.x is missing"),
        (_drop("summary", "J"), "the key summary.J is missing"),
        (_drop("config", "disturbance", "t_on"), "the key config.disturbance.t_on is missing"),
        (_set(lambda u: u[:-1], "trace", "u"), "trace.u has shape 599 x 2, expected 600 x 2"),
        (_set(lambda a: a[:10], "trace", "alpha"), "trace.alpha has shape 10, expected 600"),
        (_set(lambda x: [row[:3] for row in x], "trace", "x"), "trace.x has shape 600 x 3, expected 600 x 4"),
        (_set(lambda x: [x[0][:3]] + x[1:], "trace", "x_nominal"), "trace.x_nominal has rows of different lengths"),
        (_set(lambda b: ["high"] + b[1:], "trace", "beta"), "trace.beta must hold only numbers"),
        (_set("35, 9", "config", "u_max"), "config.u_max must be numbers"),
        (_set([], "trace"), "trace must be an object"),
        (_set("yes", "summary", "stable"), "summary.stable must be true or false"),
        (_set(None, "summary", "J"), "summary.J must be a number"),
        (_set(3, "config", "controller"), "config.controller must be a string"),
    ],
)
def test_plot_names_what_is_wrong_with_a_malformed_record(tmp_path, record, capsys, edit, message):
    bad = copy.deepcopy(record)
    edit(bad)
    run = tmp_path / "bad-run.json"
    run.write_text(json.dumps(bad))
    png = tmp_path / "x.png"
    assert main(["plot", str(run), "--out", str(png)]) == 2
    err = capsys.readouterr().err
    _one_error_line(err, "robotmpc plot")
    assert f"{run}: {message}" in err and not png.exists()


def test_plot_run_raises_a_value_error_for_a_malformed_record(tmp_path, record):
    from robotmpc.experiments.figures import plot_run

    bad = copy.deepcopy(record)
    bad["trace"]["t"] = bad["trace"]["t"][:5]
    with pytest.raises(ValueError, match=r"trace.x has shape 600 x 4, expected 5 x 4 \(trace.t has 5 samples\)"):
        plot_run(bad, tmp_path / "x.png")


# ------------------------------------------------------------------ 5. usage errors in one line
@pytest.mark.parametrize(
    "argv, prog, message",
    [
        ([], "robotmpc", "the following arguments are required: COMMAND"),
        (["fly"], "robotmpc", "invalid choice: 'fly'"),
        (["simulate"], "robotmpc simulate", "the following arguments are required: scenario"),
        (["simulate", "lmt-late", "--backend", "fortran"], "robotmpc simulate", "invalid choice: 'fortran'"),
        (["plot"], "robotmpc plot", "the following arguments are required: run"),
        (["map", "--out", "m", "--onsets", "1:2"], "robotmpc map", "expected START:STOP:STEP"),
        (["study", "--out", "s", "--samples", "many"], "robotmpc study", "invalid int value: 'many'"),
        (["bench", "--controllers", "lqr"], "robotmpc bench", "unknown controllers ['lqr']"),
        (["bench", "--cycles", "0"], "robotmpc bench", "--cycles must be positive"),
        (["bench", "--cycles"], "robotmpc bench", "expected one argument"),
    ],
)
def test_every_usage_error_is_one_line_and_exit_code_2(capsys, argv, prog, message):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    out, err = capsys.readouterr()
    _one_error_line(err, prog)
    assert message in err and f"(see {prog} --help)" in err and out == ""


def test_the_stress_script_refuses_a_directory_before_running_and_its_usage_errors_are_one_line(
    tmp_path, capsys, monkeypatch
):
    """benchmarks/stress.py (= python -m robotmpc.bench.stress) has its own parser."""
    import robotmpc.bench.stress

    def never(*a, **k):
        raise AssertionError("the run started")

    monkeypatch.setattr(robotmpc.bench.stress, "stress", never)
    assert robotmpc.bench.stress.main(["--cycles", "5", "--json", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    _one_error_line(err, "robotmpc stress")
    assert f"cannot write {tmp_path}: it is a directory" in err
    with pytest.raises(SystemExit) as e:
        robotmpc.bench.stress.main(["--cycles", "many"])
    assert e.value.code == 2
    _one_error_line(capsys.readouterr().err, "robotmpc stress")
