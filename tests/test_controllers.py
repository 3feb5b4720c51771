"""LQ / LM / LMT controllers: LQ equivalence, the paper's convergence
property, the tail's bookkeeping, and input / configuration validation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import random_arm_point
from oracles.lq import dare_gain

from robotmpc.control import LM, LMT, LQ, ControllerConfig, ControlStatus, InfeasibilityPolicy, OSQPSettings, PhaseTimes
from robotmpc.problem.config import MAX_HORIZON

N = 50
OPT = (ControlStatus.OPTIMAL_UNCONSTRAINED, ControlStatus.OPTIMAL_CONSTRAINED)


def random_dx(rng, ang=(0.05, 0.5), rate=1.0):
    s = rng.choice([-1.0, 1.0], size=2)
    return np.array(
        [s[0] * rng.uniform(*ang), rng.uniform(-rate, rate), s[1] * rng.uniform(*ang), rng.uniform(-rate, rate)]
    )


def random_U(rng, u_max, n=N, frac=0.8):
    c = rng.uniform(-frac, frac, 2) * u_max
    return np.clip(c + rng.uniform(-0.05, 0.05, (n, 2)) * u_max, -0.99 * u_max, 0.99 * u_max)


def lq_prediction(A, B, K, dx, n):
    Phi = A - B @ K
    out = np.empty((n, 2))
    x = dx.copy()
    for i in range(n):
        out[i] = -K @ x
        x = Phi @ x
    return out


# ------------------------------------------------------------------- LQ
def test_lq_controller_is_riccati_feedback(arm, la):
    cfg = ControllerConfig()
    lq = LQ(cfg, linalg=la)
    rng = np.random.default_rng(101)
    for _ in range(20):
        A, B = arm.linearize(*random_arm_point(rng))
        dx = random_dx(rng)
        r = lq.compute(dx, model=(A, B))
        K, P = dare_gain(A, B, np.array(cfg.Q), np.array(cfg.R))
        np.testing.assert_allclose(r.du, -K @ dx, rtol=1e-8, atol=1e-8 * np.abs(K @ dx).max())
        assert r.status is ControlStatus.OPTIMAL_UNCONSTRAINED
        assert r.alpha == 0.0 and r.beta == 0.0
        assert r.cost == pytest.approx(dx @ P @ dx, rel=1e-8)
        assert r.solver_status == "not-run"


@pytest.mark.parametrize("C", [LM, LMT], ids=["lm", "lmt"])
def test_lq_feasible_gives_exactly_the_lq_command(arm, la, C):
    """Where the LQ prediction meets every horizon constraint (checked here with
    scipy's gain and margin), LM and LMT return alpha = beta = 0 and bit for bit
    the LQ controller's command."""
    cfg = ControllerConfig(horizon=N)
    lq, ctl = LQ(cfg, linalg=la), C(cfg, linalg=la)
    rng = np.random.default_rng(102)
    hits = with_tail = 0
    for _ in range(120):
        x, u = random_arm_point(rng)
        A, B = arm.linearize(x, u)
        K, _ = dare_gain(A, B, np.array(cfg.Q), np.array(cfg.R))
        ctl.reset()
        lq.reset()  # the same history, so the same warm start of the gain
        for cycle in range(2):  # the second cycle has a tail (LMT)
            dx = random_dx(rng, ang=(0.01, 0.3), rate=0.5)
            U = random_U(rng, cfg.u_max, frac=0.6)
            r = ctl.compute(dx, U, model=(A, B))
            r_lq = lq.compute(dx, U, model=(A, B))
            total = U + lq_prediction(A, B, K, dx, N)
            if np.max(np.abs(total) - cfg.u_max) > -1e-6:
                continue  # LQ plan not (safely) feasible
            hits += 1
            with_tail += cycle == 1
            assert r.status is ControlStatus.OPTIMAL_UNCONSTRAINED, r.status
            assert r.alpha == 0.0 and r.beta == 0.0
            assert np.array_equal(r.du, r_lq.du)
            assert r.max_violation == 0.0
    assert hits >= 40 and with_tail >= 15, (hits, with_tail)


# ------------------------------------------------------ LMT convergence
def test_lmt_predicted_cost_never_increases_on_a_fixed_linear_model(arm, la):
    """Paper's property: with no disturbance the tail keeps the previous plan
    available, so the optimal predicted cost is non-increasing (horizon 100)."""
    cfg = ControllerConfig(horizon=100)
    lmt = LMT(cfg, linalg=la, backend="python")
    rng = np.random.default_rng(103)
    runs = constrained = tried = 0
    problems = []
    while runs < 10:
        tried += 1
        assert tried < 200, "could not find initial states with binding constraints"
        x = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi), rng.uniform(-2, 2)])
        u = np.array([rng.uniform(60, 85) * rng.choice([-1, 1]), rng.uniform(10, 14) * rng.choice([-1, 1])])
        A, B = arm.linearize(x, u)
        U = np.tile(u, (cfg.horizon, 1))
        dx = random_dx(rng, ang=(0.1, 0.5))
        lmt.reset()
        first = lmt.compute(dx, U, model=(A, B))
        if first.status is not ControlStatus.OPTIMAL_CONSTRAINED:
            continue  # constraints must bind at first (and the start be feasible)
        runs += 1
        prev = first
        for k in range(150):
            dx = A @ dx + B @ prev.du
            r = lmt.compute(dx, U, model=(A, B))
            constrained += r.status is ControlStatus.OPTIMAL_CONSTRAINED
            if r.status is ControlStatus.INFEASIBLE_RECOVERED:
                problems.append(f"run {runs} step {k}: infeasible after a feasible step")
            if r.cost > prev.cost * (1 + 1e-9):
                problems.append(f"run {runs} step {k}: cost {prev.cost!r} -> {r.cost!r} ({r.status.value})")
            prev = r
        assert prev.cost < 0.5 * first.cost  # and it does converge
    assert constrained >= 50, constrained
    assert not problems, "\n".join(problems[:20])


