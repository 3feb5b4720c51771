"""The input contract (robotmpc/model/contract.py) at the controllers' entry, on both backends.

Expectations are written out by hand from the documented bounds (3 pi rad,
50 rad/s, twice that for deviations, 1e4 N m, 1e6 for model entries), not
computed with the contract's own code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotmpc.control import LMT, LQ, ControllerConfig
from robotmpc.model.contract import InputError, real_array, real_number

N = 50
X0, U0 = np.array([0.3, 0.1, -0.4, 0.2]), np.array([30.0, 5.0])
DX0 = np.array([0.01, 0.1, -0.01, 0.1])
A0 = np.eye(4) + np.diag([0.01, 0.0, 0.01], 1)
B0 = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])


def _call(ctrl, **change):
    args = {"dx": DX0, "u_nominal": np.tile(U0, (N, 1)), "x": X0, "u_prev": U0}
    args.update(change)
    return ctrl.compute(args.pop("dx"), args.pop("u_nominal"), **args)


@pytest.fixture(params=["c", "python"])
def lmt(request, arm, la):
    return LMT(arm=arm, linalg=la, backend=request.param)


# (argument, bad value, the message's start, the bound broken or None)
BAD = [
    ("dx", np.array([0.0, 100.5, 0.0, 0.0]), r"dx is outside its bound: \|dx\[1\]\| = 100\.5 > 100", 100.0),
    ("dx", np.array([19.0, 0.0, 0.0, 0.0]), r"dx is outside its bound: \|dx\[0\]\| = 19 > 18\.8496", 6 * math.pi),
    ("x", np.array([0.0, 0.0, 0.0, -50.01]), r"x is outside its bound: \|x\[3\]\| = 50\.01 > 50", 50.0),
    ("x", np.array([9.5, 0.0, 0.0, 0.0]), r"x is outside its bound: \|x\[0\]\| = 9\.5 > 9\.42478", 3 * math.pi),
    ("u_prev", np.array([0.0, -1.0001e4]), r"u_prev is outside its bound: \|u_prev\[1\]\| = 10001 > 10000", 1e4),
    ("dx", np.array([0.0, np.nan, 0.0, 0.0]), "dx contains NaN or inf", None),
    ("x", np.array([np.inf, 0.0, 0.0, 0.0]), "x contains NaN or inf", None),
    ("dx", [0.0, 0.1, 0.0, 0.1j], r"dx must be real numbers", None),
    ("dx", np.array([True, False, True, False]), r"dx must be real numbers", None),
    ("dx", ["0.1", "0", "0", "0"], r"dx must be real numbers", None),
    ("dx", {"q1": 0.1}, r"dx must be real numbers", None),
    ("dx", np.array([0.1, None, 0.0, 0.0], dtype=object), r"dx must be real numbers", None),
    ("u_prev", "1.5", r"u_prev must be real numbers", None),
    ("dx", np.zeros(3), r"dx must have shape \(4,\), got \(3,\)", None),
    ("dx", 0.1, r"dx must have shape \(4,\), got \(\)", None),
]


@pytest.mark.parametrize("argument, value, message, bound", BAD)
def test_every_bad_input_is_one_named_input_error_and_the_controller_stays_usable(lmt, argument, value, message, bound):
    before = _call(lmt)
    lmt.reset()
    with pytest.raises(InputError, match="^" + message) as info:
        _call(lmt, **{argument: value})
    assert isinstance(info.value, ValueError)
    assert info.value.argument == argument
    assert info.value.bound == (None if bound is None else pytest.approx(bound, rel=1e-15))
    again = _call(lmt)
    np.testing.assert_array_equal(again.du, before.du)


@pytest.mark.parametrize(
    "row, col, value, message",
    [
        (49, 0, 1.00001e4, r"u_nominal is outside its bound: \|u_nominal\[49, 0\]\| = 10000\.1 > 10000"),
        (0, 1, np.nan, "u_nominal contains NaN or inf"),
    ],
)
def test_the_nominal_window_is_checked_element_by_element(lmt, row, col, value, message):
    U = np.tile(U0, (N, 1))
    U[row, col] = value
    with pytest.raises(InputError, match="^" + message):
        _call(lmt, u_nominal=U)


@pytest.mark.parametrize("backend", ["c", "python"])
@pytest.mark.parametrize(
    "which, index, value, message",
    [
        ("A", (2, 3), 2e6, r"A is outside its bound: \|A\[2, 3\]\| = 2e\+06 > 1e\+06"),
        ("B", (3, 1), -1.5e6, r"B is outside its bound: \|B\[3, 1\]\| = 1\.5e\+06 > 1e\+06"),
    ],
)
def test_a_given_model_is_bounded(arm, la, backend, which, index, value, message):
    ctrl = LQ(arm=arm, linalg=la, backend=backend)
    A, B = A0.copy(), B0.copy()
    {"A": A, "B": B}[which][index] = value
    with pytest.raises(InputError, match="^" + message):
        ctrl.compute(DX0, model=(A, B))
    with pytest.raises(InputError, match="^model must be a pair"):
        ctrl.compute(DX0, model=A)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_values_on_the_bounds_are_accepted_and_give_a_finite_command(arm, la, backend):
    ctrl = LMT(arm=arm, linalg=la, backend=backend)
    r = _call(
        ctrl,
        dx=np.array([6 * math.pi, 100.0, -6 * math.pi, -100.0]),
        x=np.array([3 * math.pi, 50.0, -3 * math.pi, -50.0]),
        u_prev=np.array([1e4, -1e4]),
    )
    assert np.isfinite(r.du).all()


def test_real_array_and_real_number_by_hand():
    np.testing.assert_array_equal(real_array("v", [1, 2]), [1.0, 2.0])  # ints are numbers
    assert real_array("v", np.arange(3, dtype=np.int32)).dtype == np.float64
    for bad in (True, "2", None, 1j, np.bool_(True)):
        with pytest.raises(InputError, match="^k must be a real number"):
            real_number("k", bad)
    assert real_number("k", 3, integer=True, low=1) == 3
    with pytest.raises(InputError, match=r"^k must be >= 1, got 0") as info:
        real_number("k", 0, low=1)
    assert info.value.bound == 1
    with pytest.raises(InputError, match=r"^k must be an integer, got 2\.5"):
        real_number("k", 2.5, integer=True)


# ----------------------------------------------------------------- configs
@pytest.mark.parametrize(
    "kwargs, message, bound",
    [
        (dict(ml_factor=1e15), r"ml_factor must be <= 1e\+06, got 1e\+15", 1e6),
        (dict(ml_factor=True), r"ml_factor must be a real number", None),
        (dict(Q=1e200 * np.eye(4)), r"Q is outside its bound: largest eigenvalue 1e\+200 > 1e\+08", 1e8),
        (dict(R=1e300 * np.eye(2)), r"R is outside its bound: eigenvalues 1e\+300 \.\. 1e\+300", 1e8),
        (dict(R=np.diag([1e-7, 1e-7])), r"R is outside its bound: eigenvalues 1e-07", 1e-6),
        (dict(R=np.diag([1e-5, 1e4])), r"R is too ill-conditioned: condition number 1e\+09 > 1e\+08", 1e8),
        (dict(Q=np.diag([1e8, 0, 0, 0]), R=np.diag([1e-5, 1e-5])), r"Q is too heavy for R: .* 1e\+13 > 1e\+12", 1e12),
        (dict(Q=np.eye(4) * (1 + 1e-3j)), r"Q must be real numbers", None),
        (dict(R=[[0.1, 0], [0, "0.1"]]), r"R must be real numbers", None),
        (dict(u_max=[90.0, 15.0 + 0j]), r"u_max must be real numbers", None),
        (dict(u_max=[True, 15.0]), r"u_max must be real numbers", None),  # numpy would make it [1.0, 15.0]
        (dict(u_max=[2e4, 15.0]), r"u_max is outside its bound: \|u_max\[0\]\| = 20000 > 10000", 1e4),
        (dict(x_min=[-1, -2j, -1, -2], x_max=[1, 2, 1, 2]), r"x_min must be real numbers", None),
        (
            dict(x_min=[-np.inf, -60.0, -np.inf, -2], x_max=[np.inf, 2, np.inf, 2]),
            r"x_min is outside its bound: \|x_min\[1\]\| = 60 > 50",
            50.0,
        ),
        (dict(soft_penalty=1e13), r"soft_penalty must be <= 1e\+12", 1e12),
        (dict(observer_gain=0.0), r"observer_gain must be in \(0, 1\]", 0.0),
    ],
)
def test_a_config_outside_the_contract_is_refused_naming_the_field(kwargs, message, bound):
    with pytest.raises(InputError, match="^" + message) as info:
        ControllerConfig(**kwargs)
    assert info.value.bound == bound


def test_the_paper_config_and_unbounded_state_entries_are_inside_the_contract():
    cfg = ControllerConfig(x_min=[-np.inf, -2.0, -np.inf, -2.5], x_max=[np.inf, 2.0, np.inf, 2.5])
    assert np.isinf(cfg.x_min[0]) and cfg.x_max[3] == 2.5
    assert ControllerConfig(Q=np.zeros((4, 4))).Q.sum() == 0
    assert ControllerConfig(ml_factor=1e6, R=np.diag([1e-6, 1e2])).ml_factor == 1e6


# ------------------------------------------------------------- trajectories
@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(q_start=(0.0, True), q_end=(1.0, 1.0)), r"trajectory.q_start must be real numbers"),
        (dict(q_start=(0.0, 0.0), q_end=(10.0, 0.0)), r"trajectory.q_end is outside its bound: .* 10 > 9\.42478"),
        # 1.875 * 3 / 0.1 = 56.25 rad/s > 50
        (dict(q_start=(0.0, 0.0), q_end=(3.0, 0.0), duration=0.1), r"trajectory.duration is too short .* 56\.25 rad/s"),
        (dict(q_start=(0.0, 0.0), q_end=(1.0, 0.0), duration=0.0), r"trajectory.duration must be positive"),
        (dict(q_start=(0.0, 0.0), q_end=(1.0, 0.0), t_start=-1.0), r"trajectory.t_start must be >= 0"),
    ],
)
def test_a_trajectory_outside_the_contract_is_refused(kwargs, message):
    from robotmpc.sim.trajectory import QuinticTrajectory

    with pytest.raises(InputError, match="^" + message):
        QuinticTrajectory(**kwargs)
    assert QuinticTrajectory(q_start=(0.0, 0.0), q_end=(3.0, 0.0), duration=0.2).duration == 0.2  # 28 rad/s
