"""The warm gain's stability certificate (robotmpc.model.linalg_algorithms.certificate,
as compiled into the linear-algebra library and the C cycle), against numpy.

The certificate says X > 0 and X - F'XF > 0 (F = A - BK) by the signs of their
LDL' pivots: a symmetric matrix is positive definite exactly when *every* pivot
is positive. An audit found the elimination stopped about halfway (3 distinct
pivots of 4, 7 of 12, 8 of 14), so an X indefinite only in its trailing pivots
passed, and LQ applied gains whose closed loop had spectral radius up to 1.96.
Here each pivot position in turn is made the only negative one (numpy's
eigenvalues say the matrix is indefinite), at the three bundled robots' sizes,
and the controllers' applied gain after a warm start from an unrelated model
is checked with numpy's eigenvalues and scipy's DARE.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from robotmpc.control import LQ, ControllerConfig
from robotmpc.control.linalg import CycleLinearAlgebra
from robotmpc.model.contract import ANGLE_BOUND, RATE_BOUND
from robotmpc.model.linalg_algorithms import LYAPUNOV_MARGIN

# (states, inputs) of the paper arm (direct Stein, SX), the UR5 and the Panda (MX).
SIZES = [(4, 2), (12, 6), (14, 7)]
# A warm gain's accuracy against scipy's DARE. The Newton steps stop once the gain
# moves less than GAIN_TOL = 1e-5, so the gain handed back is within about a
# constant times GAIN_TOL^2: 1.7e-10 on the paper's runs (tests/test_warm_gains.py),
# up to 4.4e-9 after warm starts from models anywhere in the contract (7-8 steps).
GAIN_REL = 1e-8


@pytest.fixture(scope="module", params=SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def sized_la(request, la):
    nx, nu = request.param
    return la if (nx, nu) == (4, 2) else CycleLinearAlgebra(nx=nx, nu=nu)


def _certificate(la, A, B, K, X) -> np.ndarray:
    """The compiled certificate's two relative pivots."""
    cert = la._certificate
    for i, v in enumerate((A, B, K, X)):
        cert.ins[i][...] = v
    cert.call()
    return cert.outs[0].ravel().copy()


def _with_pivots(rng, d: np.ndarray) -> np.ndarray:
    """A symmetric matrix whose LDL' pivots (no pivoting) are exactly ``d``."""
    n = d.size
    L = np.tril(rng.uniform(-0.5, 0.5, (n, n)), -1) + np.eye(n)
    return L @ np.diag(d) @ L.T


def test_a_matrix_negative_in_any_one_pivot_is_refused_as_x(sized_la):
    """X indefinite through one pivot, any one of the n (numpy: a negative
    eigenvalue): the first certificate entry is not above the margin. With
    F = 0 (A = 0, K = 0) the second entry reads X too. All pivots positive:
    both entries are."""
    nx, nu = sized_la.nx, sized_la.nu
    rng = np.random.default_rng(7)
    A, B, K = np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((nu, nx))
    for j in range(nx):
        d = rng.uniform(0.5, 2.0, nx)
        d[j] = -rng.uniform(0.01, 1.0)
        X = _with_pivots(rng, d)
        assert np.linalg.eigvalsh(X).min() < 0
        pivots = _certificate(sized_la, A, B, K, X)
        assert pivots[0] <= LYAPUNOV_MARGIN and pivots[1] <= LYAPUNOV_MARGIN, (j, pivots)
    X = _with_pivots(rng, rng.uniform(0.5, 2.0, nx))
    assert np.linalg.eigvalsh(X).min() > 0
    assert (_certificate(sized_la, A, B, K, X) > LYAPUNOV_MARGIN).all()


def test_a_lyapunov_decrease_failing_in_any_one_pivot_is_refused(sized_la):
    """X = I and a closed loop F (symmetric, A = F, B = 0) with X - F'XF = W,
    W's only negative pivot at each position in turn: F has an eigenvalue
    outside the unit circle (numpy), X > 0 passes and the decrease fails."""
    nx, nu = sized_la.nx, sized_la.nu
    rng = np.random.default_rng(8)
    B, K, X = np.zeros((nx, nu)), np.zeros((nu, nx)), np.eye(nx)
    for j in range(nx):
        d = rng.uniform(0.2, 1.0, nx)
        d[j] = -rng.uniform(0.05, 0.5)
        W = _with_pivots(rng, d)
        W *= 0.9 / np.abs(np.linalg.eigvalsh(W)).max()  # I - W > 0, so F = sqrt(I - W) is real
        F = np.real(sla.sqrtm(np.eye(nx) - W))
        F = 0.5 * (F + F.T)
        assert np.abs(np.linalg.eigvals(F)).max() > 1
        pivots = _certificate(sized_la, F, B, K, X)
        assert pivots[0] > LYAPUNOV_MARGIN and pivots[1] <= LYAPUNOV_MARGIN, (j, pivots)


def _random_point(rng):
    """A state anywhere in the input contract (|q| <= 3 pi, |dq| <= 50) and a
    torque inside the paper's limits: far-apart pairs are what the warm start
    must survive (inside the working range the unchecked Newton steps happen
    to find the stabilising gain)."""
    q, dq = rng.uniform(-ANGLE_BOUND, ANGLE_BOUND, 2), rng.uniform(-RATE_BOUND, RATE_BOUND, 2)
    return np.array([q[0], dq[0], q[1], dq[1]]), np.array([rng.uniform(-90, 90), rng.uniform(-15, 15)])


@pytest.mark.parametrize("backend", ["c", "python"])
def test_after_a_warm_start_from_any_other_model_lq_applies_the_stabilising_gain(arm, la, backend):
    """The audit's reproducer: 300 seeded pairs of in-contract cycles of the
    paper arm, the second warm-started from the first's cost-to-go. Before the
    fix LQ applied, on 13 of them (both backends), a gain whose closed
    loop has spectral radius up to 1.88. Every applied gain is the DARE's
    stabilising gain (scipy) and its closed loop is Schur stable (numpy)."""
    cfg = ControllerConfig()
    rng = np.random.default_rng(1)
    ctl = LQ(cfg, arm=arm, linalg=la, backend=backend)
    paths = []
    for _ in range(300):
        (x0, u0), (x1, u1) = _random_point(rng), _random_point(rng)
        ctl.reset()
        ctl.compute(np.zeros(4), x=x0, u_prev=u0)
        dx = rng.uniform(-0.1, 0.1, 4)
        r = ctl.compute(dx, x=x1, u_prev=u1)
        paths.append(r.gains_path)
        A, B = arm.linearize(x1, u1)
        K = ctl.gains().K_lq
        assert np.abs(np.linalg.eigvals(A - B @ K)).max() < 1
        P = sla.solve_discrete_are(A, B, cfg.Q, cfg.R)
        K_ref = np.linalg.solve(cfg.R + B.T @ P @ B, B.T @ P @ A)
        assert np.abs(K - K_ref).max() <= GAIN_REL * np.abs(K_ref).max()
        np.testing.assert_allclose(r.du, -K @ dx, rtol=1e-12, atol=1e-12)
    assert "warm" in paths and "cold" in paths  # both paths were taken