# ------------------------------------------------------------- the tail
def _binding_case(arm, seed):
    rng = np.random.default_rng(seed)
    cfg = ControllerConfig(horizon=N)
    while True:
        x, u = random_arm_point(rng)
        A, B = arm.linearize(x, u)
        dx1, dx2 = random_dx(rng), random_dx(rng)
        U = random_U(rng, cfg.u_max)
        yield cfg, (A, B), dx1, dx2, U


def test_reset_forgets_the_tail(arm, la):
    cases = _binding_case(arm, 104)
    differed = 0
    for _ in range(40):
        cfg, model, dx1, dx2, U = next(cases)
        a, fresh = LMT(cfg, linalg=la), LMT(cfg, linalg=la)
        a.compute(dx1, U, model=model)
        with_tail = a.compute(dx2, U, model=model)
        a.reset()
        after_reset = a.compute(dx2, U, model=model)
        ref = fresh.compute(dx2, U, model=model)
        assert np.array_equal(after_reset.du, ref.du) or np.allclose(after_reset.du, ref.du, rtol=1e-7, atol=1e-7)
        assert after_reset.cost == pytest.approx(ref.cost, rel=1e-7)
        assert after_reset.status is ref.status
        if ref.status is ControlStatus.OPTIMAL_CONSTRAINED and abs(with_tail.cost - ref.cost) > 1e-6 * ref.cost:
            differed += 1
    assert differed >= 3  # the tail really changes the answer, so reset is observable


def test_first_cycle_tail_is_the_lq_candidate(arm, la):
    """Without a plan t = dx: LMT's feasible set is LM's, so the costs agree."""
    cases = _binding_case(arm, 105)
    compared = 0
    for _ in range(40):
        cfg, model, dx1, _, U = next(cases)
        r_lmt = LMT(cfg, linalg=la).compute(dx1, U, model=model)
        r_lm = LM(cfg, linalg=la).compute(dx1, U, model=model)
        if r_lm.status is ControlStatus.OPTIMAL_CONSTRAINED:
            compared += 1
            assert r_lmt.cost == pytest.approx(r_lm.cost, rel=1e-6)
            assert r_lmt.beta == pytest.approx(r_lm.alpha, abs=1e-4)
    assert compared >= 10


def test_arm_linearisation_path_equals_explicit_model(arm, la):
    rng = np.random.default_rng(106)
    cfg = ControllerConfig(horizon=N)
    for C in (LQ, LM, LMT):
        a, b = C(cfg, arm=arm, linalg=la), C(cfg, linalg=la)
        for _ in range(5):
            x, u = random_arm_point(rng)
            dx, U = random_dx(rng), random_U(rng, cfg.u_max)
            ra = a.compute(dx, U, x=x, u_prev=u)
            rb = b.compute(dx, U, model=arm.linearize(x, u))
            assert np.array_equal(ra.du, rb.du) and ra.status is rb.status
            assert ra.cost == rb.cost


