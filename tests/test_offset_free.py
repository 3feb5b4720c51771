"""Offset-free tracking (robotmpc.control.offset_free): the torque-offset observer and its wrapper.

Oracles, independent of the implementation:

* a constant torque offset added by the plant: for an exact model the estimation error must decay as
  (1 - gain)^k from d_0 = 0, whatever the controller or the motion;
* the same observer's noise, from the closed-form stationary covariance of that linear recursion driven
  by the measurement noise (computed here, not taken from the module);
* mismatched plants the model does not know (a 1 kg payload: compiled arm; m2 + 20 %: the CasADi twin
  of the same equations), against the same runs without the option;
* a mutant observer fed the command instead of the applied torque, which must wind up where the real one
  does not.

Measured with the default gain 0.07 on the paper trajectory (lm-late's, no disturbance), steady error
over the last 0.5 s: 1 kg payload 0.0943 rad without, 7e-5 rad with (LQ, LM, LMT alike: the horizon
constraints never bind there); m2 + 20 %: 0.0447 rad without, 4e-5 rad with.

The wrapper's interface (reset, the shifted torques, its fields, the config,
`make_controller`): tests/test_offset_free_interface.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robotmpc.control import CONTROLLERS, ControllerConfig, OffsetFree
from robotmpc.control.mpc import MPC
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.model.symbolic import build_functions
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.plants import ModelPlant, Plant, PlantSpec, lumped_payload, plant_params
from robotmpc.sim.simulation import simulate, tracking_error
from robotmpc.sim.trajectory import QuinticTrajectory, nominal

GAIN = ControllerConfig().observer_gain
D_TRUE = np.array([-6.0, 2.0])  # N m: the plant feels u + D_TRUE


def lm_late():
    """The paper's lm-late scenario: the `scenario` fixture here and in tests/test_offset_free_interface.py."""
    return {s.name: s for s in paper_scenarios()}["lm-late"]


@pytest.fixture(scope="module")
def scenario():
    return lm_late()


@pytest.fixture(scope="module")
def hold(scenario):
    """The arm held at the paper trajectory's start pose (q_start == q_end)."""
    q = scenario.trajectory.q_start
    return QuinticTrajectory(q, q, 0.0, 1.0)


class OffsetPlant(ModelPlant):
    """The nominal arm with a constant torque offset on both joints: it feels ``u + d``."""

    def __init__(self, arm, d):
        super().__init__(PlantSpec(), arm.params, arm=arm)
        self.d = np.asarray(d, dtype=float)

    def _advance(self, x, u):
        return super()._advance(x, u + self.d)


class TwinPlant(Plant):
    """A mismatched rigid body stepped by the CasADi functions the generated C is emitted from,
    evaluated in-process (the same RK4 with plant_substeps as `ModelPlant`; no compilation)."""

    def __init__(self, spec: PlantSpec, params):
        self.params = lumped_payload(plant_params(spec, params), spec.payload_kg, spec.payload_offset)
        self._f = build_functions(self.params, prefix="twin")["plant_step"]
        super().__init__(spec, self.params.dt)

    def _advance(self, x, u):
        return np.asarray(self._f(x, u), dtype=float).ravel()

    def to_dict(self):
        return {"engine": "casadi-twin", "spec": self.spec.to_dict(), "arm": self.params.to_dict()}


@pytest.fixture(scope="module")
def payload_plant(params, payload_arm_dir):
    """A 1 kg payload at the tip of link 2 by the ``model`` engine: its own compiled arm (conftest)."""
    return ModelPlant(PlantSpec(payload_kg=1.0), params, directory=payload_arm_dir)


def controller(name, arm, la, *, offset_free, config=None, **changes):
    cfg = dataclasses.replace(config or ControllerConfig(horizon=50), offset_free=offset_free, **changes)
    ctrl = MPC(cfg, arm=arm) if name == "mpc" else CONTROLLERS[name](cfg, arm=arm, linalg=la)
    return OffsetFree(ctrl) if offset_free else ctrl


