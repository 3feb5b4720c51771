"""The offset-free wrapper's interface (robotmpc.control.offset_free).

`reset` gives the commands of a fresh controller; the wrapper is the inner
controller fed the shifted torques, and the true limits hold (LMT, the MPC
peer); its interface and result fields; the config validates and records
the offset-free settings; `make_controller` wraps only when asked. The
observer against its oracles (a constant offset, mismatched plants, noise,
wind-up): tests/test_offset_free.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_offset_free import D_TRUE, GAIN, OffsetPlant, controller, lm_late

from robotmpc.control import LM, LMT, LQ, ControllerConfig, OffsetFree
from robotmpc.control.mpc import MPC
from robotmpc.experiments.runs import make_controller
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.simulation import simulate
from robotmpc.sim.trajectory import nominal


@pytest.fixture(scope="module")
def scenario():
    return lm_late()


# ---------------------------------------------------------------- interface
def test_reset_gives_the_same_commands_as_a_fresh_controller(arm, la, scenario):
    cfg = dataclasses.replace(scenario.controller_config, offset_free=True)
    plant = OffsetPlant(arm, D_TRUE)
    # A recorded run with the paper's late state disturbance (the QP, the tail and the estimate all work).
    rec = simulate(
        arm,
        controller("lmt", arm, la, offset_free=True, config=cfg),
        scenario.trajectory,
        scenario.disturbance,
        3.6,
        plant=plant,
    )
    used = controller("lmt", arm, la, offset_free=True, config=cfg)
    simulate(arm, used, scenario.trajectory, Disturbance(), 1.0, plant=OffsetPlant(arm, [3.0, 1.0]))
    assert np.abs(used.torque_offset).max() > 1.0
    used.reset()
    fresh = controller("lmt", arm, la, offset_free=True, config=cfg)
    N = cfg.horizon
    nom = nominal(arm, scenario.trajectory, rec.summary.steps + N + 1)
    tr = rec.trace
    constrained = 0
    for k in range(rec.summary.steps):
        u_prev = nom.u[0] if k == 0 else tr.u[k - 1]
        args = (tr.x[k] - nom.x[k], nom.u[k : k + N])
        kw = dict(x=tr.x[k], u_prev=u_prev, x_nominal=nom.x[k + 1 : k + 1 + N])
        a, b = used.compute(*args, **kw), fresh.compute(*args, **kw)
        assert np.array_equal(a.du, b.du) and np.array_equal(a.torque_offset, b.torque_offset), k
        assert (a.alpha, a.beta, a.status) == (b.alpha, b.beta, b.status), k
        np.testing.assert_array_equal(nom.u[k] + a.du, tr.u_command[k])  # and the loop's own commands
        constrained += a.status.value != "optimal-unconstrained"
    assert constrained > 5


@pytest.mark.parametrize("name", ["lmt", "mpc"])
def test_wrapper_is_the_inner_controller_on_shifted_torques_and_the_true_limits_hold(arm, la, name):
    # The oracle: the inner controller called by hand with U_N - d and linearised at u_prev + d, in lockstep.
    cfg = ControllerConfig(offset_free=True, observer_gain=1.0)
    ctrl = controller(name, arm, la, offset_free=True, config=cfg)
    ref = controller(name, arm, la, offset_free=False, config=cfg)
    d_true, u_max = np.array([0.0, 4.0]), cfg.u_max
    U = np.tile([35.0, 9.0], (cfg.horizon, 1))
    dx = np.array([0.3, 2.0, 0.3, 2.0])
    x, u_prev = np.array([0.3, 0.0, -0.4, 0.0]), np.array([35.0, 9.0])
    statuses = set()
    for _ in range(4):
        res = ctrl.compute(dx, U, x=x, u_prev=u_prev)
        d = res.torque_offset
        expected = ref.compute(dx, U - d, x=x, u_prev=u_prev + d)
        np.testing.assert_array_equal(res.du, expected.du - d)
        assert (res.alpha, res.beta, res.status) == (expected.alpha, expected.beta, expected.status)
        command = U[0] + res.du
        if res.status.value.startswith("optimal"):
            assert np.all(np.abs(command) <= u_max + 1e-6)  # the true limits, not the shifted ones
        statuses.add(res.status.value)
        u_prev = np.clip(command, -u_max, u_max)
        x = arm.step(x, u_prev + d_true)
    assert "optimal-constrained" in statuses
    np.testing.assert_allclose(d, d_true, rtol=0, atol=0.05)


def test_wrapper_interface_and_result_fields(arm, la):
    inner = LMT(ControllerConfig(offset_free=True), arm=arm, linalg=la)
    ctrl = OffsetFree(inner)
    assert ctrl.inner is inner and ctrl.config is inner.config and ctrl.gain == GAIN
    assert ctrl.name == "lmt+offset-free" and ctrl.linalg is la
    x0, u0, U = np.array([0.3, 0.5, -0.4, -0.2]), np.array([20.0, 4.0]), np.tile([20.0, 4.0], (50, 1))
    ctrl.compute(np.zeros(4), U, x=x0, u_prev=u0)
    ctrl.compute(np.zeros(4), U, x=arm.step(x0, u0 + 3.0), u_prev=u0)
    assert np.abs(ctrl.torque_offset).min() > 0.1
    assert ctrl.warm_up()  # delegated: the inner controller's statuses; the observer is reset too
    assert np.array_equal(ctrl.torque_offset, [0.0, 0.0])
    res = ctrl.compute(np.zeros(4), U, x=x0, u_prev=u0)  # again a first cycle: no update
    assert np.array_equal(res.torque_offset, [0.0, 0.0])
    # The plain controllers' results carry no offset.
    res = LQ(ControllerConfig(), arm=arm, linalg=la).compute(np.zeros(4), None, x=np.zeros(4), u_prev=np.zeros(2))
    assert res.torque_offset is None
    with pytest.raises(TypeError):
        OffsetFree(object())
    with pytest.raises(ValueError, match="arm"):
        OffsetFree(LQ(ControllerConfig(), linalg=la))


def test_config_validates_and_records_the_offset_free_settings():
    assert ControllerConfig().offset_free is False
    cfg = ControllerConfig(offset_free=True, observer_gain=1)
    assert cfg.observer_gain == 1.0 and isinstance(cfg.observer_gain, float)
    d = cfg.to_dict()
    assert d["offset_free"] is True and d["observer_gain"] == 1.0
    for bad in (0, 0.0, -0.1, 1.01, float("nan"), float("inf"), True, "0.1", None):
        with pytest.raises(ValueError, match=r"^observer_gain must be (a real number|finite|<= 1|in \(0, 1\])"):
            ControllerConfig(observer_gain=bad)
    for bad in (1, "yes", None):
        with pytest.raises(ValueError, match="offset_free must be a bool"):
            ControllerConfig(offset_free=bad)


@pytest.mark.parametrize("name, cls", [("lq", LQ), ("lm", LM), ("lmt", LMT), ("mpc", MPC)])
def test_make_controller_wraps_only_when_asked(arm, la, scenario, name, cls):
    plain = make_controller(name, scenario, arm, la)
    assert type(plain) is cls and not scenario.controller_config.offset_free
    on = dataclasses.replace(
        scenario, controller_config=dataclasses.replace(scenario.controller_config, offset_free=True, observer_gain=0.2)
    )
    wrapped = make_controller(name, on, arm, la)
    assert isinstance(wrapped, OffsetFree) and type(wrapped.inner) is cls
    assert wrapped.gain == 0.2 and wrapped.arm is arm and wrapped.config is on.controller_config