def test_result_fields(arm, la):
    rng = np.random.default_rng(107)
    cfg = ControllerConfig(horizon=N)
    for C in (LQ, LM, LMT):
        c = C(cfg, linalg=la)
        for _ in range(5):
            x, u = random_arm_point(rng)
            r = c.compute(random_dx(rng), random_U(rng, cfg.u_max), model=arm.linearize(x, u))
            assert r.du.shape == (2,) and np.all(np.isfinite(r.du))
            assert isinstance(r.status, ControlStatus)
            assert np.isfinite(r.cost) and r.cost >= 0
            assert isinstance(r.times, PhaseTimes)
            parts = [r.times.model, r.times.gains, r.times.cost_matrix, r.times.constraints, r.times.qp]
            assert all(isinstance(p, int) and p >= 0 for p in parts)
            assert r.times.total == sum(parts)
            assert 0.0 <= r.alpha <= 1.0 and 0.0 <= r.beta <= 1.0 and r.alpha + r.beta <= 1.0 + 1e-9


# ----------------------------------------------------------- bad input
@pytest.fixture(scope="module")
def model(arm):
    return arm.linearize(np.array([0.3, 0.0, -0.2, 0.0]), np.array([10.0, 2.0]))


@pytest.mark.parametrize("C", [LQ, LM, LMT], ids=["lq", "lm", "lmt"])
@pytest.mark.parametrize(
    "dx",
    [[np.nan, 0, 0, 0], [0, np.inf, 0, 0], np.zeros(3), np.zeros(5), np.zeros((4, 1))],
    ids=["nan", "inf", "len3", "len5", "col"],
)
def test_bad_dx_raises(la, model, C, dx):
    c = C(ControllerConfig(horizon=N), linalg=la)
    with pytest.raises(ValueError, match="dx"):
        c.compute(np.array(dx, dtype=float), np.zeros((N, 2)), model=model)


@pytest.mark.parametrize("C", [LM, LMT], ids=["lm", "lmt"])
@pytest.mark.parametrize(
    "U",
    [np.zeros((N - 1, 2)), np.zeros((N + 1, 2)), np.zeros((N, 3)), np.zeros(2), None, np.full((N, 2), np.nan)],
    ids=["short", "long", "cols", "vector", "none", "nan"],
)
def test_bad_u_nominal_raises(la, model, C, U):
    c = C(ControllerConfig(horizon=N), linalg=la)
    with pytest.raises(ValueError, match="u_nominal"):
        c.compute(np.full(4, 0.1), U, model=model)


@pytest.mark.parametrize("C", [LQ, LM, LMT], ids=["lq", "lm", "lmt"])
def test_bad_model_raises(la, model, C):
    c = C(ControllerConfig(horizon=N), linalg=la)
    A, B = model
    U = np.zeros((N, 2))
    bad_A = A.copy()
    bad_A[1, 2] = np.nan
    with pytest.raises(ValueError, match="A"):
        c.compute(np.full(4, 0.1), U, model=(bad_A, B))
    with pytest.raises(ValueError, match="B"):
        c.compute(np.full(4, 0.1), U, model=(A, B[:, :1]))
    with pytest.raises(ValueError):  # no model and no arm
        c.compute(np.full(4, 0.1), U, x=np.zeros(4), u_prev=np.zeros(2))


def test_controller_state_unchanged_by_rejected_input(la, model):
    """A rejected call must not corrupt the next one."""
    cfg = ControllerConfig(horizon=N)
    a, b = LMT(cfg, linalg=la), LMT(cfg, linalg=la)
    U = np.tile([60.0, 12.0], (N, 1))
    dx = np.array([0.3, 0.2, -0.3, 0.5])
    a.compute(dx, U, model=model)
    b.compute(dx, U, model=model)
    with pytest.raises(ValueError):
        a.compute(dx, U[:-1], model=model)
    ra, rb = a.compute(0.5 * dx, U, model=model), b.compute(0.5 * dx, U, model=model)
    np.testing.assert_allclose(ra.du, rb.du, rtol=1e-9, atol=1e-9)