def steady_error(result, from_t=5.5) -> float:
    """Largest tracking error over the end of the run (t >= from_t) [rad]."""
    tr = result.trace
    return float(tracking_error(tr.x, tr.x_nominal)[tr.t >= from_t - 1e-9].max())


# ---------------------------------------------------------------- analytic case: a constant torque offset
def test_estimation_error_decays_as_one_minus_gain_to_the_k_at_rest(arm, la, hold, scenario):
    res = simulate(
        arm,
        controller("lm", arm, la, offset_free=True, config=scenario.controller_config),
        hold,
        Disturbance(),
        1.0,
        plant=OffsetPlant(arm, D_TRUE),
    )
    d = res.trace.torque_offset
    assert np.array_equal(d[0], [0.0, 0.0])  # no update on the first cycle after reset
    e = d - D_TRUE
    k = np.arange(40)
    predicted = np.outer((1.0 - GAIN) ** k, e[0])
    # The residual is the second-order term of F in the torque over one period (measured 2.2e-4).
    np.testing.assert_allclose(e[:40], predicted, rtol=0, atol=1e-3 * np.abs(D_TRUE).max())
    # ... and the decay is really (1 - gain): the neighbouring gains' curves miss by far more.
    for other in (GAIN - 0.01, GAIN + 0.01):
        assert np.abs(e[:40] - np.outer((1.0 - other) ** k, e[0])).max() > 0.05


@pytest.mark.parametrize("name", ["lq", "lmt"])
def test_constant_offset_on_the_paper_trajectory_is_estimated_and_removes_the_steady_error(arm, la, scenario, name):
    plant = OffsetPlant(arm, D_TRUE)
    on = simulate(
        arm,
        controller(name, arm, la, offset_free=True, config=scenario.controller_config),
        scenario.trajectory,
        Disturbance(),
        scenario.duration,
        plant=plant,
    )
    off = simulate(
        arm,
        controller(name, arm, la, offset_free=False, config=scenario.controller_config),
        scenario.trajectory,
        Disturbance(),
        scenario.duration,
        plant=plant,
    )
    e = np.abs(on.trace.torque_offset - D_TRUE).max(axis=1)
    # For an exact model the error obeys e_k = (1 - gain)^k e_0 through the whole motion: stay inside
    # that envelope (1 % + 1e-6 N m of slack for the second-order term and the 8 vs 16 substeps).
    envelope = (1.0 - GAIN) ** np.arange(e.size) * np.abs(D_TRUE).max() * 1.01 + 1e-6
    assert np.all(e <= envelope)
    assert e[on.trace.t >= 2.0].max() < 1e-4  # N m: converged
    # Steady tracking error: ~0 with the option (measured 3.6e-6 rad), 0.061 rad without.
    assert steady_error(on) < 1e-4
    assert steady_error(off) > 0.03
    assert steady_error(off) > 100 * steady_error(on)
    assert on.summary.verdict == "stable" and off.summary.verdict == "not-settled"


def test_one_deadbeat_step_recovers_the_offset_and_the_estimate_is_clamped_to_the_actuator_range(arm, la):
    x0, u0 = np.array([0.3, 0.5, -0.4, -0.2]), np.array([20.0, 4.0])
    U = np.tile(u0, (50, 1))

    def one_step(d_true):
        ctrl = controller("lq", arm, la, offset_free=True, observer_gain=1.0)
        first = ctrl.compute(np.zeros(4), U, x=x0, u_prev=u0)
        assert np.array_equal(first.torque_offset, [0.0, 0.0])
        x1 = arm.step(x0, u0 + np.asarray(d_true))  # the model itself, with the offset acting
        res = ctrl.compute(np.zeros(4), U, x=x1, u_prev=u0)
        np.testing.assert_array_equal(ctrl.torque_offset, res.torque_offset)
        # The feedforward: LQ at dx = 0 returns exactly -d (the command U_N - d).
        np.testing.assert_array_equal(res.du, -res.torque_offset)
        return res.torque_offset

    d = np.array([5.0, -2.0])
    residual = np.abs(one_step(d) - d).max()
    assert residual < 1e-2  # measured 4.8e-3 N m: F's second-order term in the torque over one period ...
    assert 3.0 < residual / np.abs(one_step(d / 2) - d / 2).max() < 5.0  # ... which halving d quarters
    np.testing.assert_array_equal(one_step([200.0, -40.0]), [90.0, -15.0])  # clamped to |d| <= u_max
    np.testing.assert_array_equal(one_step([-200.0, 10.0])[0], -90.0)


