"""The generated C cycle of LM and LMT against the Python pipeline (issue 10).

The Python pipeline (robotmpc/control/interpolation.py) is the reference
and runs on its own OSQP (the Python interface); the C cycle
(robotmpc/native/csrc/cycle.c) runs OSQP's embedded C compiled into the library.
Checked here: the six paper runs cycle by cycle, and other layouts (state
bounds and the soft policy, OSQP capped at one iteration: built for this
module in the background, and borrowed by tests/test_cycle_c_branches.py and
tests/test_cycle_c_contexts.py), with their recovery ties. Injected failures,
the Riccati edge cases, the fallback to Python, contexts sharing a library
and `reset`: tests/test_cycle_c_library.py. The exact 2-variable QP oracle
runs on the C backend in tests/test_controllers_qp.py (its `records` fixture
takes both).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import background_job, in_background, random_arm_point

from robotmpc import ArmParams
from robotmpc.control import LM, LMT, LQ, ControllerConfig, ControlStatus, OSQPSettings
from robotmpc.control.cycle_c import CCycle
from robotmpc.control.interpolation import CONTROLLERS
from robotmpc.control.mpc import MPC
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.native.cycle_codegen import build_cycle
from robotmpc.sim.simulation import simulate

OPT = (ControlStatus.OPTIMAL_UNCONSTRAINED, ControlStatus.OPTIMAL_CONSTRAINED)


def _run(arm, la, sc, backend, config=None, directory=None, controller=None):
    cls = MPC if controller == "mpc" else CONTROLLERS[controller or sc.controller]
    ctrl = cls(config or sc.controller_config, arm=arm, linalg=la, backend=backend, directory=directory)
    return simulate(arm, ctrl, sc.trajectory, sc.disturbance, sc.duration, sc.stability), ctrl


def _assert_same_run(a, b, du_tol=1e-7):
    assert a.trace.status == b.trace.status
    np.testing.assert_allclose(b.trace.u_command, a.trace.u_command, rtol=0, atol=du_tol)
    np.testing.assert_allclose(b.trace.alpha, a.trace.alpha, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.trace.beta, a.trace.beta, rtol=0, atol=1e-6)
    assert b.summary.J == pytest.approx(a.summary.J, rel=1e-8)
    assert b.summary.verdict == a.summary.verdict


@pytest.mark.parametrize("name", [s.name for s in paper_scenarios()])
def test_paper_runs_agree_cycle_by_cycle(arm, la, name):
    """Issue 10's bounds: every cycle's status, du within 1e-7 N m, alpha and
    beta within 1e-6, J to 1e-8 relative; and the QP really ran in C."""
    sc = next(s for s in paper_scenarios() if s.name == name)
    py, _ = _run(arm, la, sc, "python")
    c, ctrl = _run(arm, la, sc, "c")
    _assert_same_run(py, c)
    assert ctrl.backend == "c"
    if sc.controller != "lq":
        assert ControlStatus.OPTIMAL_CONSTRAINED in c.trace.status  # not a run the LQ plan alone decides


@pytest.mark.parametrize("name", ["lmt-late", "lmt-early"])
def test_the_mpc_peer_in_c_gives_the_python_peers_runs(arm, la, name):
    """The full-MPC peer's sparse QP on OSQP's embedded C (no polish, warm
    starts) against OSQP's Python interface: the same bounds."""
    sc = next(s for s in paper_scenarios() if s.name == name)
    py, _ = _run(arm, la, sc, "python", controller="mpc")
    c, ctrl = _run(arm, la, sc, "c", controller="mpc")
    assert set(py.trace.status) == {ControlStatus.OPTIMAL_CONSTRAINED.value}
    _assert_same_run(py, c)
    assert ctrl.backend == "c" and ctrl._cycle.controller == "mpc"


# The two layouts built for this module (~25 s each): in the background from
# the session's start (tests/conftest.py, `in_background`), each in its own directory.
def bounded_soft_config() -> ControllerConfig:
    return ControllerConfig(
        horizon=12, policy="soft", x_min=[-np.inf, -2.0, -np.inf, -2.5], x_max=[np.inf, 2.0, np.inf, 2.5]
    )


def one_iteration_config() -> ControllerConfig:
    return ControllerConfig(osqp=OSQPSettings(max_iter=1))


def build_bounded_soft(directory):
    build_cycle(ArmParams(), bounded_soft_config(), directory=directory)


def build_one_iteration(directory):
    build_cycle(ArmParams(), one_iteration_config(), directory=directory)


in_background("bounded_soft", __name__, "build_bounded_soft")
in_background("one_iteration", __name__, "build_one_iteration")


