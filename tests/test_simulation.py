"""The closed loop's invariants, the scenario files and the run records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robotmpc.control import LM, LMT, LQ, CycleLinearAlgebra
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.runs import RUN_SCHEMA, run_record, run_scenario
from robotmpc.experiments.scenario_schema import ScenarioError
from robotmpc.experiments.scenarios import load_scenario, paper_scenarios
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.simulation import measured_cost, simulate
from robotmpc.sim.trajectory import QuinticTrajectory, nominal


@pytest.fixture(scope="module")
def linalg():
    return CycleLinearAlgebra()


@pytest.fixture(scope="module")
def scenarios():
    return {s.name: s for s in paper_scenarios()}


@pytest.fixture(scope="module")
def runs(arm, linalg, scenarios):
    """Every paper scenario, run once for the module."""
    return {name: run_scenario(sc, arm, linalg) for name, sc in scenarios.items()}


def test_quintic_is_rest_to_rest_and_differentiates_consistently():
    tr = QuinticTrajectory((-0.8, 0.6), (0.9, -0.9), 0.5, 4.5)
    t = np.linspace(0, 6, 6001)
    q, dq, ddq = tr.sample(t)
    np.testing.assert_allclose(q[0], [-0.8, 0.6])
    np.testing.assert_allclose(q[-1], [0.9, -0.9])
    assert np.all(dq[t <= 0.5] == 0) and np.all(dq[t >= 5.0] == 0)
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(q, h, axis=0)[1:-1], dq[1:-1], atol=1e-5)
    np.testing.assert_allclose(np.gradient(dq, h, axis=0)[2:-2], ddq[2:-2], atol=2e-3)


def test_paper_trajectory_keeps_nominal_torques_inside_limits_with_margin(arm, scenarios):
    sc = scenarios["lm-late"]
    nom = nominal(arm, sc.trajectory, 650)
    peak = np.abs(nom.u).max(axis=0)
    assert np.all(peak <= 0.7 * sc.controller_config.u_max), peak
    # it moves both links
    assert np.all(np.ptp(nom.x[:, [0, 2]], axis=0) > 1.0)


def test_paper_scenarios_share_trajectory_and_disturbance(scenarios):
    first = scenarios["lq-late"]
    for sc in scenarios.values():
        assert sc.trajectory == first.trajectory
        assert sc.disturbance.channel == first.disturbance.channel
        assert sc.disturbance.amplitude == first.disturbance.amplitude
        assert (sc.disturbance.t_on, sc.disturbance.t_off) in ((3.2, 3.4), (0.75, 0.95))
    figures = {sc.name: sc.figure for sc in scenarios.values()}
    assert figures["lq-late"] == "3" and figures["lm-early"] == "5" and figures["lmt-early"] == "7, 8"


@pytest.mark.parametrize("cls", [LQ, LM, LMT])
def test_without_disturbance_all_controllers_track(arm, linalg, scenarios, cls):
    sc = scenarios["lm-late"]
    res = simulate(
        arm, cls(sc.controller_config, arm=arm, linalg=linalg), sc.trajectory, Disturbance(), sc.duration, sc.stability
    )
    assert res.summary.stable
    assert res.summary.max_tracking_error < 1e-3
    assert res.summary.saturated_steps == 0 and res.summary.infeasible_steps == 0
    assert set(res.trace.status) == {"optimal-unconstrained"}


@pytest.mark.parametrize("name, window", [("lq-late", range(320, 340)), ("lmt-early", range(75, 95))])
def test_trace_restepping_reproduces_the_plant(arm, runs, scenarios, name, window):
    """x_{k+1} = plant_step(x_k, u_k) exactly outside the window, + d inside
    (the windows worked out by hand: 3.2-3.4 s and 0.75-0.95 s at T = 10 ms)."""
    tr = runs[name].trace
    d = scenarios[name].disturbance
    window = set(window)
    for k in range(len(tr.t) - 1):
        x_next = arm.plant_step(tr.x[k], tr.u[k])
        if k in window:
            x_next = x_next + d.vector()
        np.testing.assert_array_equal(tr.x[k + 1], x_next)


def test_torque_and_measurement_channels_enter_where_documented(arm, linalg, scenarios):
    sc = scenarios["lmt-late"]
    for channel, amp in (("torque", (2.0, -1.0)), ("measurement", (0.01, 0.0, -0.01, 0.0))):
        d = Disturbance(channel, 1.0, 1.2, amp)
        res = simulate(arm, LMT(sc.controller_config, arm=arm, linalg=linalg), sc.trajectory, d, 2.0)
        tr = res.trace
        window = set(range(100, 120))  # 1.0-1.2 s at T = 10 ms
        for k in range(len(tr.t) - 1):
            u = tr.u[k] + d.vector() if (channel == "torque" and k in window) else tr.u[k]
            np.testing.assert_array_equal(tr.x[k + 1], arm.plant_step(tr.x[k], u))
        # The disturbance did something (the arm left the plan).
        assert res.summary.max_tracking_error > 1e-4


def test_disturbance_window_is_on_the_controller_grid():
    assert list(Disturbance("state", 3.2, 3.4, (0, 1, 0, 1)).window_steps(0.01)) == list(range(320, 340))
    assert list(Disturbance("state", 0.75, 0.95, (0, 1, 0, 1)).window_steps(0.01)) == list(range(75, 95))
    assert list(Disturbance().window_steps(0.01)) == []


@pytest.mark.parametrize("name", ["lm-late", "lq-late"])
def test_J_recomputed_from_the_trace_equals_the_summary(runs, scenarios, name):
    tr, cfg = runs[name].trace, scenarios[name].controller_config
    dx = tr.x - tr.x_nominal
    du = tr.u - tr.u_nominal
    J = sum(float(dx[k] @ cfg.Q @ dx[k] + du[k] @ cfg.R @ du[k]) for k in range(len(tr.t)))
    assert runs[name].summary.J == pytest.approx(J, rel=1e-12)
    assert measured_cost(tr.x, tr.x_nominal, tr.u, tr.u_nominal, cfg.Q, cfg.R) == pytest.approx(J, rel=1e-12)


def test_summary_verdicts_are_consistent(runs, scenarios):
    """(The counts and errors are pinned in tests/pinned/paper.toml and their
    wiring is tested with recording doubles in tests/test_loop_wiring.py.)"""
    for name, r in runs.items():
        s = r.summary
        crit = scenarios[name].stability
        assert s.stable == (s.verdict == "stable")
        assert (s.verdict == "diverged") == (s.diverged_at is not None)
        if s.verdict == "excursion":
            assert crit.diverge_bound < s.max_tracking_error <= crit.abort_bound
        if s.verdict in ("stable", "not-settled"):
            assert s.max_tracking_error <= crit.diverge_bound
        assert s.steps == 600 and len(r.trace.status) == 600


def test_lm_alpha_is_zero_while_the_lq_plan_is_feasible(runs):
    tr = runs["lm-late"].trace
    unconstrained = np.array([s == "optimal-unconstrained" for s in tr.status])
    assert np.all(tr.alpha[unconstrained] == 0) and np.all(tr.beta == 0)
    assert np.any(~unconstrained)


def test_run_record_has_the_schema_fields(runs, scenarios, tmp_path):
    rec = run_record(scenarios["lmt-late"], runs["lmt-late"])
    assert rec["schema"] == RUN_SCHEMA
    for key in ("controller", "dt", "horizon", "Q", "R", "u_max", "ml_factor", "arm", "trajectory", "disturbance"):
        assert key in rec["config"], key
    for key in ("channel", "t_on", "t_off", "amplitude"):
        assert key in rec["config"]["disturbance"]
    for key in ("J", "stable", "max_abs_u", "saturated_steps", "infeasible_steps", "max_tracking_error"):
        assert key in rec["summary"], key
    K = len(rec["trace"]["t"])
    for key in ("t", "x", "x_nominal", "u", "u_nominal", "alpha", "beta", "status"):
        assert len(rec["trace"][key]) == K, key
    assert np.shape(rec["trace"]["x"]) == (K, 4) and np.shape(rec["trace"]["u"]) == (K, 2)
    json.dumps(rec, allow_nan=False)  # strictly valid JSON


# ---------------------------------------------------------------- scenario files


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


BASE = (PAPER_SCENARIO_DIR / "lm-late.toml").read_text()


@pytest.mark.parametrize(
    "edit, message",
    [
        (("duration = 6.0", "duraton = 6.0"), "unknown key 'duraton' in \\[scenario\\]"),
        (("duration = 6.0", 'duration = "6"'), "duration must be float"),
        (('controller = "lm"', 'controller = "pid"'), "controller must be one of"),
        (("q_end = [0.9, -0.9]", "q_end = [50.0, -50.0]"), "rad, not degrees"),
        (("q_end = [0.9, -0.9]", "q_end = [0.9]"), "two angles"),
        (('channel = "state"', 'channel = "wind"'), "channel must be one of"),
        (("amplitude = [0.0, 0.32, 0.0, 0.32]", "amplitude = [0.32, 0.32]"), "must have 4 entries"),
        (("t_off = 3.4", "t_off = 3.1"), "must be before t_off"),
        (("t_off = 3.4", "t_off = 7.0"), "after the run"),
        (("horizon = 50", "horizon = 0"), "horizon must be in"),
        (("ml_factor = 1000.0", "ml_factor = -1.0"), "ml_factor must be >= 1"),
        (('policy = "saturate"', 'policy = "pray"'), "policy must be one of"),
        (("settle_bound = 0.02", "settle_bound = 2.0"), "stability bounds"),
        (("[stability]", "[stabilty]"), "unknown section"),
        (("settle_time = 1.0", "settle_time = 2.7"), "stability check starts at 6.1 s"),
        (("amplitude = [0.0, 0.32, 0.0, 0.32]", "amplitude = [false, true, false, true]"), "must be real numbers"),
        (("ml_factor = 1000.0", "ml_factor = 0.5"), "ml_factor must be >= 1"),
    ],
)
def test_bad_scenario_files_fail_clearly(tmp_path, edit, message):
    old, new = edit
    assert old in BASE
    with pytest.raises(ScenarioError, match=message):
        load_scenario(_write(tmp_path, BASE.replace(old, new, 1)))


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "[scenario\nname = 1"))
    with pytest.raises(ScenarioError, match="needs 'controller'"):
        load_scenario(_write(tmp_path, BASE.replace('controller = "lm"\n', "", 1)))


def test_state_bounds_run_in_the_closed_loop(arm, linalg, scenarios):
    """The loop passes x_nominal; bounds that never bind change nothing, and
    binding ones are honoured by the plan (the run completes, statuses say so)."""
    import dataclasses

    sc = scenarios["lmt-late"].with_backend("python")  # one pipeline for all three (no C build of these layouts)
    loose = dataclasses.replace(
        sc.controller_config, x_min=[-np.inf, -50.0, -np.inf, -50.0], x_max=[np.inf, 50.0, np.inf, 50.0]
    )
    plain = run_scenario(sc, arm, linalg)
    bounded = run_scenario(dataclasses.replace(sc, controller_config=loose), arm, linalg)
    np.testing.assert_array_equal(bounded.trace.x, plain.trace.x)
    tight = dataclasses.replace(
        sc.controller_config, x_min=[-np.inf, -1.5, -np.inf, -1.5], x_max=[np.inf, 1.5, np.inf, 1.5]
    )
    res = run_scenario(dataclasses.replace(sc, controller_config=tight), arm, linalg)
    assert res.summary.steps == 600
    assert res.trace.status != plain.trace.status  # the bounds did bind somewhere
