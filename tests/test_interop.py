"""Interop and the loop's API (issue 24, item 4): a python-control StateSpace as
the model, the gains and the predicted plan of the last cycle, the hint of a
short horizon window.

Oracles are independent of the package: scipy's DARE solver for the gains, a
numpy rollout written here for the plan (from scipy's gains and the result's
alpha, beta), a twin controller for "a refused call changes nothing".
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from robotmpc import Arm
from robotmpc.control import LM, LMT, LQ, ControllerConfig
from robotmpc.control.mpc import MPC
from robotmpc.model.contract import InputError

CONTROLLERS = {"lq": LQ, "lm": LM, "lmt": LMT}
BACKENDS = ("c", "python")
X0 = np.array([0.3, 0.1, -0.4, 0.2])
U0 = np.array([30.0, 5.0])
WINDOW = np.tile(U0, (50, 1))
V = np.array([0.01, 0.4, -0.01, 0.5])
# The deviation at these cycles is KICKS[k] * V; between them the loop is
# closed on the linear model, dx+ = A dx + B du, so that LMT's tail is worth
# taking. Every path of the cycle: the QP with and without a tail (12 V, then
# closing), the LQ plan feasible (0.01 V), no (alpha, beta) feasible (30 V).
KICKS = {0: 12.0, 5: 0.01, 6: 30.0, 7: 2.0}
CYCLES = 9
FIELDS = ("du", "alpha", "beta", "status", "cost", "max_violation", "solver_status", "qp_iterations", "u")


@pytest.fixture(scope="module")
def arm():
    return Arm()


@pytest.fixture(scope="module")
def model(arm):
    return arm.linearize(X0, U0)


def _same(a, b) -> None:
    """Two results equal bit for bit (times aside)."""
    for f in FIELDS:
        va, vb = getattr(a, f), getattr(b, f)
        if isinstance(va, np.ndarray):
            assert va.tobytes() == vb.tobytes(), f
        else:
            assert va == vb or (va != va and vb != vb), f


def _loop(ctrl, A, B, model=None):
    """Yield (dx, result) of CYCLES cycles of ctrl (see KICKS)."""
    dx = res = None
    for k in range(CYCLES):
        dx = KICKS[k] * V if k in KICKS else A @ dx + B @ res.du
        res = ctrl.compute(dx, WINDOW, model=(A, B) if model is None else model)
        yield dx, res


def _ss(A, B, dt=0.01):
    control = pytest.importorskip("control")  # python-control, in the test extra
    return control.ss(A, B, np.eye(A.shape[0]), np.zeros(B.shape), dt)


def _dare_gain(A, B, Q, R):
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


# ------------------------------------------------------------ StateSpace models
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_state_space_model_gives_the_pair_s_results_bit_for_bit(arm, model, name, backend):
    # Catches: the StateSpace's A and B read transposed, converted lossily, or
    # the C and C's D taken for them; a per-call difference the tail carries on.
    A, B = model
    pair = CONTROLLERS[name](arm=arm, backend=backend)
    ss = CONTROLLERS[name](arm=arm, backend=backend)
    assert pair.backend == ss.backend == backend
    seen = set()
    for (_, a), (_, b) in zip(_loop(pair, A, B), _loop(ss, A, B, _ss(A, B))):
        _same(a, b)
        assert pair.prediction().du.tobytes() == ss.prediction().du.tobytes()
        seen.add(a.status.value)
    if name != "lq":  # the loop reached the QP
        assert {"optimal-constrained", "optimal-unconstrained", "infeasible-recovered"} <= seen
    if name == "lmt":
        assert pair._cycle is None or pair._cycle.tail is not None


@pytest.mark.parametrize("backend", BACKENDS)
def test_discrete_models_of_unspecified_period_and_duck_types_are_accepted(arm, model, backend):
    # Catches: dt = True (python-control's "discrete, period unspecified")
    # taken as the number 1 and refused as another period; an object without dt refused.
    from types import SimpleNamespace

    A, B = model
    ref = LM(arm=arm, backend=backend).compute(12.0 * V, WINDOW, model=(A, B))
    assert ref.status.value == "optimal-constrained"
    for m in (_ss(A, B, True), SimpleNamespace(A=A, B=B), SimpleNamespace(A=A.tolist(), B=B.tolist(), dt=0.01)):
        _same(LM(arm=arm, backend=backend).compute(12.0 * V, WINDOW, model=m), ref)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_continuous_or_foreign_period_models_are_refused_and_change_nothing(arm, model, name, backend):
    # Catches: a continuous-time A (the derivative's, not the step's) used as
    # if discrete; a model at another period accepted; a refused call that
    # leaves a tail, a warm start or a kept plan behind.
    A, B = model
    ctrl = CONTROLLERS[name](arm=arm, backend=backend)
    twin = CONTROLLERS[name](arm=arm, backend=backend)
    bad = {
        "continuous-time \\(dt = 0\\)": _ss(A, B, 0),
        "unspecified timebase \\(dt = None\\)": _ss(A, B, None),
        "sampled at dt = 0.02 s, the controller runs at T = 0.01 s": _ss(A, B, 0.02),
    }
    loops = zip(_loop(ctrl, A, B), _loop(twin, A, B))
    for k, ((dx, a), (_, b)) in enumerate(loops):
        _same(a, b)
        if k in (1, 5):  # the calls refused between two cycles, with and without a tail
            before = (ctrl.gains(), ctrl.prediction())
            nxt = A @ dx + B @ a.du
            for message, sys in bad.items():
                with pytest.raises(InputError, match=message) as err:
                    ctrl.compute(nxt, WINDOW, model=sys)
                assert err.value.argument == "model"
                assert "\n" not in str(err.value)
            after = (ctrl.gains(), ctrl.prediction())
            assert before[0].K_lq.tobytes() == after[0].K_lq.tobytes()
            assert before[1].du.tobytes() == after[1].du.tobytes()
    assert ctrl.prediction().dx.tobytes() == twin.prediction().dx.tobytes()


def test_a_controller_without_an_arm_has_no_period_to_check(model):
    # Catches: a period invented for an arm-less controller (it has none: its
    # weights are per step of whatever model it is given).
    A, B = model
    a = LM(backend="python").compute(12.0 * V, WINDOW, model=_ss(A, B, 0.001))
    _same(a, LM(backend="python").compute(12.0 * V, WINDOW, model=(A, B)))


# ------------------------------------------------------------------- the gains
def _oracle_plan(A, B, K, K_ml, w, z, N):
    """du_i = -K Phi^i w - K_ml Phi_ml^i z and x_i = Phi^i w + Phi_ml^i z, written out."""
    du, x = [], []
    Phi, Phi_ml = A - B @ K, A - B @ K_ml
    for _ in range(N):
        x.append(w + z)
        du.append(-K @ w - K_ml @ z)
        w, z = Phi @ w, Phi_ml @ z
    x.append(w + z)
    return np.array(du), np.array(x)


def _split(name, alpha, beta, dx, tail):
    """The split [w; z] of dx the reading notes define for each controller."""
    if name == "lq":
        w = dx
    elif name == "lm":
        w = (1.0 - alpha) * dx
    else:
        w = (1.0 - alpha - beta) * dx + alpha * tail
    return w, dx - w


# The generated doubling solves are accepted at a relative residual below
# riccati_tol = 1e-8 and converge to ~1e-15 on the arm's models; scipy's
# Schur-based solution of the same DARE differs from them by 1.6e-12 of |K|
# (K_ML: 2e-12; measured on both backends). 1e-9 leaves a margin of ~500 and
# still fails a gain of other weights (Q x 2, R x 10 move K by 1e-2 or more).
GAIN_RTOL = 1e-9
# The plan from those gains over N = 50 steps of closed loops whose powers stay
# below 8.5 in norm: measured 6.4e-12 of the plan's size; 1e-8 leaves ~1500.
PLAN_RTOL = 1e-8


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_gains_and_plan_against_scipy_and_a_numpy_rollout(arm, model, name, backend):
    # Catches: K_LQ of other weights, K_ML without ml_factor, a stale K_ML
    # reported for a cycle that did not solve it, the plan rolled out with A
    # instead of Phi, the two modes mixed up, alpha and beta swapped, the
    # tail left out, a first row that is not the command.
    A, B = model
    cfg = ControllerConfig()
    N = cfg.horizon
    K_ref = _dare_gain(A, B, cfg.Q, cfg.R)
    K_ml_ref = _dare_gain(A, B, cfg.Q, cfg.R * cfg.ml_factor)
    ctrl = CONTROLLERS[name](cfg, arm=arm, backend=backend)
    tail = None  # the oracle's own continuation of the previous plan (LMT)
    ml_seen, tail_seen = 0, 0
    for dx, res in _loop(ctrl, A, B):
        g, p = ctrl.gains(), ctrl.prediction()
        scale = np.abs(K_ref).max()
        assert np.abs(g.K_lq - K_ref).max() <= GAIN_RTOL * scale
        used_ml = res.status.value != "optimal-unconstrained"
        assert (g.K_ml is not None) == used_ml
        if used_ml:
            ml_seen += 1
            assert np.abs(g.K_ml - K_ml_ref).max() <= GAIN_RTOL * np.abs(K_ml_ref).max()
        w, z = _split(name, res.alpha, res.beta, dx, dx if tail is None else tail)
        du, x = _oracle_plan(A, B, K_ref, K_ml_ref, w, z, N)
        assert p.du.shape == (N, 2) and p.dx.shape == (N + 1, 4)
        size = max(np.abs(du).max(), 1e-300)
        np.testing.assert_allclose(p.du, du, rtol=0, atol=PLAN_RTOL * size)
        np.testing.assert_allclose(p.dx, x, rtol=0, atol=PLAN_RTOL * max(np.abs(x).max(), 1e-300))
        np.testing.assert_allclose(p.w + p.z, dx, rtol=0, atol=1e-15 * np.abs(dx).max())
        np.testing.assert_allclose(p.du[0], res.du, rtol=0, atol=1e-12 * size)
        assert p.dx[0].tolist() == pytest.approx(dx.tolist(), rel=1e-15, abs=1e-15)
        tail = (A - B @ K_ref) @ w
        tail_seen += res.alpha > 0.5
    assert ml_seen >= (0 if name == "lq" else 5)
    assert tail_seen >= (3 if name == "lmt" else 0)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_the_backends_keep_the_same_gains_and_plan(arm, model, name):
    # Catches: the C getter reading another buffer than the cycle wrote (K_ML
    # of an earlier cycle, the unconstrained column, a row-major slip).
    A, B = model
    c, py = CONTROLLERS[name](arm=arm, backend="c"), CONTROLLERS[name](arm=arm, backend="python")
    for (_, rc), (_, rp) in zip(_loop(c, A, B), _loop(py, A, B)):
        assert rc.status is rp.status
        gc, gp = c.gains(), py.gains()
        np.testing.assert_allclose(gc.K_lq, gp.K_lq, rtol=0, atol=GAIN_RTOL * np.abs(gp.K_lq).max())
        assert (gc.K_ml is None) == (gp.K_ml is None)
        pc, pp = c.prediction(), py.prediction()
        # The QP's alpha, beta agree to OSQP's accuracy (tests/test_cycle_c_equivalence.py: du to 1e-7 N m).
        np.testing.assert_allclose(pc.du, pp.du, rtol=0, atol=1e-6 * max(np.abs(pp.du).max(), 1.0))
        np.testing.assert_allclose(pc.dx, pp.dx, rtol=0, atol=1e-6 * max(np.abs(pp.dx).max(), 1.0))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_before_a_cycle_after_reset_and_after_refused_or_failed_calls(arm, model, name, backend):
    # Catches: an accessor returning zeros (or the warm-up's stand-in) before
    # any cycle; reset forgetting the tail but not the kept plan; a refused
    # input or an unconverged Riccati solve overwriting what was kept.
    A, B = model
    ctrl = CONTROLLERS[name](arm=arm, backend=backend)
    for read in (ctrl.gains, ctrl.prediction):
        with pytest.raises(RuntimeError, match="no successful cycle since it was made or reset"):
            read()
    ctrl.compute(12.0 * V, WINDOW, model=(A, B))
    g, p = ctrl.gains(), ctrl.prediction()
    with pytest.raises(InputError):
        ctrl.compute(np.array([np.nan, 0, 0, 0]), WINDOW, model=(A, B))
    with pytest.raises(InputError, match="u_nominal must have shape"):
        ctrl.compute(0.01 * V, WINDOW[:10], model=(A, B))
    # No stabilising gain (unstable, not actuated): the Riccati solve fails, the model's InputError.
    with pytest.raises(InputError, match="model"):
        ctrl.compute(0.01 * V, WINDOW, model=(2.0 * np.eye(4), np.zeros((4, 2))))
    g2, p2 = ctrl.gains(), ctrl.prediction()
    assert g2.K_lq.tobytes() == g.K_lq.tobytes()
    assert (g2.K_ml is None) == (g.K_ml is None)
    assert p2.du.tobytes() == p.du.tobytes() and p2.dx.tobytes() == p.dx.tobytes()
    ctrl.warm_up(attempts=6)  # ends with a reset
    with pytest.raises(RuntimeError, match="no successful cycle"):
        ctrl.prediction()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_what_is_kept_does_not_alias_the_caller_s_buffers(arm, model, name, backend):
    # Catches: the Python pipeline keeping references to the caller's dx, A
    # and B (float64 arrays pass the contract without a copy), so that a loop
    # reusing its buffers changes the plan of a cycle already run.
    A, B = (m.copy() for m in model)
    for scale in (0.01, 12.0):  # the LQ plan (w = dx) and the QP's split
        dx = scale * V
        ctrl = CONTROLLERS[name](arm=arm, backend=backend)
        ctrl.compute(dx, WINDOW, model=(A, B))
        g, p = ctrl.gains(), ctrl.prediction()
        saved = [dx.copy(), A.copy(), B.copy()]
        dx[:], A[:], B[:] = 0.5, 0.25, 0.125
        assert ctrl.prediction().dx.tobytes() == p.dx.tobytes()
        assert ctrl.prediction().du.tobytes() == p.du.tobytes()
        assert ctrl.gains().K_lq.tobytes() == g.K_lq.tobytes()
        dx[:], A[:], B[:] = saved


@pytest.mark.parametrize("backend", BACKENDS)
def test_lq_plan_has_the_configured_horizon(arm, model, backend):
    # Catches: the C's LQ library (built for the default horizon whatever
    # config.horizon says) rolling out its own horizon.
    A, B = model
    ctrl = LQ(ControllerConfig(horizon=10), arm=arm, backend=backend)
    ctrl.compute(2.0 * V, model=(A, B))
    p = ctrl.prediction()
    assert p.du.shape == (10, 2) and p.dx.shape == (11, 4)


@pytest.mark.parametrize("backend", BACKENDS)
def test_mpc_plan_is_its_qp_solution(arm, model, backend):
    # Catches: the MPC peer reporting the LQ rollout, or its QP's states and
    # inputs read from the wrong offsets of the solution vector.
    A, B = model
    ctrl = MPC(arm=arm, backend=backend)
    res = ctrl.compute(12.0 * V, WINDOW, model=(A, B))
    assert res.status.value == "optimal-constrained"
    p, g = ctrl.prediction(), ctrl.gains()
    assert g.K_ml is None and p.w is None
    np.testing.assert_allclose(p.dx[0], 12.0 * V, rtol=0, atol=1e-5)
    # The QP's equality constraints x_i+1 = A x_i + B du_i, to OSQP's accuracy.
    step = p.dx[1:] - p.dx[:-1] @ A.T - p.du @ B.T
    assert np.abs(step).max() <= 1e-4 * max(np.abs(p.dx).max(), 1.0)
    np.testing.assert_allclose(p.du[0], res.du, rtol=0, atol=1e-4 * np.abs(p.du).max())


# --------------------------------------------------------- the window's hint
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["lq", "lm"])
def test_a_short_window_says_how_to_extend_it(arm, model, name, backend):
    # Catches: a hint that breaks the one-line error, or shows for an array
    # that is wrong otherwise (another number of columns, more rows).
    A, B = model
    ctrl = CONTROLLERS[name](arm=arm, backend=backend)
    for arg, window in (("u_nominal", WINDOW), ("x_nominal", np.zeros((50, 4)))):
        given = {"u_nominal": WINDOW, "x_nominal": None, arg: window[:10]}
        with pytest.raises(InputError) as err:
            ctrl.compute(0.01 * V, given["u_nominal"], model=(A, B), x_nominal=given["x_nominal"])
        text = str(err.value)
        assert err.value.argument == arg
        assert text.startswith(f"{arg} must have shape (50, {window.shape[1]}), got (10, {window.shape[1]})")
        assert "repeating its last row" in text and "robotmpc.sim.trajectory.nominal" in text
        assert "\n" not in text
        for wrong in (np.zeros((50, window.shape[1] + 1)), np.zeros((60, window.shape[1]))):
            given[arg] = wrong
            with pytest.raises(InputError) as err:
                ctrl.compute(0.01 * V, given["u_nominal"], model=(A, B), x_nominal=given["x_nominal"])
            assert "repeating" not in str(err.value)


def test_the_hint_is_what_the_loop_does_past_the_plan_s_end(arm):
    # Catches: a hint that no longer says what nominal does: past the
    # quintic's end its samples repeat (the end pose held, still torques).
    from robotmpc.sim.trajectory import QuinticTrajectory, nominal

    plan = QuinticTrajectory((0.0, 0.0), (0.5, -0.3), 0.0, 0.2)
    nom = nominal(arm, plan, 60)
    assert np.array_equal(nom.x[30:], np.repeat(nom.x[-1:], 30, axis=0))
    assert np.allclose(nom.u[30:], nom.u[-1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_offset_free_forwards_the_inner_gains_and_its_plan_in_its_own_frame(arm, backend):
    # Catches: the accessors missing on the wrapper, or its plan left in the inner
    # controller's shifted frame (U_N - d), where du[0] is not the command.
    from robotmpc.control import OffsetFree

    A, B = arm.linearize(X0, U0)
    ctrl = OffsetFree(LMT(ControllerConfig(), arm=arm, backend=backend), arm=arm)
    x_prev, u = X0.copy(), U0.copy()
    for _ in range(4):
        x = arm.step(x_prev, u) + (0.0, 0.05, 0.0, 0.05)  # an unmodelled push: d is learnt
        res = ctrl.compute(x - X0, WINDOW, x=x, u_prev=u)
        x_prev, u = x, res.u
    assert np.abs(res.torque_offset).max() > 1e-3
    g, p = ctrl.gains(), ctrl.prediction()
    assert g.K_lq.tobytes() == ctrl.inner.gains().K_lq.tobytes()
    np.testing.assert_allclose(p.du[0], res.du, rtol=0, atol=1e-9)
    np.testing.assert_allclose(p.du - ctrl.inner.prediction().du, -np.tile(res.torque_offset, (50, 1)), atol=1e-12)


def test_c_library_names_the_files_a_c_program_includes_and_links(arm):
    # Catches: a header path built for another directory or prefix than the library loaded.
    ctrl = LMT(ControllerConfig(), arm=arm, backend="c")
    lib = ctrl.c_library()
    assert lib.library.is_file() and lib.header.is_file() and lib.header.parent == lib.library.parent
    assert lib.library.name == f"lib{lib.prefix}.so"
    assert f"int {lib.prefix}_cycle(" in lib.header.read_text()
    assert LMT(ControllerConfig(), arm=arm, backend="python").c_library() is None
