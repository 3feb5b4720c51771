"""A cut soft-policy solve does not depend on an unrelated earlier cycle (issue 19).

The soft policy's slack QP runs only when no (alpha, beta) is feasible, so
its warm start used to be whatever soft solve came last: an extreme cycle
long ago moved the command of later cycles that the deadline cut. Each soft
solve now starts cold (Python: `SimplexQP.cold_start`; C: the instance's
initial state). The oracle is a twin that never saw the extreme cycles and
whose tail and warm-started gain the other controller is handed before every cycle
(benchmarks/soft_history.py measures the same over 3000 cycles).
"""

from __future__ import annotations

import numpy as np
import pytest

from robotmpc.control import LMT, ControllerConfig

U_MAX = np.array([90.0, 15.0])
EXTREME_X = np.array([3 * np.pi, 50.0, -3 * np.pi, -50.0])  # inside the contract, at its edge
EXTREME_DX = np.array([0.5, 40.0, -0.5, -40.0])


def _cycle(rng, N):
    x = np.array([rng.uniform(-np.pi, np.pi), rng.normal(), rng.uniform(-2.5, 2.5), rng.normal()])
    u = rng.uniform(-0.9, 0.9, 2) * U_MAX
    dx = rng.normal(scale=[0.1, 2.0, 0.1, 2.0])
    U = np.clip(rng.uniform(-1, 1, 2) * U_MAX + rng.normal(scale=3.0, size=(N, 2)), -0.99 * U_MAX, 0.99 * U_MAX)
    return dx, U, x, u


def _tail(ctrl, backend):
    return ctrl._cycle.tail if backend == "c" else ctrl._tail


def _set_tail(ctrl, backend, tail):
    if backend == "c":
        ctrl._cycle.tail = tail
    else:
        ctrl._tail = None if tail is None else tail.copy()


def _hand_over(twin, touched, backend):
    """The twin's plan and its gain's warm start (the last P), handed to the other controller."""
    _set_tail(touched, backend, _tail(twin, backend))
    if backend == "c":
        touched._cycle.warm_p = twin._cycle.warm_p
    else:
        touched._P_warm = None if twin._P_warm is None else twin._P_warm.copy()


@pytest.mark.parametrize("backend", ["python", "c"])
def test_an_extreme_cycle_does_not_move_later_cut_soft_solves(arm, la, backend):
    cfg = ControllerConfig(policy="soft", deadline_us=400.0)
    N = cfg.horizon
    twin, touched = (LMT(cfg, arm=arm, linalg=la, backend=backend) for _ in range(2))
    rng = np.random.default_rng(0)
    cut_soft = 0
    for k in range(300):
        dx, U, x, u = _cycle(rng, N)
        if k % 10 == 0:
            e = touched.compute(EXTREME_DX, np.tile(0.99 * U_MAX, (N, 1)), x=EXTREME_X, u_prev=u)
            assert "soft: " in e.solver_status  # the extreme cycle did run the soft QP
        _hand_over(twin, touched, backend)
        a = twin.compute(dx, U, x=x, u_prev=u)
        b = touched.compute(dx, U, x=x, u_prev=u)
        cut_soft += a.status.value == "deadline-fallback" and "soft: " in a.solver_status
        assert b.status is a.status, k
        # not bit for bit: OSQP refactorises after other data and rounds apart (~1e-14; 3.5e-9 once in 3000 cycles)
        np.testing.assert_allclose(b.du, a.du, rtol=0, atol=1e-7, err_msg=f"cycle {k}")
    assert cut_soft >= 50  # the case in question: soft solves the deadline cut
