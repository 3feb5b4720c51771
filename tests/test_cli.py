"""The command line and the reproduce outputs (schemas others will read)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from robotmpc.cli import main
from robotmpc.control import CycleLinearAlgebra
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.reproduce import REPRODUCE_SCHEMA
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.experiments.sweep import sweep

CLAIM_IDS = [
    "lq-unstable-late",
    "lm-stable-late",
    "lmt-stable-late",
    "lmt-cheaper-than-lm-late",
    "alpha-returns-to-zero",
    "lm-fails-early",
    "lmt-stable-early",
]


def test_simulate_writes_run_and_plot(tmp_path, capsys):
    out, png = tmp_path / "run.json", tmp_path / "run.png"
    rc = main(
        [
            "simulate",
            str(PAPER_SCENARIO_DIR / "lm-early.toml"),
            "--controller",
            "lmt",
            "--out",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert rc == 0
    rec = json.loads(out.read_text())
    assert rec["schema"] == "robotmpc.run/1" and rec["config"]["controller"] == "lmt"
    assert len(rec["trace"]["t"]) == 600
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "lm-early: LMT on the c backend" in capsys.readouterr().out
    assert rec["config"]["backend"] == "c"


def test_simulate_takes_the_backend_and_both_give_the_same_run(tmp_path, capsys):
    recs = {}
    for backend in ("python", "c"):
        out = tmp_path / f"{backend}.json"
        assert (
            main(["simulate", str(PAPER_SCENARIO_DIR / "lmt-late.toml"), "--backend", backend, "--out", str(out)]) == 0
        )
        recs[backend] = json.loads(out.read_text())
        assert recs[backend]["config"]["backend"] == backend
        assert f"lmt-late: LMT on the {backend} backend" in capsys.readouterr().out
    assert recs["c"]["summary"]["J"] == pytest.approx(recs["python"]["summary"]["J"], rel=1e-8)
    assert recs["c"]["trace"]["status"] == recs["python"]["trace"]["status"]
    with pytest.raises(SystemExit):
        main(
            [
                "simulate",
                str(PAPER_SCENARIO_DIR / "lmt-late.toml"),
                "--backend",
                "fortran",
                "--out",
                str(tmp_path / "x.json"),
            ]
        )


def test_a_scenario_file_names_its_backend(tmp_path):
    from robotmpc.experiments.scenario_schema import ScenarioError
    from robotmpc.experiments.scenarios import load_scenario

    text = (PAPER_SCENARIO_DIR / "lmt-late.toml").read_text()
    assert load_scenario(PAPER_SCENARIO_DIR / "lmt-late.toml").backend == "c"  # the default
    f = tmp_path / "s.toml"
    f.write_text(text.replace('policy = "saturate"', 'policy = "saturate"\nbackend = "python"'))
    assert load_scenario(f).backend == "python"
    f.write_text(text.replace('policy = "saturate"', 'policy = "saturate"\nbackend = "fortran"'))
    with pytest.raises(ScenarioError, match=r"\[controller\] backend must be one of \('c', 'python'\)"):
        load_scenario(f)


def test_simulate_reports_a_bad_file_without_a_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nname = 'x'\n")
    assert main(["simulate", str(bad), "--out", str(tmp_path / "r.json")]) == 2
    assert "error" in capsys.readouterr().err


def test_reproduce_writes_results_runs_and_figures(reproduced):
    out, res = reproduced
    data = json.loads((out / "results.json").read_text())
    assert data["schema"] == REPRODUCE_SCHEMA
    assert [c["id"] for c in data["claims"]] == CLAIM_IDS
    for c in data["claims"]:
        assert isinstance(c["holds"], bool) and c["evidence"] and c["text"]
    assert {r["scenario"] for r in data["runs"]} == {s.name for s in paper_scenarios()}
    for r in data["runs"]:
        assert json.loads((out / r["run_file"]).read_text())["schema"] == "robotmpc.run/1"
        assert (out / r["figure_file"]).exists()
        for key in ("scenario", "controller", "figure", "summary"):
            assert key in r
    md = (out / "results.md").read_text()
    assert all(cid in md for cid in CLAIM_IDS)


def test_sweep_brackets_the_limit(arm):
    """A tiny sweep (LQ, late window, grid 0 / 0.2 / 0.4, four bisection steps).

    With LQ's pinned late-window limit 0.2844 (stable below, unstable above),
    bisecting [0.2, 0.4] by hand gives 0.3 unstable, 0.25 stable, 0.275
    stable, 0.2875 unstable: the bracket is exactly [0.275, 0.2875]."""
    sc = next(s for s in paper_scenarios() if s.name == "lq-late")
    la = CycleLinearAlgebra()
    sw = sweep({"late": sc}, arm, la, controllers=("lq",), grid=[0.0, 0.2, 0.4], bisection_steps=4, progress=False)
    assert sw["windows"]["late"]["brackets"]["lq"] == pytest.approx([0.275, 0.2875], abs=1e-12)
    assert sw["windows"]["late"]["limits"]["lq"] == pytest.approx(0.275, abs=1e-12)
    assert sw["windows"]["late"]["grid"]["lq"]["stable"] == [True, True, False]
    assert sw["windows"]["late"]["grid"]["lq"]["verdict"] == ["stable", "stable", "diverged"]
    lo, hi = 0.275, 0.2875
    # Independently: stable at the limit, unstable at the bracket's top.
    from robotmpc.experiments.runs import run_scenario
    from robotmpc.sim.disturbance import Disturbance

    for amp, expected in ((lo, True), (hi, False)):
        d = Disturbance("state", 3.2, 3.4, (0.0, amp, 0.0, amp))
        assert run_scenario(sc.with_disturbance(d), arm, la).summary.stable is expected


@pytest.mark.parametrize(
    "problem, message",
    [
        ("missing", "nowhere.toml: no such scenario file"),
        ("unwritable", "r.json: it is a directory; name a file to write"),
        ("out-of-contract", "disturbance.amplitude is outside its bound"),
    ],
)
def test_every_user_facing_error_is_one_line_and_exit_code_2(tmp_path, capsys, problem, message):
    from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR

    src = PAPER_SCENARIO_DIR / "lmt-late.toml"
    f, out = src, tmp_path / "r.json"
    if problem == "missing":
        f = tmp_path / "nowhere.toml"
    elif problem == "unwritable":
        out.mkdir()
    else:
        f = tmp_path / "s.toml"
        f.write_text(src.read_text().replace("amplitude = [0.0, 0.32, 0.0, 0.32]", "amplitude = [0.0, 1e9, 0.0, 0]"))
    assert main(["simulate", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robotmpc simulate: error: ") and message in err and err.count("\n") == 1


# ------------------------------------------------------------------ the CLI that teaches (issue 13)
def test_version_and_every_help_has_an_example(capsys):
    from robotmpc._version import __version__

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"robotmpc {__version__}"
    for cmd in ("simulate", "scenarios", "plot", "reproduce", "codegen", "map", "study", "bench", "stress"):
        with pytest.raises(SystemExit) as e:
            main([cmd, "--help"])
        out = capsys.readouterr().out
        assert e.value.code == 0 and "example" in out and f"robotmpc {cmd}" in out, cmd


def test_scenarios_lists_every_bundled_file(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    names = sorted(p.stem for p in PAPER_SCENARIO_DIR.glob("*.toml"))
    paper = {f"{c}-{w}" for c in ("lq", "lm", "lmt") for w in ("late", "early")}
    robots = {f"{r}-{c}-{w}" for r in ("panda", "ur5") for c in ("lq", "lm", "lmt", "mpc") for w in ("late", "torque")}
    assert set(names) == paper | robots and all(f"| {n} " in out for n in names)
    assert "state 3.2-3.4 s" in out and "state 0.75-0.95 s" in out and "torque 3.2-3.4 s" in out
    rows = [line for line in out.splitlines() if line.startswith("| ") and (" state " in line or " torque " in line)]
    assert len(rows) == len(names)  # one line each (the description cut to the width, not wrapped)
    assert sum(" panda " in r for r in rows) == 8 and sum(" paper " in r for r in rows) == 6


def test_simulate_by_name_without_out_prints_the_summary_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "lq-late"]) == 0
    out = capsys.readouterr().out
    pinned = tomllib.loads((Path(__file__).parent / "pinned" / "paper.toml").read_text())["scenarios"]["lq-late"]
    assert "lq-late: LQ on the c backend" in out and "| verdict " in out and pinned["verdict"] in out
    assert f"{pinned['J']:.1f}" in out and "max tracking error [rad]" in out
    assert list(tmp_path.iterdir()) == []


def test_plot_redraws_a_saved_run_and_refuses_other_files(tmp_path, capsys):
    run = tmp_path / "run.json"
    assert main(["simulate", "lmt-early", "--out", str(run)]) == 0
    png = tmp_path / "again.png"
    assert main(["plot", str(run), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert main(["plot", str(run)]) == 0  # without --out: beside the record, its name with .png
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    other = tmp_path / "other.json"
    other.write_text('{"schema": "robotmpc.study/1"}')
    capsys.readouterr()
    assert main(["plot", str(other), "--out", str(tmp_path / "x.png")]) == 2
    assert "not a run record" in capsys.readouterr().err and not (tmp_path / "x.png").exists()


@pytest.mark.parametrize(
    "typed, suggested",
    [("lmt_late", "'lmt-late'"), ("lmt-lat", "'lmt-late'"), ("panda-lmt-torqe", "'panda-lmt-torque'")],
)
def test_a_mistyped_scenario_name_gets_the_closest_bundled_names(capsys, typed, suggested):
    assert main(["simulate", typed]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"bundled scenario {typed!r}; did you mean {suggested}" in err
    assert main(["map", "--base", typed, "--out", "nowhere"]) == 2
    assert f"did you mean {suggested}" in capsys.readouterr().err


def test_help_texts_name_no_issue_and_cut_no_list_at_a_hyphen(capsys):
    import re

    for cmd in ("simulate", "scenarios", "robots", "plot", "reproduce", "codegen", "map", "study", "bench", "stress"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        out = capsys.readouterr().out
        assert not re.search(r"issue \d+", out), cmd
        assert not re.search(r"[a-z]-\n", out), cmd  # a word cut at its hyphen at a line's end
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    assert "lq,lm,lmt,mpc,lq-python,lm-python" in capsys.readouterr().out


def test_python_m_robotmpc_is_the_command_line():
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "robotmpc", "--version"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.startswith("robotmpc ")


def test_the_output_directories_have_defaults():
    from robotmpc.cli import parser

    ap = parser()
    assert ap.parse_args(["map"]).out == Path("results/map")
    assert ap.parse_args(["study"]).out == Path("results/study")
    assert ap.parse_args(["reproduce"]).out == Path("results")


def test_codegen_names_a_missing_compiler(tmp_path, capsys):
    assert main(["codegen", "--dir", str(tmp_path / "g"), "--cc", "no-such-cc"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "looked for 'no-such-cc'" in err


def test_load_scenario_takes_a_bundled_name_as_the_command_line_does(tmp_path, monkeypatch):
    from robotmpc import load_scenario
    from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
    from robotmpc.experiments.scenario_schema import ScenarioError

    by_name, by_path = load_scenario("lmt-late"), load_scenario(PAPER_SCENARIO_DIR / "lmt-late.toml")
    assert by_name.name == by_path.name == "lmt-late" and by_name.source == by_path.source
    with pytest.raises(ScenarioError, match="did you mean 'lmt-late'"):
        load_scenario("lmt_late")
    # A file of that name here is the user's, not the bundled one.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "lmt-late").write_text((PAPER_SCENARIO_DIR / "lq-late.toml").read_text())
    assert load_scenario("lmt-late").controller == "lq"


def test_codegen_and_bench_help_show_a_urdf_of_ones_own(capsys):
    """Your own robot is first class: both take --robot PATH with --joints and --locked, with an
    example (tests/test_own_robot_cli.py runs them)."""
    for cmd in ("codegen", "bench"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        out = capsys.readouterr().out
        assert "--joints" in out and "--locked" in out and "URDF" in out, cmd
        example = out.split("example", 1)[1]
        assert f"robotmpc {cmd} --robot my_arm.urdf --joints " in example and "--locked " in example, cmd
