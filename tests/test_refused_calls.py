"""A call that raises changes no state (issue 19, item 3).

Every stateful part of a controller -- the offset-free observer's estimate and
stored measurement, LMT's tail, OSQP's warm start, the C context -- must be
as it was when a call is refused. The oracle is a twin: the same controller
fed only the good calls, compared bit for bit after every good call. Also here:
the inputs that were accepted outside the contract (LQ's unread rows, an
x_nominal nobody reads, a masked array, u_prev beyond the bound under the
observer), a degenerate model pair, and ControllerConfig's errors.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_arm_point

from robotmpc.control import LM, LMT, LQ, ControllerConfig, OffsetFree
from robotmpc.control.mpc import MPC
from robotmpc.model.contract import InputError, real_array

N = ControllerConfig().horizon
U_MAX = np.array([90.0, 15.0])
# A stabilisable model whose LQ plan breaks the limits under the kicks below.
A_OK = np.eye(4) + np.array([[0, 0.01, 0, 0], [0.4, 0, 0, 0], [0, 0, 0, 0.01], [0, 0, 0.4, 0]])
B_OK = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])
# q1's mode is unstable and B cannot reach it: no stabilising gain exists.
A_UNSTAB = np.diag([1.5, 0.9, 1.0, 0.95])


def _good_calls(rng, n):
    """Seeded chained cycles near the torque limits: (dx, U, x, u_prev)."""
    x, u = random_arm_point(rng)
    calls = []
    for _ in range(n):
        dx = rng.normal(scale=[0.05, 0.8, 0.05, 0.6])
        U = np.clip(rng.uniform(-0.9, 0.9, 2) * U_MAX + rng.normal(scale=2.0, size=(N, 2)), -0.97 * U_MAX, 0.97 * U_MAX)
        calls.append((dx, U, x.copy(), u.copy()))
        x = x + rng.normal(scale=[0.01, 0.05, 0.01, 0.05])
        u = np.clip(U[0] + rng.normal(scale=3.0, size=2), -U_MAX, U_MAX)
    return calls


def _bad_calls(dx, U, x, u):
    """Calls refused with InputError: (label, args, kwargs)."""
    U_nan = U.copy()
    U_nan[-1, 1] = np.nan
    X = np.tile(x, (N, 1))
    X_nan = X.copy()
    X_nan[3, 0] = np.nan
    fast = x.copy()
    fast[1] = 50.5  # |dq1| just outside the contract
    dx_nan = dx.copy()
    dx_nan[2] = np.nan
    return [
        ("dx NaN", (dx_nan, U), {"x": x, "u_prev": u}),
        ("dx shape", (dx[:3], U), {"x": x, "u_prev": u}),
        ("dx masked", (np.ma.array(dx, mask=[0, 1, 0, 0]), U), {"x": x, "u_prev": u}),
        ("x outside", (dx, U), {"x": fast, "u_prev": u}),
        ("u_prev outside", (dx, U), {"x": x, "u_prev": np.array([1e4 + 1.0, 0.0])}),
        ("u_nominal NaN row", (dx, U_nan), {"x": x, "u_prev": u}),
        ("u_nominal short", (dx, U[:-1]), {"x": x, "u_prev": u}),
        ("x_nominal NaN", (dx, U), {"x": x, "u_prev": u, "x_nominal": X_nan}),
        ("model NaN", (dx, U), {"model": (np.full((4, 4), np.nan), B_OK)}),
        ("model unstabilisable", (dx, U), {"x": x, "u_prev": u, "model": (A_UNSTAB, B_OK)}),
    ]


def _same(a, b, where):
    assert a.status is b.status, where
    np.testing.assert_array_equal(a.du, b.du, err_msg=where)
    assert (a.alpha, a.beta, a.cost) == (b.alpha, b.beta, b.cost), where
    np.testing.assert_array_equal(a.u, b.u, err_msg=where)
    np.testing.assert_array_equal(a.torque_offset, b.torque_offset, err_msg=where)


def _make(cls, backend, offset_free, arm, la):
    inner = cls(arm=arm, linalg=la, backend=backend)
    return OffsetFree(inner) if offset_free else inner


@pytest.mark.parametrize("offset_free", [False, True], ids=["plain", "offset-free"])
@pytest.mark.parametrize("backend", ["python", "c"])
@pytest.mark.parametrize("cls", [LQ, LM, LMT, MPC], ids=["lq", "lm", "lmt", "mpc"])
def test_a_refused_call_leaves_every_state_as_a_twin_fed_only_good_calls(arm, la, cls, backend, offset_free):
    ctrl, twin = (_make(cls, backend, offset_free, arm, la) for _ in range(2))
    rng = np.random.default_rng(19)
    calls = _good_calls(rng, 24)
    refused = 0
    for i, (dx, U, x, u) in enumerate(calls):
        a = ctrl.compute(dx, U, x=x, u_prev=u)
        b = twin.compute(dx, U, x=x, u_prev=u)
        _same(a, b, f"cycle {i}")
        for label, args, kwargs in _bad_calls(dx, U, x, u)[i % 3 :: 3]:
            with pytest.raises(InputError):
                ctrl.compute(*args, **kwargs)
                pytest.fail(f"cycle {i}: {label} was accepted")
            refused += 1
    assert refused >= 2 * len(calls)
    if offset_free:
        assert np.any(ctrl.torque_offset != 0.0)  # the observer was running


@pytest.mark.parametrize("backend", ["python", "c"])
def test_one_measurement_outside_the_contract_does_not_brick_offset_free_tracking(arm, la, backend):
    """Issue 19's reproducer: |dq1| = 50.5 rad/s was refused but stored, and
    every later good call then raised InputError naming it."""
    ctrl = OffsetFree(LMT(arm=arm, linalg=la, backend=backend))
    (dx, U, x, u), (dx2, U2, x2, u2) = _good_calls(np.random.default_rng(5), 2)
    ctrl.compute(dx, U, x=x, u_prev=u)
    before = ctrl.torque_offset
    fast = x2.copy()
    fast[1] = 50.5
    with pytest.raises(InputError, match=r"^x is outside its bound"):
        ctrl.compute(dx2, U2, x=fast, u_prev=u2)
    np.testing.assert_array_equal(ctrl.torque_offset, before)
    res = ctrl.compute(dx2, U2, x=x2, u_prev=u2)  # a good call still works
    assert np.all(np.abs(res.torque_offset) < U_MAX)  # and did not jump to the limits


def test_offset_free_refuses_u_prev_beyond_the_bound_whatever_the_estimate(arm, la):
    """The estimate brought u_prev + d back inside 1e4 N m, so the inner
    controller accepted it: the wrapper must check u_prev itself."""
    ctrl = OffsetFree(LQ(arm=arm, linalg=la, backend="python"))
    x = np.array([0.3, 0.0, -0.2, 0.0])
    u = np.array([20.0, 3.0])
    for _ in range(40):  # a plant 60 N m short on joint 1: d -> about -60 N m
        ctrl.compute(np.zeros(4), None, x=x, u_prev=u)
        x = arm.step(x, u - np.array([60.0, 0.0]))
    d = ctrl.torque_offset
    assert d[0] < -40.0
    over = np.array([1e4 - d[0] / 2, 0.0])  # over the bound, inside it after + d
    with pytest.raises(InputError, match=r"^u_prev is outside its bound"):
        ctrl.compute(np.zeros(4), None, x=x, u_prev=over)


@pytest.mark.parametrize("backend", ["python", "c"])
def test_lq_checks_the_whole_window_it_is_given(arm, la, backend):
    ctrl = LQ(arm=arm, linalg=la, backend=backend)
    x, u = np.array([0.3, 0.1, -0.2, 0.0]), np.array([20.0, 3.0])
    U = np.tile([20.0, 3.0], (N, 1))
    for row in (1, N - 1):
        bad = U.copy()
        bad[row, 0] = np.inf
        with pytest.raises(InputError, match=r"^u_nominal contains NaN or inf"):
            ctrl.compute(np.full(4, 0.1), bad, x=x, u_prev=u)
    with pytest.raises(InputError, match=r"^u_nominal must have shape \(50, 2\)"):
        ctrl.compute(np.full(4, 0.1), U[:1], x=x, u_prev=u)
    X = np.tile(x, (N, 1))
    X[7, 2] = np.nan
    with pytest.raises(InputError, match=r"^x_nominal contains NaN or inf"):
        ctrl.compute(np.full(4, 0.1), U, x=x, u_prev=u, x_nominal=X)
    assert ctrl.compute(np.full(4, 0.1), None, x=x, u_prev=u).u is None  # no window: still allowed


@pytest.mark.parametrize("backend", ["python", "c"])
def test_an_x_nominal_without_state_bounds_is_still_checked(arm, la, backend):
    ctrl = LMT(arm=arm, linalg=la, backend=backend)
    X = np.zeros((N, 4))
    X[0, 1] = 60.0
    with pytest.raises(InputError, match=r"^x_nominal is outside its bound"):
        ctrl.compute(np.full(4, 0.1), np.zeros((N, 2)), model=(A_OK, B_OK), x_nominal=X)


def test_a_masked_array_is_refused_not_read_through_its_mask():
    with pytest.raises(InputError, match="^dx is a masked array"):
        real_array("dx", np.ma.array([1.0, 2.0, 3.0, 4.0], mask=[0, 1, 0, 0]), (4,))
    np.testing.assert_array_equal(real_array("dx", np.ma.getdata(np.ma.array([1.0, 2.0]))), [1.0, 2.0])


@pytest.mark.parametrize("backend", ["python", "c"])
@pytest.mark.parametrize("cls", [LQ, LM, LMT], ids=["lq", "lm", "lmt"])
@pytest.mark.parametrize(
    "A, B",
    [(A_UNSTAB, B_OK), (1.1 * np.eye(4), np.zeros((4, 2))), (1e6 * np.eye(4), B_OK)],
    ids=["unstable-unreachable", "no-input", "huge"],
)
def test_a_degenerate_model_inside_the_contract_is_an_input_error_naming_the_model(arm, la, cls, backend, A, B):
    """scipy's LinAlgError ("Failed to find a finite solution") named no argument."""
    ctrl = cls(arm=arm, linalg=la, backend=backend)
    with pytest.raises(InputError, match=r"^model \(A, B\) has no finite stabilising Riccati solution") as info:
        ctrl.compute(np.full(4, 0.1), np.zeros((N, 2)), model=(A, B))
    assert info.value.argument == "model"
    fresh = cls(arm=arm, linalg=la, backend=backend)
    U = np.tile([85.0, 14.0], (N, 1))
    _same(
        ctrl.compute(np.full(4, 0.3), U, model=(A_OK, B_OK)),
        fresh.compute(np.full(4, 0.3), U, model=(A_OK, B_OK)),
        "after the refusal",
    )


