"""The benchmark's peers (full MPC, naive LMT) and a brief benchmark run.

No assertion here is about time: the benchmark runs a few hundred cycles so
that it cannot rot, and its record is checked for the schema fields.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from peer_cases import Started, recording_run

from robotmpc.bench.bench_command import main as bench_main
from robotmpc.bench.latency import BENCH_SCHEMA
from robotmpc.control import LMT, ControllerConfig, CycleLinearAlgebra
from robotmpc.control.mpc import MPC
from robotmpc.control.naive import CasadiModel, NaiveLinearAlgebra
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.sim.simulation import simulate


@pytest.fixture(scope="module")
def late():
    return next(s for s in paper_scenarios() if s.name == "lmt-late")


def test_naive_lmt_is_the_same_algorithm(arm, late):
    """scipy + CasADi-call LMT and the generated pipeline give the same closed loop."""
    fast = simulate(
        arm,
        LMT(late.controller_config, arm=arm, linalg=CycleLinearAlgebra()),
        late.trajectory,
        late.disturbance,
        late.duration,
        late.stability,
    )
    naive = simulate(
        arm,
        LMT(late.controller_config, arm=CasadiModel(arm), linalg=NaiveLinearAlgebra()),
        late.trajectory,
        late.disturbance,
        late.duration,
        late.stability,
    )
    assert fast.trace.status == naive.trace.status
    np.testing.assert_allclose(naive.trace.x, fast.trace.x, atol=1e-6)
    assert naive.summary.J == pytest.approx(fast.summary.J, rel=1e-6)


def test_mpc_respects_the_limits_and_is_no_worse_than_lmt_on_its_own_horizon(arm, late):
    """One cycle: the MPC plan meets the box, and its predicted cost (over the
    horizon with terminal P_LQ) is <= the LMT plan's cost (the LMT plan is a
    feasible point of the MPC problem)."""
    A, B = arm.linearize([0.3, 0.0, -0.4, 0.0], [35.0, 9.0])
    cfg = late.controller_config
    U = np.tile([35.0, 9.0], (cfg.horizon, 1))
    dx = np.array([0.3, 2.0, 0.3, 2.0])
    m = MPC(cfg).compute(dx, U, model=(A, B))
    lmt = LMT(cfg).compute(dx, U, model=(A, B))
    assert m.status.value == "optimal-constrained" and lmt.status.value == "optimal-constrained"
    assert np.all(np.abs(U[0] + m.du) <= cfg.u_max + 1e-6)
    assert m.cost <= lmt.cost * (1 + 1e-4)
    # Where the LQ plan meets the limits, both are the LQ optimum: equal costs.
    dx = np.array([0.2, 1.5, 0.2, 1.5])
    m = MPC(cfg).compute(dx, U, model=(A, B))
    lmt = LMT(cfg).compute(dx, U, model=(A, B))
    assert lmt.status.value == "optimal-unconstrained"
    assert m.cost == pytest.approx(lmt.cost, rel=1e-5)
    np.testing.assert_allclose(m.du, lmt.du, atol=1e-3)


def test_mpc_refuses_state_bounds():
    with pytest.raises(ValueError, match="state bounds"):
        MPC(ControllerConfig(x_min=[-1, -5, -1, -5], x_max=[1, 5, 1, 5]))


def test_brief_benchmark_record_has_the_fields(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench_main(["--cycles", "300", "--do-mpc-cycles", "30", "--floor-passes", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["schema"] == BENCH_SCHEMA
    for key in ("cpu", "cores", "python", "packages"):
        assert key in data["machine"]
    assert set(data["controllers"]) == {
        "lq",
        "lm",
        "lmt",
        "mpc",
        "lq-python",
        "lm-python",
        "lmt-python",
        "mpc-python",
        "naive",
        "do-mpc",
    }
    for name, c in data["controllers"].items():
        assert data["cycles"][name] >= (30 if name == "do-mpc" else 300)
        assert set(c["total_us"]) == {"min", "p50", "p99", "p999", "max"}
        t = c["total_us"]
        assert 0 < t["min"] <= t["p50"] <= t["p99"] <= t["p999"] <= t["max"]
        assert set(c["phases_us"]) == {"model", "gains", "cost_matrix", "constraints", "qp"}
        for key in ("misses_10ms", "misses_1ms", "J"):
            assert key in c
    for key in (
        "lmt_c_speedup_over_python_p50",
        "lq_c_speedup_over_python_p99",
        "mpc_c_speedup_over_python_p50",
        "lmt_speedup_over_mpc_p50",
        "lmt_speedup_over_mpc_python_p50",
        "lmt_speedup_over_do_mpc_p50",
    ):
        assert key in data["ratios"], key
    # Partial runs of 50 cycles each: no J, and no ratio of J (issue 19).
    assert "J_lmt_over_J_mpc" not in data["ratios"] and all(c["J"] is None for c in data["controllers"].values())
    # The same runs on both backends: the same cost so far.
    for c in ("lq", "lm", "lmt", "mpc"):
        partial = data["controllers"][c]["J_partial_by_scenario"]
        assert len(partial) == 6
        for sc, J in partial.items():
            assert J == pytest.approx(data["controllers"][f"{c}-python"]["J_partial_by_scenario"][sc], rel=1e-8)
    floor = data["c_floor"]
    assert floor["bit_identical_to_python_call"] is True and floor["failures"] == 0
    assert set(floor["controllers"]) == {"lq", "lm", "lmt"}
    printed = capsys.readouterr().out
    assert "lmt-python" in printed and "pure C floor" in printed


def test_benchmark_rejects_unknown_controllers():
    with pytest.raises(SystemExit):
        bench_main(["--controllers", "lqr"])


# ------------------------------------------------------------------ issue 19, item 6
def test_a_brief_benchmark_says_J_is_not_measured(tmp_path, capsys):
    """Six cycles (one per scenario, before any disturbance): the J column
    used to read 0 for every controller and J_lmt_over_J_mpc 1.00."""
    out = tmp_path / "bench.json"
    argv = ["--cycles", "6", "--controllers", "lmt,mpc", "--floor-passes", "0", "--json", str(out)]
    assert bench_main(argv) == 0
    data = json.loads(out.read_text())
    for c in ("lmt", "mpc"):
        d = data["controllers"][c]
        assert d["J"] is None and d["J_by_scenario"] == {} and d["stable_by_scenario"] == {}
        assert "fewer than one pass of 3600" in d["J_not_measured"] and len(d["J_partial_by_scenario"]) == 6
    assert not any(k.startswith("J_") for k in data["ratios"])
    printed = capsys.readouterr().out
    rows = [line.split() for line in printed.splitlines() if line.split()[:1] in (["lmt"], ["mpc"])][:2]
    assert [r[-1] for r in rows] == ["-", "-"]  # the J column
    assert "J: not measured (--cycles 6 is fewer than one pass of 3600, every scenario run whole;" in printed
    assert "J_lmt_over_J_mpc" not in printed


def test_a_full_pass_measures_J_of_whole_runs(tmp_path, arm, late):
    """One pass (3600 cycles): J is the six whole runs' cost, the same as a
    plain run of each scenario; the ratio of J is there."""
    from robotmpc.experiments.runs import run_scenario

    out = tmp_path / "bench.json"
    assert bench_main(["--cycles", "3600", "--controllers", "lmt,mpc", "--floor-passes", "0", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    lmt, mpc = data["controllers"]["lmt"], data["controllers"]["mpc"]
    assert lmt["J_not_measured"] is None and lmt["J_partial_by_scenario"] == {} and len(lmt["J_by_scenario"]) == 6
    assert lmt["J_by_scenario"]["lmt-late"] == pytest.approx(run_scenario(late, arm).summary.J, rel=1e-9)
    assert lmt["J"] == pytest.approx(sum(lmt["J_by_scenario"].values()), rel=1e-12)
    assert data["ratios"]["J_lmt_over_J_mpc"] == pytest.approx(lmt["J"] / mpc["J"], rel=1e-12)
    assert data["ratios"]["J_lmt_over_J_mpc_by_scenario"]


def test_a_missing_do_mpc_is_said(monkeypatch, capsys):
    """Without the peers extra, the default run says it leaves do-mpc out and how to get it."""
    import tomllib
    from pathlib import Path

    import robotmpc.bench.latency as bench

    ran = {}
    run = recording_run(ran)
    monkeypatch.setattr(bench, "available", lambda names=bench.ALL: tuple(n for n in names if n != "do-mpc"))
    monkeypatch.setattr(bench, "run", run)
    with pytest.raises(Started):
        bench_main(["--cycles", "6"])
    assert "do-mpc" not in ran["controllers"] and "lmt" in ran["controllers"]
    err = capsys.readouterr().err
    assert err == "robotmpc bench: do-mpc skipped: its package is not installed (pip install 'robotmpc[peers]')\n"
    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert any(d.startswith("do-mpc") for d in pyproject["project"]["optional-dependencies"]["peers"])
    with pytest.raises(SystemExit) as e:
        bench_main(["--controllers", "lmt,do-mpc"])
    assert e.value.code == 2 and "pip install 'robotmpc[peers]'" in capsys.readouterr().err
