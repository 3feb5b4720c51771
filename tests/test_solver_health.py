"""Solver health (issue 11): OSQP never sees data it would refuse, never prints
into the loop, no cycle inherits a broken instance, and reset is a fresh start.

Oracles: a fresh controller (or QP instance) fed the same inputs; the exact
2-variable QP solver of tests/oracles for the answers after a rejection.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_arm_point
from oracles.qp_exact import solve_qp_exact

from robotmpc.control import LM, LMT, ControllerConfig, OSQPSettings
from robotmpc.problem.qp import DATA_REJECTED, SimplexQP, Status

N = 50


def exact(H, f, G, lo, hi):
    """The exact solver on the simplex QP: rows both sides, th >= 0, sum <= 1."""
    n = H.shape[0]
    Gi = np.vstack([G, -G, -np.eye(n), np.ones((1, n))])
    return solve_qp_exact(H, f, Gi, np.r_[hi, -lo, np.zeros(n), 1.0])


def _data(rng, n, rows):
    H = rng.normal(size=(n, n))
    H = H @ H.T + 0.1 * np.eye(n)
    f = rng.normal(size=n)
    G = rng.normal(size=(rows, n))
    lo, hi = -1.0 - rng.uniform(size=rows), 1.0 + rng.uniform(size=rows)
    return H, f, G, lo, hi


@pytest.mark.parametrize("n", [1, 2])
@pytest.mark.parametrize("spoil", ["nan-G", "inf-f", "lo-above-hi", "nan-lo", "not-convex"])
def test_data_osqp_would_refuse_is_answered_without_calling_it(capfd, n, spoil):
    rng = np.random.default_rng(7 + n)
    qp, fresh = SimplexQP(n, 12, OSQPSettings()), SimplexQP(n, 12, OSQPSettings())
    H, f, G, lo, hi = _data(rng, n, 12)
    bad = [a.copy() for a in (H, f, G, lo, hi)]
    if spoil == "nan-G":
        bad[2][3, 0] = np.nan
    elif spoil == "inf-f":
        bad[1][0] = np.inf
    elif spoil == "lo-above-hi":
        bad[3][5] = bad[4][5] + 1.0
    elif spoil == "nan-lo":
        bad[3][0] = np.nan
    else:
        bad[0] = -np.eye(n)
    r = qp.solve(*bad)
    assert r.theta is None and r.status is DATA_REJECTED and r.iterations == 0 and qp.rejected == 1
    assert capfd.readouterr().out == ""  # OSQP had nothing to print
    # The instance is untouched: the next good problem is solved as by a fresh one.
    a, b = qp.solve(H, f, G, lo, hi), fresh.solve(H, f, G, lo, hi)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert a.iterations == b.iterations and a.status is Status.OSQP_SOLVED
    np.testing.assert_allclose(a.theta, exact(H, f, G, lo, hi).x, atol=1e-6)


def test_a_broken_solve_rebuilds_the_instance(monkeypatch):
    rng = np.random.default_rng(11)
    qp, fresh = SimplexQP(2, 12, OSQPSettings()), SimplexQP(2, 12, OSQPSettings())
    data = _data(rng, 2, 12)
    qp.solve(*data)
    real = qp.solver.solve

    def broken(raise_error=False):
        res = real(raise_error=raise_error)
        res.info.status_val = int(Status.OSQP_NON_CVX)
        return res

    monkeypatch.setattr(qp.solver, "solve", broken)
    r = qp.solve(*data)
    assert r.theta is None and r.status is Status.OSQP_NON_CVX and qp.rebuilds == 1
    nxt = _data(rng, 2, 12)
    a, b = qp.solve(*nxt), fresh.solve(*nxt)  # rebuilt: as fresh as a new instance
    np.testing.assert_array_equal(a.theta, b.theta)
    assert a.iterations == b.iterations


def _cycles(rng, arm, n):
    out = []
    for _ in range(n):
        x, u = random_arm_point(rng)
        A, B = arm.linearize(x, u)
        U = np.tile(u * rng.uniform(0.9, 1.2), (N, 1))
        dx = rng.normal(scale=[0.05, 0.8, 0.05, 0.8])
        out.append((dx, U, (A, B)))
    return out


@pytest.mark.parametrize("backend", ["python", "c"])
@pytest.mark.parametrize("policy", ["saturate", "soft"])
@pytest.mark.parametrize("cls", [LM, LMT])
def test_reset_is_a_fresh_controller_bit_for_bit(arm, la, backend, policy, cls):
    """A controller that has run 150 seeded cycles (QPs among them), then
    reset, gives what a fresh one gives on the next 150, bit for bit."""
    rng = np.random.default_rng(2024)
    cfg = ControllerConfig(policy=policy)
    used, fresh = cls(cfg, arm=arm, linalg=la, backend=backend), cls(cfg, arm=arm, linalg=la, backend=backend)
    assert used.backend == backend
    qps = 0
    for dx, U, model in _cycles(rng, arm, 150):
        qps += used.compute(dx, U, model=model).qp_iterations > 0
    assert qps >= 10
    used.reset()
    for dx, U, model in _cycles(rng, arm, 150):
        a, b = used.compute(dx, U, model=model), fresh.compute(dx, U, model=model)
        np.testing.assert_array_equal(a.du, b.du)
        assert (a.alpha, a.beta, a.status, a.qp_iterations, a.solver_status) == (
            b.alpha,
            b.beta,
            b.status,
            b.qp_iterations,
            b.solver_status,
        )


@pytest.mark.parametrize("backend", ["python", "c"])
def test_an_absurd_deviation_is_refused_and_poisons_nothing(arm, la, backend):
    """Issue 11's poisoned solver: dx = 1e200 once, then ordinary cycles of
    the soft policy. It is refused (the contract), and the ordinary cycles
    equal a twin's that never saw it."""
    rng = np.random.default_rng(5)
    cfg = ControllerConfig(policy="soft")
    hit, twin = LMT(cfg, arm=arm, linalg=la, backend=backend), LMT(cfg, arm=arm, linalg=la, backend=backend)
    cycles = _cycles(rng, arm, 60)
    for k, (dx, U, model) in enumerate(cycles):
        if k == 20:
            with pytest.raises(ValueError, match="^dx is outside its bound"):
                hit.compute(np.array([0.0, 1e200, 0.0, 0.0]), U, model=model)
        a, b = hit.compute(dx, U, model=model), twin.compute(dx, U, model=model)
        np.testing.assert_array_equal(a.du, b.du)