@pytest.mark.parametrize(
    "kwargs, argument",
    [
        ({"horizon": 2.5}, "horizon"),
        ({"horizon": 0}, "horizon"),
        ({"policy": "clip"}, "policy"),
        ({"policy": [1]}, "policy"),
        ({"policy": "rollout", "rollout_scope": [1]}, "rollout_scope"),
        ({"rollout_scope": "constrained"}, "rollout_scope"),
        ({"offset_free": 1}, "offset_free"),
        ({"osqp": {"max_iter": 3}}, "osqp"),
        ({"x_min": [0.0, -1.0, 0.0, -1.0]}, "x_min"),
    ],
)
def test_controller_config_errors_are_input_errors_naming_the_argument(kwargs, argument):
    with pytest.raises(InputError) as info:
        ControllerConfig(**kwargs)
    assert info.value.argument == argument
    assert str(info.value).startswith(argument + " ")


@pytest.mark.parametrize("backend", ["python", "c"])
def test_offset_free_checks_the_measurement_itself_when_the_model_is_given(arm, la, backend):
    """With model=(A, B) the inner controller never reads x, so only the
    wrapper's own check stands between a measurement outside the contract
    and the observer's memory (the next cycle's F(x_prev, ...) would refuse it)."""
    ctrl = OffsetFree(LMT(arm=arm, linalg=la, backend=backend))
    fast = np.array([0.3, 50.5, -0.2, 0.0])
    U = np.tile([20.0, 3.0], (N, 1))
    with pytest.raises(InputError, match=r"^x is outside its bound"):
        ctrl.compute(np.full(4, 0.1), U, x=fast, u_prev=np.zeros(2), model=(A_OK, B_OK))
    ok = ctrl.compute(np.full(4, 0.1), U, x=np.array([0.3, 0.5, -0.2, 0.0]), u_prev=np.zeros(2), model=(A_OK, B_OK))
    assert ok.status.value.startswith("optimal")


