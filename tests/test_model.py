"""The compiled arm against independent oracles.

Oracles: the in-process CasADi functions (codegen fidelity), central finite
differences (Jacobians), the Euler-Lagrange equations applied to the energies
by AD and the closed form (Newton-Euler), hand-derived gravity torques, scipy's
adaptive integrator (one-step accuracy) and conservation of energy.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_states
from scipy.integrate import solve_ivp

RNG_SEED = 20261212


def _rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))


def test_compiled_equals_symbolic(arm, sym):
    rng = np.random.default_rng(RNG_SEED)
    xs = random_states(rng, 50)
    us = rng.uniform(-20, 20, size=(50, 2))
    for x, u in zip(xs, us):
        assert _rel_err(arm.forward_dynamics(x, u), np.array(sym["forward_dynamics"](x, u)).ravel()) < 1e-12
        assert _rel_err(arm.step(x, u), np.array(sym["step"](x, u)).ravel()) < 1e-12
        assert _rel_err(arm.plant_step(x, u), np.array(sym["plant_step"](x, u)).ravel()) < 1e-12
        A, B = arm.linearize(x, u)
        A_s, B_s = (np.array(m) for m in sym["linearize"](x, u))
        # Symbolic outputs are A' and B' (emitted transposed).
        assert _rel_err(A, A_s.T) < 1e-12 and _rel_err(B, B_s.T) < 1e-12
        q, dq, ddq = x[[0, 2]], x[[1, 3]], u
        tau_s = np.array(sym["inverse_dynamics"](q, dq, ddq)).ravel()
        assert _rel_err(arm.inverse_dynamics(q, dq, ddq), tau_s) < 1e-12


def test_jacobians_match_central_differences(arm):
    rng = np.random.default_rng(RNG_SEED + 1)
    h = 1e-6
    for x in random_states(rng, 20):
        u = rng.uniform(-20, 20, size=2)
        A, B = arm.linearize(x, u)
        A_fd = np.column_stack([(arm.step(x + h * e, u) - arm.step(x - h * e, u)) / (2 * h) for e in np.eye(4)])
        B_fd = np.column_stack([(arm.step(x, u + h * e) - arm.step(x, u - h * e)) / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(A, A_fd, atol=1e-6, rtol=1e-6)
        np.testing.assert_allclose(B, B_fd, atol=1e-6, rtol=1e-6)


def test_newton_euler_equals_lagrange(arm, sym):
    rng = np.random.default_rng(RNG_SEED + 2)
    for x in random_states(rng, 50):
        q, dq = x[[0, 2]], x[[1, 3]]
        ddq = rng.uniform(-30, 30, size=2)
        tau = arm.inverse_dynamics(q, dq, ddq)
        D, h, c = arm.lagrange(q, dq)
        np.testing.assert_allclose(tau, D @ ddq + h + c, rtol=1e-12, atol=1e-10)
        # ...and the closed form equals Euler-Lagrange applied to the energies by AD.
        De, he, ce = (np.array(m) for m in sym["lagrange_from_energy"](q, dq))
        np.testing.assert_allclose(D, De.T, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(h, he.ravel(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c, ce.ravel(), rtol=1e-12, atol=1e-12)


def test_inertia_matrix_symmetric_positive_definite(arm):
    rng = np.random.default_rng(RNG_SEED + 3)
    for x in random_states(rng, 20):
        D, _, _ = arm.lagrange(x[[0, 2]], x[[1, 3]])
        np.testing.assert_array_equal(D, D.T)
        assert np.all(np.linalg.eigvalsh(D) > 0)


def test_forward_dynamics_inverts_inverse_dynamics(arm):
    rng = np.random.default_rng(RNG_SEED + 4)
    for x in random_states(rng, 50):
        q, dq = x[[0, 2]], x[[1, 3]]
        ddq = rng.uniform(-30, 30, size=2)
        xdot = arm.forward_dynamics(x, arm.inverse_dynamics(q, dq, ddq))
        np.testing.assert_allclose(xdot[[1, 3]], ddq, rtol=1e-10, atol=1e-9)
        np.testing.assert_array_equal(xdot[[0, 2]], dq)


def test_gravity_torques_by_hand(arm, params):
    p = params
    zero = np.zeros(2)
    # Both links horizontal (q1 = 0, q2 = 0): full lever arms.
    tau = arm.inverse_dynamics(zero, zero, zero)
    assert tau[1] == pytest.approx(p.m2 * p.lc2 * p.g, rel=1e-14)
    assert tau[0] == pytest.approx((p.m1 * p.lc1 + p.m2 * p.l1 + p.m2 * p.lc2) * p.g, rel=1e-14)
    assert tau[1] == pytest.approx(4.5 * 0.215 * 9.81, rel=1e-14)
    assert tau[0] == pytest.approx((5.0 * 0.215 + 4.5 * 0.43 + 4.5 * 0.215) * 9.81, rel=1e-14)
    # Straight up: no gravity torque.
    np.testing.assert_allclose(arm.inverse_dynamics([np.pi / 2, 0.0], zero, zero), zero, atol=1e-12)
    # Link 1 up, link 2 horizontal (q2 = -pi/2 points it along +x): only link 2's lever arm m2 lc2 g.
    tau = arm.inverse_dynamics([np.pi / 2, -np.pi / 2], zero, zero)
    np.testing.assert_allclose(tau, [p.m2 * p.lc2 * p.g, p.m2 * p.lc2 * p.g], rtol=1e-12)
    # Hanging down: no torque, and a positive (counter-clockwise) push is needed to hold q1 = 0.
    np.testing.assert_allclose(arm.inverse_dynamics([-np.pi / 2, 0.0], zero, zero), zero, atol=1e-12)


def test_pure_inertia_torque_by_hand(arm, params):
    """At rest, horizontal-free (gravity removed by subtracting c), tau = D ddq."""
    p = params
    q = np.array([0.0, 0.0])
    tau = arm.inverse_dynamics(q, np.zeros(2), [1.0, 0.0]) - arm.inverse_dynamics(q, np.zeros(2), np.zeros(2))
    d11 = p.m1 * p.lc1**2 + p.I1 + p.m2 * (p.l1**2 + p.lc2**2 + 2 * p.l1 * p.lc2) + p.I2
    d21 = p.m2 * (p.lc2**2 + p.l1 * p.lc2) + p.I2
    np.testing.assert_allclose(tau, [d11, d21], rtol=1e-13)


def test_step_accuracy_against_adaptive_integrator(arm, sym):
    """One step of the controller's model (RK4, 8 substeps over 10 ms) and of
    the plant map (16 substeps) against a tight adaptive solution (DOP853,
    rtol = atol = 1e-13) over the operating range: any angles, rates up to
    3 rad/s, torques inside the paper's limits (|u1| <= 90, |u2| <= 15 N m,
    joint accelerations up to ~100 rad/s^2).

    Measured over 2 x 20,000 seeded points: worst 1.9e-7 (model) and 1.2e-8
    (plant), medians 9e-11 and 5e-12; the bounds sit just above those worst
    cases, and 2,000 points are enough to find errors within 2x of them. All
    points are integrated as one ODE (the in-process CasADi dynamics mapped
    over them), which is as tight for each as a solve of its own (checked on
    three).
    """
    n = 2000
    rng = np.random.default_rng(RNG_SEED + 5)
    X = random_states(rng, n)
    U = rng.uniform([-90, -15], [90, 15], size=(n, 2))
    F = sym["forward_dynamics"].map(n)
    ref = (
        solve_ivp(
            lambda t, s: np.asarray(F(s.reshape(n, 4).T, U.T)).T.ravel(),
            (0.0, arm.dt),
            X.ravel(),
            method="DOP853",
            rtol=1e-13,
            atol=1e-13,
        )
        .y[:, -1]
        .reshape(n, 4)
    )
    for i in (0, n // 2, n - 1):
        alone = solve_ivp(
            lambda t, s, u=U[i]: arm.forward_dynamics(s, u),
            (0.0, arm.dt),
            X[i],
            method="DOP853",
            rtol=1e-13,
            atol=1e-13,
        ).y[:, -1]
        np.testing.assert_allclose(ref[i], alone, rtol=0, atol=1e-12)
    model = np.array([np.abs(arm.step(X[i], U[i]) - ref[i]).max() for i in range(n)])
    plant = np.array([np.abs(arm.plant_step(X[i], U[i]) - ref[i]).max() for i in range(n)])
    assert model.max() < 2.5e-7 and plant.max() < 1.5e-8
    assert np.median(model) < 2e-10 and np.median(plant) < 1e-11
    # The plant map really is the finer one, by RK4's 2^4 = 16 at equal steps.
    assert 8 < np.median(model) / np.median(plant) < 32


def test_energy_conserved_in_free_swing(arm, sym):
    """1 s of free swing (u = 0) from a horizontal start: |dE| / E_scale < 1e-7.

    E_scale is the potential energy swing m g l of the arm (~80 J); RK4 with
    1.25 ms substeps conserves energy to ~1e-8 J over 100 steps here, so the
    tolerance leaves room yet catches any dynamics error (a wrong sign or
    factor changes E by joules within a step).
    """
    x = np.array([0.0, 0.0, 0.3, 0.0])
    energy = lambda s: float(sym["energy"](s[[0, 2]], s[[1, 3]]))
    e0 = energy(x)
    scale = (arm.params.m1 + arm.params.m2) * arm.params.g * (arm.params.l1 + arm.params.l2)
    drift = 0.0
    for _ in range(100):
        x = arm.step(x, np.zeros(2))
        drift = max(drift, abs(energy(x) - e0))
    assert np.max(np.abs(x[[1, 3]])) > 1.0  # it really swung
    assert drift / scale < 1e-7


def test_linearize_out_writes_in_place_and_matches(arm):
    x = np.array([0.3, 0.1, 0.2, -0.1])
    u = np.array([1.0, 2.0])
    A_out, B_out = np.empty((4, 4)), np.empty((4, 2))
    A, B = arm.linearize(x, u, out=(A_out, B_out))
    assert A is A_out and B is B_out
    A2, B2 = arm.linearize(x, u)
    np.testing.assert_array_equal(A, A2)
    np.testing.assert_array_equal(B, B2)
    # Returned arrays are the caller's, not views of the internal buffers.
    arm.linearize(x + 0.5, u)
    np.testing.assert_array_equal(A, A2)