# ---------------------------------------------------------------- mismatched plants
@pytest.mark.parametrize("name", ["lq", "lm", "lmt"])
def test_payload_steady_error_with_and_without_offset_free(arm, la, scenario, payload_plant, name):
    cfg = scenario.controller_config
    on = simulate(
        arm,
        controller(name, arm, la, offset_free=True, config=cfg),
        scenario.trajectory,
        Disturbance(),
        scenario.duration,
        plant=payload_plant,
    )
    off = simulate(
        arm,
        controller(name, arm, la, offset_free=False, config=cfg),
        scenario.trajectory,
        Disturbance(),
        scenario.duration,
        plant=payload_plant,
    )
    assert steady_error(on) <= 0.002  # measured 7e-5 rad
    assert steady_error(off) > 0.09  # measured 0.0943 rad
    assert on.summary.verdict == "stable" and off.summary.verdict == "not-settled"
    # The estimate at rest is the payload's gravity torque the model lacks (the plan ends held at q_end).
    q1, q2 = scenario.trajectory.q_end
    g_payload = (
        1.0
        * arm.params.g
        * np.array([arm.params.l1 * np.cos(q1) + arm.params.l2 * np.cos(q1 + q2), arm.params.l2 * np.cos(q1 + q2)])
    )
    np.testing.assert_allclose(on.trace.torque_offset[-1], -g_payload, rtol=1e-3, atol=1e-3)


def test_payload_with_the_mpc_peer(arm, la, scenario, payload_plant):
    on = simulate(
        arm,
        controller("mpc", arm, la, offset_free=True, config=scenario.controller_config),
        scenario.trajectory,
        Disturbance(),
        scenario.duration,
        plant=payload_plant,
    )
    assert steady_error(on) <= 0.002


def test_heavier_link_2_settles_below_the_stability_bound_only_with_offset_free(arm, la, scenario, params):
    plant = TwinPlant(PlantSpec(m2_scale=1.2), params)
    on = simulate(
        arm,
        controller("lmt", arm, la, offset_free=True, config=scenario.controller_config),
        scenario.trajectory,
        Disturbance(),
        scenario.duration,
        plant=plant,
    )
    off = simulate(
        arm,
        controller("lmt", arm, la, offset_free=False, config=scenario.controller_config),
        scenario.trajectory,
        Disturbance(),
        scenario.duration,
        plant=plant,
    )
    assert steady_error(on) < 0.02 and on.summary.verdict == "stable"  # 4e-5 rad; 0.014 rad at most over the run
    assert steady_error(off) > 0.02 and off.summary.verdict == "not-settled"  # 0.0447 rad


@pytest.mark.parametrize("name", ["lm-late", "lmt-late"])
def test_default_gain_keeps_the_paper_late_scenarios_stable(arm, la, name):
    # Why the default is 0.07 and not 0.1: the paper's state kicks look like a torque to the observer,
    # and a faster observer turns these stable runs into an excursion (measured 0.798 vs 1.035 rad).
    sc = {s.name: s for s in paper_scenarios()}[name]
    runs = {
        g: simulate(
            arm,
            controller(sc.controller, arm, la, offset_free=True, config=sc.controller_config, observer_gain=g),
            sc.trajectory,
            sc.disturbance,
            sc.duration,
            sc.stability,
        )
        for g in (GAIN, 0.1)
    }
    assert GAIN == 0.07
    assert runs[GAIN].summary.verdict == "stable" and runs[GAIN].summary.max_tracking_error < 0.85
    assert runs[0.1].summary.verdict == "excursion"