@pytest.mark.parametrize("backend", ["python", "c"])
@pytest.mark.parametrize("cls", [LM, LMT], ids=["lm", "lmt"])
def test_a_missing_window_is_refused_by_name_and_changes_nothing(arm, la, cls, backend):
    """The C refuses a NULL window it reads (RMPC_BAD_MISSING) instead of reading through it."""
    ctrl = cls(arm=arm, linalg=la, backend=backend)
    twin = cls(arm=arm, linalg=la, backend=backend)
    assert ctrl.backend == backend
    for k, (dx, U, x, u) in enumerate(_good_calls(np.random.default_rng(7), 3)):
        if k == 1:
            with pytest.raises(InputError, match=r"^u_nominal \(50, 2\) is needed by " + cls.__name__):
                ctrl.compute(dx, None, x=x, u_prev=u)
        _same(ctrl.compute(dx, U, x=x, u_prev=u), twin.compute(dx, U, x=x, u_prev=u), f"call {k}")


def test_lq_in_c_takes_a_window_of_lists_as_the_python_pipeline_does(arm, la):
    """A window that is not a float64 array: converted, checked whole, its first row in the command."""
    x, u = np.array([0.3, 0.1, -0.2, 0.0]), np.array([20.0, 3.0])
    rows = [[88.0 - k, 14] for k in range(N)]  # ints and floats, near the limits
    res = {b: LQ(arm=arm, linalg=la, backend=b).compute(np.full(4, 0.2), rows, x=x, u_prev=u) for b in ("c", "python")}
    np.testing.assert_allclose(res["c"].u, res["python"].u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res["c"].u, np.clip(np.array(rows[0]) + res["python"].du, -U_MAX, U_MAX), atol=1e-9)
    rows[N - 1][0] = "x"
    with pytest.raises(InputError, match="^u_nominal"):
        LQ(arm=arm, linalg=la, backend="c").compute(np.full(4, 0.2), rows, x=x, u_prev=u)


