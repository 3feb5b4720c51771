"""The C cycle's own checks an audit found no test aimed at (issue 33), part two:
the plan's steps, the cold Riccati residual and the deadline's minimum cap.
The settings, the input bounds, the first bad element and set_tail /
set_warm_p: tests/test_cycle_c_checks.py, whose helpers these share.

4. ``test_a_plan_of_no_steps_or_past_the_mpc_horizon_is_refused``: ``<prefix>_plan``
   returns -1 for steps < 1 (LQ, LM, LMT, MPC; before and after a cycle) and
   for the MPC peer's steps > N after a solved QP (N itself is its plan).
5. ``test_a_riccati_tolerance_below_reach_fails_the_cold_lq_solve``:
   riccati_tol = 1e-300 (the config accepts it): the first cycle's cold
   Riccati solve misses it, the C says "did not converge" as the Python
   backend does, for LQ, LM and LMT.
6. ``test_a_deadline_too_short_for_the_full_instance_starts_no_solve``:
   deadline_us = 150: a budget of 150000 - 100000 = 50000 ns pays the full
   instance (LMT, N = 50: 103 rows, 100 + 20 * 103 = 2160 ns an iteration)
   23 < 25 iterations, so it starts no solve (deadline-fallback, 0
   iterations), while the compact one (15 rows, 400 ns: 125) solves; both
   backends alike.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from test_controllers_qp import random_instance
from test_cycle_c_checks import OPT_C, D, N, _code, seeded_instances

from robotmpc.control import LM, LMT, LQ, ControllerConfig
from robotmpc.control.cycle_c import CCycle
from robotmpc.control.cycle_result import CycleError


@pytest.fixture(scope="module")
def instances(arm):
    return seeded_instances(arm)


# ------------------------------------------------------- 4. the plan
def test_a_plan_of_no_steps_or_past_the_mpc_horizon_is_refused(arm, instances):
    refused = re.escape("the C cycle has no plan of ")
    for controller in ("lq", "lm", "lmt", "mpc"):
        ctx = CCycle(arm.params, controller, ControllerConfig())
        for cycled in (False, True):
            with pytest.raises(ValueError, match=refused + "0 steps"):
                ctx.prediction(0)
            for steps in (0, -1, -50):
                assert ctx._plan(ctx._ctx, steps, None, None, None, None) == -1
            if not cycled or controller != "mpc":  # none before a cycle, one after (MPC: if it solved a QP)
                assert (ctx.prediction(1) is not None) is cycled
            (A, B), _, dx, _, U, _ = instances[0]
            ctx.cycle_model(dx, A, B, U)
    mpc = CCycle(arm.params, "mpc", ControllerConfig())
    solved = 0
    for (A1, B1), (A2, B2), dx1, dx2, U1, U2 in instances:
        for A, B, dx, U in ((A1, B1, dx1, U1), (A2, B2, dx2, U2)):
            if mpc.cycle_model(dx, A, B, U).status is not OPT_C:
                continue
            solved += 1
            plan = mpc.prediction(N)
            assert plan is not None and plan.du.shape == (N, 2)
            for steps in (N + 1, N + 2, 10 * N):
                with pytest.raises(ValueError, match=refused + f"{steps} steps"):
                    mpc.prediction(steps)
            with pytest.raises(ValueError, match=refused + "0 steps"):
                mpc.prediction(0)
    assert solved >= 2


# ------------------------------------------ 5. the cold Riccati residual
@pytest.mark.parametrize("cls", [LQ, LM, LMT])
def test_a_riccati_tolerance_below_reach_fails_the_cold_lq_solve(arm, instances, cls):
    cfg = ControllerConfig(riccati_tol=1e-300)
    ok = ControllerConfig()
    for (A, B), _, dx, _, U, _ in instances[:4]:
        for backend in ("python", "c"):
            ctrl = cls(cfg, arm=arm, backend=backend)  # the Python pipeline's linear algebra with cfg's tol
            assert ctrl.backend == backend
            with pytest.raises(Exception, match="the Riccati solver did not converge") as info:
                ctrl.compute(dx, U, model=(A, B))
            if backend == "python":
                expected = (type(info.value), str(info.value))
            else:
                assert (type(info.value), str(info.value)) == expected
        # the C's own code for it, from the context itself; no gain kept, no warm start
        ctx = CCycle(arm.params, cls.name, cfg)
        with pytest.raises(CycleError) as info:
            ctx.cycle_model(dx, A, B, U)
        assert info.value.error == _code("RMPC_ERR_RICCATI_NOT_CONVERGED")
        assert ctx.gains() is None and ctx.warm_p is None
        # the default tolerance: the same cycle solves
        cls(ok, arm=arm, backend="c").compute(dx, U, model=(A, B))


# ------------------------------------------- 6. the deadline's minimum cap
def test_a_deadline_too_short_for_the_full_instance_starts_no_solve(arm, la):
    budget = int(150.0 * 1e3) - 100_000
    assert budget // (100 + 20 * 103) == 23 < 25 <= budget // (100 + 20 * 15)  # full: no solve; compact: 125
    cfg = ControllerConfig(deadline_us=150.0)
    py = LMT(cfg, arm=arm, linalg=la, backend="python")
    c = LMT(cfg, arm=arm, linalg=la, backend="c")
    assert c.backend == "c"
    rng = np.random.default_rng(3306)
    full = compact = 0
    for _ in range(80):
        (A1, B1), (A2, B2), dx1, dx2, U1, U2 = random_instance(rng, arm, cfg)
        py.reset()
        c.reset()
        for A, B, dx, U in ((A1, B1, 2.0 * dx1, U1), (A2, B2, 2.0 * dx2, U2)):
            a = py.compute(dx, U, model=(A, B))
            b = c.compute(dx, U, model=(A, B))
            assert b.status is a.status and b.qp_iterations == a.qp_iterations
            inst = int(c._cycle.last.qp_instance)
            if inst == 2:
                full += 1
                assert b.status is D and b.qp_iterations == 0
            elif inst == 1:
                compact += b.qp_iterations > 0
                assert b.status is not D or b.qp_iterations > 0
    assert full >= 10 and compact >= 10, (full, compact)