Q0 = np.diag([1500.0, 20.0, 500.0, 5.0])


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(Q=Q0 + np.triu(np.ones((4, 4)), 1)), "Q"),
        (dict(Q=np.diag([1500.0, -20.0, 500.0, 5.0])), "Q"),
        (dict(Q=np.eye(3)), "Q"),
        (dict(Q=np.full((4, 4), np.nan)), "Q"),
        (dict(R=np.zeros((2, 2))), "R"),
        (dict(R=np.diag([0.1, -0.1])), "R"),
        (dict(R=np.array([[0.1, 0.05], [0.0, 0.1]])), "R"),
        (dict(R=np.eye(3)), "R"),
        (dict(horizon=0), "horizon"),
        (dict(horizon=MAX_HORIZON + 1), "horizon"),
        (dict(horizon=-5), "horizon"),
        (dict(horizon=10.5), "horizon"),
        (dict(horizon=True), "horizon"),
        (dict(u_max=[90.0, 0.0]), "u_max"),
        (dict(u_max=[-90.0, 15.0]), "u_max"),
        (dict(u_max=[90.0]), "u_max"),
        (dict(ml_factor=0.0), "ml_factor"),
        (dict(ml_factor=-1000.0), "ml_factor"),
        (dict(ml_factor=np.nan), "ml_factor"),
        (dict(policy="clip"), "policy"),
        (dict(policy=None), "policy"),
        (dict(soft_penalty=0.0), "soft_penalty"),
        (dict(riccati_tol=-1.0), "riccati_tol"),
        (dict(x_min=[-1, -1, -1, -1]), "x_m"),
        (dict(x_min=[1, 1, 1, 1], x_max=[-1, -1, -1, -1]), "x_min"),
        (dict(x_min=[-1, -1, -1], x_max=[1, 1, 1]), "x_min"),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_invalid_config_raises_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ControllerConfig(**kwargs)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(max_iter=0), "max_iter"),
        (dict(max_iter=2.5), "max_iter"),
        (dict(eps_abs=0.0), "eps_abs"),
        (dict(eps_rel=-1e-9), "eps_rel"),
        (dict(polish=1), "polish"),
        (dict(constraint_tol=0.0), "constraint_tol"),
    ],
)
def test_invalid_osqp_settings_raise_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        OSQPSettings(**kwargs)


def test_valid_config_is_frozen_and_paper_default():
    c = ControllerConfig()
    np.testing.assert_array_equal(c.Q, Q0)
    np.testing.assert_array_equal(c.R, 0.1 * np.eye(2))
    np.testing.assert_array_equal(c.u_max, [90.0, 15.0])
    assert c.ml_factor == 1000.0 and c.policy is InfeasibilityPolicy.SATURATE
    assert c.has_state_bounds is False
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.horizon = 10
    with pytest.raises(ValueError):
        c.Q[0, 0] = 1.0  # read-only arrays
    # Boundary values are accepted.
    assert ControllerConfig(horizon=1).horizon == 1
    assert ControllerConfig(horizon=100).horizon == 100
    assert ControllerConfig(horizon=MAX_HORIZON).horizon == MAX_HORIZON
    assert ControllerConfig(policy="soft").policy is InfeasibilityPolicy.SOFT
    assert ControllerConfig(Q=np.zeros((4, 4))).Q.sum() == 0  # PSD, not PD, is allowed


@pytest.mark.parametrize("backend", ["python", "c"])
def test_warm_up_reaches_the_qp_and_leaves_no_trace(arm, la, backend):
    """warm_up really solves constrained QPs, then resets: the next cycles
    are identical to a fresh controller's (soft policy and state bounds
    included), because reset also cold-starts every OSQP instance (in C:
    restores every instance's initial state)."""
    from robotmpc.control.mpc import MPC

    A, B = arm.linearize([0.3, 0.0, -0.4, 0.0], [35.0, 9.0])
    configs = [
        ControllerConfig(),
        ControllerConfig(policy="soft"),
        ControllerConfig(x_min=[-np.inf, -3.0, -np.inf, -3.0], x_max=[np.inf, 3.0, np.inf, 3.0]),
    ]
    if backend == "c":
        configs = configs[:2]  # the layouts make codegen builds
    for cfg in configs:
        U = np.tile([35.0, 9.0], (cfg.horizon, 1))
        X = np.zeros((cfg.horizon, 4)) if cfg.has_state_bounds else None
        classes = (LM, LMT) + ((MPC,) if not cfg.has_state_bounds else ())
        for cls in classes:
            fresh, warmed = cls(cfg, linalg=la, backend=backend), cls(cfg, linalg=la, backend=backend)
            assert fresh.backend == warmed.backend == backend
            seen = warmed.warm_up()
            if cls is not MPC:
                assert ControlStatus.OPTIMAL_CONSTRAINED in seen, seen
                assert ControlStatus.INFEASIBLE_RECOVERED in seen, seen
            for dx in ([0.3, 2.0, 0.3, 2.0], [0.25, 1.5, 0.2, 1.8], [0.01, 0.0, 0.01, 0.0], [2.0, 9.0, 2.0, 9.0]):
                a = fresh.compute(dx, U, model=(A, B), x_nominal=X)
                b = warmed.compute(dx, U, model=(A, B), x_nominal=X)
                assert a.status == b.status and a.solver_status == b.solver_status
                assert a.qp_iterations == b.qp_iterations
                np.testing.assert_allclose(a.du, b.du, rtol=1e-12, atol=1e-12)