@pytest.fixture(scope="module")
def bounded_soft(request, arm):
    """A second layout, built for this module: horizon 12, state bounds, soft policy."""
    assert arm.params == ArmParams()  # the layout is built for the paper arm
    return bounded_soft_config(), background_job(request, "bounded_soft")


def test_state_bounds_and_soft_policy_agree_on_random_cycles(arm, la, bounded_soft):
    """The rows of x_1..x_12 (two prediction blocks), the slack QP and its
    "pure candidate kept" branch, on seeded random two-cycle instances."""
    cfg, d = bounded_soft
    rng = np.random.default_rng(7)
    seen = set()
    for cls in (LM, LMT):
        py, c = cls(cfg, arm=arm, linalg=la, backend="python"), cls(cfg, arm=arm, linalg=la, backend="c", directory=d)
        for _ in range(150):
            py.reset()
            c.reset()
            x, u = random_arm_point(rng)
            for _ in range(2):
                dx = rng.normal(scale=[0.3, 2.0, 0.3, 2.0])
                U = np.clip(
                    rng.uniform(-1, 1, 2) * cfg.u_max + rng.normal(scale=3.0, size=(12, 2)),
                    -0.98 * cfg.u_max,
                    0.98 * cfg.u_max,
                )
                X = x + rng.normal(scale=0.2, size=(12, 4))
                a = py.compute(dx, U, x=x, u_prev=u, x_nominal=X)
                b = c.compute(dx, U, x=x, u_prev=u, x_nominal=X)
                seen.add(a.status)
                assert b.status is a.status, (a.solver_status, b.solver_status)
                assert b.solver_status == a.solver_status
                # A soft solve the deadline cut (it starts cold, issue 19) stops
                # mid-way in ADMM, where the two OSQP builds' 1e-12 differences
                # in the data grow (one seeded cycle here: theta 6e-8 apart, du
                # 5.4e-6 N m, its violation 3.6e-7): status and split stay exact.
                cut = a.status is ControlStatus.DEADLINE_FALLBACK
                np.testing.assert_allclose(b.du, a.du, rtol=0, atol=1e-4 if cut else 1e-7)
                assert (b.alpha, b.beta) == pytest.approx((a.alpha, a.beta), abs=1e-6)
                assert b.max_violation == pytest.approx(a.max_violation, abs=1e-4 if cut else 1e-7)
        assert c.backend == "c"
    assert {
        ControlStatus.OPTIMAL_UNCONSTRAINED,
        ControlStatus.OPTIMAL_CONSTRAINED,
        ControlStatus.INFEASIBLE_RECOVERED,
    } <= seen


def test_a_state_bounded_library_has_no_mpc_peer(arm, bounded_soft):
    cfg, d = bounded_soft
    with pytest.raises(ValueError, match="the MPC peer has no state bounds"):
        CCycle(arm.params, "mpc", cfg, d)


def test_lq_with_state_bounds_checks_an_x_nominal_it_is_given_and_needs_none(arm, la, bounded_soft):
    """LQ reads no window, but the C checks every array it is handed, whole."""
    cfg, d = bounded_soft
    for backend in ("python", "c"):
        ctrl = LQ(cfg, arm=arm, linalg=la, backend=backend, directory=d)
        assert ctrl.backend == backend
        x, u = np.array([0.3, 0.1, -0.2, 0.0]), np.array([20.0, 3.0])
        assert ctrl.compute(np.full(4, 0.1), None, x=x, u_prev=u).u is None
        X = np.zeros((12, 4))
        X[11, 3] = 60.0
        with pytest.raises(ValueError, match=r"^x_nominal is outside its bound"):
            ctrl.compute(np.full(4, 0.1), np.zeros((12, 2)), x=x, u_prev=u, x_nominal=X)


def test_state_bounds_need_the_nominal_states(arm, la, bounded_soft):
    cfg, d = bounded_soft
    c = LMT(cfg, arm=arm, linalg=la, backend="c", directory=d)
    twin = LMT(cfg, arm=arm, linalg=la, backend="c", directory=d)
    X, U = np.zeros((12, 4)), np.tile([80.0, 14.0], (12, 1))
    first = {"x": np.zeros(4), "u_prev": np.zeros(2), "x_nominal": X}
    for ctl in (c, twin):
        ctl.compute(np.full(4, 0.4), U, **first)
    # A NULL x_nominal the cycle reads: refused by name (RMPC_BAD_MISSING), nothing changed.
    with pytest.raises(ValueError, match=r"^x_nominal \(12, 4\) is needed when state bounds are configured"):
        c.compute(np.full(4, 0.1), np.zeros((12, 2)), x=np.zeros(4), u_prev=np.zeros(2))
    a, b = (ctl.compute(np.full(4, 0.3), U, **first) for ctl in (c, twin))
    assert a.status is b.status and c.backend == "c"
    np.testing.assert_array_equal(a.du, b.du)
    assert (a.alpha, a.beta, a.cost) == (b.alpha, b.beta, b.cost)
    X = np.zeros((12, 4))
    X[3, 2] = np.nan
    with pytest.raises(ValueError, match="^x_nominal contains NaN or inf"):
        c.compute(np.full(4, 0.1), np.zeros((12, 2)), x=np.zeros(4), u_prev=np.zeros(2), x_nominal=X)