# ---------------------------------------------------------------- measurement noise
def test_estimate_noise_at_rest_matches_the_stationary_covariance(arm, la, hold, scenario):
    spec = PlantSpec(noise_std=(0.0, 0.01, 0.0, 0.01), noise_seed=1)
    res = simulate(
        arm,
        controller("lq", arm, la, offset_free=True, config=scenario.controller_config),
        hold,
        Disturbance(),
        20.0,
        plant=ModelPlant(spec, arm.params, arm=arm),
    )
    assert res.summary.verdict == "stable" and res.summary.max_tracking_error < 0.005
    measured = res.trace.torque_offset[100:].std(axis=0)
    # e_k = a e_{k-1} + g B^+ (n_k - A n_{k-1}), a = 1 - g (the noise enters both ends of the innovation):
    # stationary covariance g^2 [B^+ S B^+' + B^+ (aI - A) S (aI - A)' B^+' / (1 - a^2)].
    nom = nominal(arm, hold, 2)
    A, B = arm.linearize(nom.x[0], nom.u[0])
    Bp = np.linalg.pinv(B)
    S = np.diag(np.square(spec.noise_std))
    g, a = GAIN, 1.0 - GAIN
    M = a * np.eye(4) - A
    analytic = np.sqrt(np.diag(g * g * (Bp @ S @ Bp.T + Bp @ M @ S @ M.T @ Bp.T / (1.0 - a * a))))
    white = np.sqrt(np.diag(g / (2.0 - g) * Bp @ S @ Bp.T))  # as if the innovation's noise were white
    np.testing.assert_allclose(measured, analytic, rtol=0.25)  # measured 0.158 / 0.049 N m, analytic 0.156 / 0.048
    assert np.all(measured < 0.5 * white)  # the white-noise figure: 0.418 / 0.130 N m
    assert np.all(measured < 0.02 * arm_limits())  # negligible against the torque limits


def arm_limits():
    return ControllerConfig().u_max


# ---------------------------------------------------------------- anti-windup
class CommandFed(OffsetFree):
    """A mutant observer that is fed its own last command (U_N + du, unclipped) instead of the torque the
    actuator applied: what the anti-windup design avoids."""

    def reset(self):
        super().reset()
        self._command = None

    def compute(self, dx, u_nominal=None, *, x=None, u_prev=None, **kw):
        res = super().compute(dx, u_nominal, x=x, u_prev=u_prev if self._command is None else self._command, **kw)
        self._command = np.asarray(u_nominal)[0] + res.du
        return res


@pytest.mark.parametrize("name", ["lq", "lmt"])
def test_estimate_does_not_wind_up_while_the_torque_saturates(arm, la, hold, scenario, name):
    # Held at q_start, where joint 2 needs 9.3 N m; an offset of -8 N m makes it need 17.3 > 15: the
    # actuator saturates from the second period to the end and the arm sags (no controller can help).
    d_true = np.array([0.0, -8.0])
    runs = {}
    for cls in (OffsetFree, CommandFed):
        ctrl = cls(controller(name, arm, la, offset_free=False, config=scenario.controller_config))
        runs[cls] = simulate(arm, ctrl, hold, Disturbance(), 6.0, plant=OffsetPlant(arm, d_true))
    tr = runs[OffsetFree].trace
    saturated = np.any(np.abs(tr.u_command) > arm_limits() + 1e-9, axis=1)
    assert runs[OffsetFree].summary.saturated_steps >= 550 and saturated[100:].all()
    err = np.abs(tr.torque_offset - d_true).max(axis=1)
    assert err[100:].max() < 0.01  # converged ((1 - g)^100 * 8 = 0.006 N m) and stays while saturated
    assert np.all(np.abs(tr.torque_offset) <= arm_limits())
    # Fed the command, the same observer reads the clipped torque as a deficit and winds up to the clamp.
    wound = np.abs(runs[CommandFed].trace.torque_offset[-1] - d_true).max()
    assert wound > 5.0