@pytest.mark.parametrize("horizon", [12, 80])
def test_lq_in_c_with_another_horizon_checks_the_window_of_that_horizon(arm, la, horizon):
    """LQ's C library has the default layout (N = 50) whatever config.horizon is:
    a window of the config's length is checked whole all the same, and never
    read past its end."""
    cfg = ControllerConfig(horizon=horizon)
    x, u = np.array([0.3, 0.1, -0.2, 0.0]), np.array([20.0, 3.0])
    U = np.tile([89.0, 14.5], (horizon, 1))
    c, py = LQ(cfg, arm=arm, linalg=la, backend="c"), LQ(cfg, arm=arm, linalg=la, backend="python")
    assert c.backend == "c"
    np.testing.assert_allclose(
        c.compute(np.full(4, 0.2), U, x=x, u_prev=u).u, py.compute(np.full(4, 0.2), U, x=x, u_prev=u).u, atol=1e-9
    )
    bad = U.copy()
    bad[horizon - 1, 1] = np.nan
    with pytest.raises(InputError, match="^u_nominal contains NaN or inf"):
        c.compute(np.full(4, 0.2), bad, x=x, u_prev=u)
    X = np.zeros((horizon, 4))
    X[horizon - 1, 0] = 10.0
    with pytest.raises(InputError, match="^x_nominal is outside its bound"):
        c.compute(np.full(4, 0.2), U, x=x, u_prev=u, x_nominal=X)
    with pytest.raises(InputError, match=rf"^u_nominal must have shape \({horizon}, 2\)"):
        c.compute(np.full(4, 0.2), U[:-1], x=x, u_prev=u)