@pytest.fixture(scope="module")
def one_iteration(request, arm):
    """OSQP capped at one iteration: every QP fails, recovery decides (a layout built for this module)."""
    assert arm.params == ArmParams()
    return one_iteration_config(), background_job(request, "one_iteration")


@pytest.mark.parametrize("name, controller", [("lmt-late", None), ("lm-early", None), ("lmt-late", "mpc")])
def test_an_osqp_capped_at_one_iteration_takes_the_same_recovery_path(arm, la, one_iteration, name, controller):
    cfg, d = one_iteration
    sc = next(s for s in paper_scenarios() if s.name == name)
    py, _ = _run(arm, la, sc, "python", cfg, controller=controller)
    c, _ = _run(arm, la, sc, "c", cfg, d, controller=controller)
    assert ControlStatus.SOLVER_FAILED_RECOVERED in py.trace.status
    _assert_same_run(py, c)


# A model whose LQ plan breaks u1's limit under a kick (see the tie tests below).
_TIE_A = np.eye(4) + np.array([[0, 0.01, 0, 0], [0.4, 0, 0, 0], [0, 0, 0, 0.01], [0, 0, 0.4, 0]])
_TIE_B = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])


@pytest.mark.parametrize("eps", [0.0, 1e-10, -1e-10])
def test_a_recovery_tie_between_mirrored_points_goes_to_the_tail_on_both_backends(arm, la, one_iteration, eps):
    """Issue 19: a plan of dx = 0 leaves a zero tail, so alpha and beta are
    one direction and the segments from the tail and from the ML vertex end
    at mirrored points of one cost (cycle 333 of lmt-late, where Intel and
    AMD rounded the tie apart). The rule both backends share: costs within
    TIE_REL are equal and the earlier candidate (the tail's segment) wins,
    so alpha is the weight and beta is 0. eps = -1e-10 leaves a tail of
    1e-10 that makes the ML mirror cheaper by ~1e-11 relative: a strict
    comparison takes it there on any CPU."""
    cfg, d = one_iteration
    U = np.tile([80.0, 13.0], (50, 1))
    kick = 1.47 * np.array([0.1, 1.0, 0.1, 0.5])
    for backend, directory in (("python", None), ("c", d)):
        ctrl = LMT(cfg, arm=arm, linalg=la, backend=backend, directory=directory)
        first = ctrl.compute(eps * np.array([1.0, 2.0, -1.0, 3.0]), U, model=(_TIE_A, _TIE_B))
        assert first.status is ControlStatus.OPTIMAL_UNCONSTRAINED
        r = ctrl.compute(kick, U, model=(_TIE_A, _TIE_B))
        assert r.status is ControlStatus.SOLVER_FAILED_RECOVERED, backend
        assert r.alpha == pytest.approx(0.32888235, abs=1e-6), backend
        assert r.beta == pytest.approx(0.0, abs=1e-6), backend
        assert r.max_violation <= cfg.osqp.constraint_tol


@pytest.mark.parametrize("eps", [0.0, 1e-12, -1e-12])
def test_a_saturate_tie_between_the_tail_and_ml_vertices_goes_to_the_tail_on_both_backends(arm, la, one_iteration, eps):
    """The saturate policy's least-violating vertex under the same zero (or
    1e-12) tail: violations within TIE_VIOL and costs within TIE_REL are
    ties, won by the earlier vertex, the tail. With eps = -1e-12 the ML
    vertex violates less by ~1e-11 and costs less by ~1e-13 relative: a
    strict comparison of either takes it."""
    cfg, d = one_iteration
    U = np.tile([80.0, 13.0], (50, 1))
    kick = 1.6 * np.array([0.1, 1.0, 0.1, 0.5])
    for backend, directory in (("python", None), ("c", d)):
        ctrl = LMT(cfg, arm=arm, linalg=la, backend=backend, directory=directory)
        ctrl.compute(eps * np.array([1.0, 2.0, -1.0, 3.0]), U, model=(_TIE_A, _TIE_B))
        r = ctrl.compute(kick, U, model=(_TIE_A, _TIE_B))
        assert r.status is ControlStatus.INFEASIBLE_RECOVERED, backend
        assert (r.alpha, r.beta) == (1.0, 0.0), backend
