"""The rollout policy in the C cycle, against the Python pipeline.

Both backends rank the same candidates on the same horizon rows, so they
must take the same branch (status, the solver-status text that names the
ranking's outcome) and give the same command. The cases are seeded cycles on
a given model and closed-loop runs of the paper's plan under torque
disturbances that make LM and LMT infeasible. The Python pipeline's own
oracle is tests/test_rollout_policy.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from rollout_cases import A0, B0, U_MAX, kicked_window  # the model and the cases (shared with test_rollout_policy.py)

from robotmpc.control import LM, LMT, ControllerConfig, ControlStatus
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.sim.disturbance import Disturbance
from robotmpc.sim.simulation import simulate

SCOPES = ["infeasible", "constrained"]


def _pair(arm, la, cfg, cls):
    return cls(cfg, arm=arm, linalg=la, backend="python"), cls(cfg, arm=arm, linalg=la, backend="c")


def _same(a, b):
    assert b.status is a.status, (a.status, b.status)
    assert b.solver_status == a.solver_status
    np.testing.assert_allclose(b.du, a.du, rtol=0, atol=1e-7)
    np.testing.assert_allclose([b.alpha, b.beta], [a.alpha, a.beta], rtol=0, atol=1e-9)


@pytest.mark.parametrize("scope", SCOPES)
@pytest.mark.parametrize("cls", [LM, LMT], ids=["lm", "lmt"])
def test_both_backends_rank_alike_on_seeded_cycles(arm, la, cls, scope):
    cfg = ControllerConfig(policy="rollout", rollout_scope=scope)
    py, c = _pair(arm, la, cfg, cls)
    assert c.backend == "c"
    rng = np.random.default_rng(4242)
    seen = set()
    for case in range(150):
        if case % 3 == 0:  # runs of three cycles: the later ones have a tail
            py.reset()
            c.reset()
        dx, U = kicked_window(rng, hard=case % 2 == 0)
        a, b = py.compute(dx, U, model=(A0, B0)), c.compute(dx, U, model=(A0, B0))
        _same(a, b)
        seen.add(a.status)
    wanted = {ControlStatus.OPTIMAL_UNCONSTRAINED}
    wanted |= {ControlStatus.ROLLOUT_RANKED} if scope == "constrained" else {ControlStatus.INFEASIBLE_RECOVERED}
    assert wanted <= seen, seen


@pytest.mark.parametrize("deadline_us", [150.0, 200.0])
@pytest.mark.parametrize("scope", SCOPES)
def test_the_deadline_cuts_the_ranking_alike(arm, la, scope, deadline_us):
    """A short budget ranks the first candidates it pays for, or none (the
    saturate vertex kept), after what the QP solves spent, on both backends."""
    cfg = ControllerConfig(policy="rollout", rollout_scope=scope, deadline_us=deadline_us)
    py, c = _pair(arm, la, cfg, LMT)
    rng = np.random.default_rng(99)
    notes = set()
    for case in range(90):
        if case % 3 == 0:
            py.reset()
            c.reset()
        dx, U = kicked_window(rng, hard=True)
        a, b = py.compute(dx, U, model=(A0, B0)), c.compute(dx, U, model=(A0, B0))
        _same(a, b)
        if "; rollout" in a.solver_status:
            notes.add(a.solver_status.split("; rollout")[1])
            assert a.status is ControlStatus.DEADLINE_FALLBACK
    assert any(" of 66 paid" in n for n in notes), notes


@pytest.mark.parametrize("scope", SCOPES)
@pytest.mark.parametrize("name", ["lm", "lmt"])
def test_closed_loop_runs_agree_cycle_by_cycle(arm, la, name, scope):
    """The paper's plan under a torque push of 1.2 times the limits, where
    LM and LMT are infeasible for most of the window: the C controller is
    handed each cycle of the Python run (its state, window and model point),
    in order, and must answer as the Python one did. (Two closed loops drift
    apart by the QP's own rounding, ~1e-10 a cycle, whatever the policy.)"""
    cfg = (ControllerConfig(policy="rollout", rollout_scope=scope), name)
    calls = []
    cls = LM if name == "lm" else LMT
    py = cls(cfg[0], arm=arm, linalg=la, backend="python")
    compute = py.compute

    def recorded(*args, **kwargs):
        res = compute(*args, **kwargs)
        calls.append((args, kwargs, res))
        return res

    py.compute = recorded
    sc = next(s for s in paper_scenarios() if s.name == "lmt-late")
    dist = Disturbance("torque", 3.2, 3.4, 1.2 * U_MAX)
    run = simulate(arm, py, sc.trajectory, dist, sc.duration, sc.stability)
    c = cls(cfg[0], arm=arm, linalg=la, backend="c")
    assert c.backend == "c"
    for args, kwargs, a in calls:
        _same(a, c.compute(*args, **kwargs))
    ranked = ControlStatus.ROLLOUT_RANKED if scope == "constrained" else ControlStatus.INFEASIBLE_RECOVERED
    assert sum(r.status is ranked for _, _, r in calls) >= 10
    assert len(calls) == len(run.trace.status)
