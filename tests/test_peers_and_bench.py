"""The benchmark's peers (full MPC, naive LMT) and a brief benchmark run.

No assertion here is about time: the benchmark runs a few hundred cycles so
that it cannot rot, and its record is checked for the schema fields.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from robotmpc.bench import BENCH_SCHEMA
from robotmpc.bench import main as bench_main
from robotmpc.controllers import LMT, ControllerConfig, CycleLinearAlgebra
from robotmpc.controllers.mpc import MPC
from robotmpc.controllers.naive import CasadiModel, NaiveLinearAlgebra
from robotmpc.scenarios import paper_scenarios
from robotmpc.simulation import simulate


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
        "J_lmt_over_J_mpc",
    ):
        assert key in data["ratios"], key
    # The same runs on both backends: the same J (partial runs of 50 cycles each here).
    for c in ("lq", "lm", "lmt", "mpc"):
        for sc, J in data["controllers"][c]["J_by_scenario"].items():
            assert J == pytest.approx(data["controllers"][f"{c}-python"]["J_by_scenario"][sc], rel=1e-8)
    floor = data["c_floor"]
    assert floor["bit_identical_to_python_call"] is True and floor["failures"] == 0
    assert set(floor["controllers"]) == {"lq", "lm", "lmt"}
    printed = capsys.readouterr().out
    assert "lmt-python" in printed and "pure C floor" in printed


def test_benchmark_rejects_unknown_controllers():
    with pytest.raises(SystemExit):
        bench_main(["--controllers", "lqr"])
