"""The LQ gain carried between cycles: Newton steps from the last cycle's P
(robotmpc.model.linalg_symbolic, csrc/cycle.c ``riccati_warm``,
CycleLinearAlgebra.riccati_warm), against scipy's DARE on every cycle of the
paper's runs and a Panda run, the cold path where the warm start must not be
used, and the state a reset clears."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from robotmpc import robots
from robotmpc.control import LMT, LQ, ControllerConfig, ControlStatus
from robotmpc.control.linalg import CycleLinearAlgebra
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.runs import make_controller
from robotmpc.experiments.scenarios import load_scenario, paper_scenarios
from robotmpc.model.contract import InputError
from robotmpc.sim.plants import make_plant
from robotmpc.sim.simulation import simulate

# The gain handed back is within about GAIN_TOL^2 of the DARE's (measured at
# most 1.7e-10 relative on the paper runs); this is the documented bound.
GAIN_REL = 1e-9
A_OK = np.eye(4) + np.array([[0, 0.01, 0, 0], [0.4, 0, 0, 0], [0, 0, 0, 0.01], [0, 0, 0.4, 0]])
B_OK = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])


class Recording:
    """A controller that records each cycle's linearisation point and result."""

    def __init__(self, controller):
        self.inner, self.calls = controller, []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def compute(self, dx, u_nominal=None, **kw):
        r = self.inner.compute(dx, u_nominal, **kw)
        self.calls.append((np.array(dx, dtype=float), kw["x"].copy(), kw["u_prev"].copy(), r))
        return r


def dare(A, B, Q, R):
    P = sla.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A), P


def _recorded_run(sc, arm, la):
    rec = Recording(make_controller(sc.controller, sc, arm, la))
    plant = make_plant(sc.plant, sc.arm, arm=arm, urdf=sc.urdf)
    res = simulate(arm, rec, sc.trajectory, sc.disturbance, sc.duration, sc.stability, plant, sc.supervisor)
    return rec, res


def _check_run_against_scipy(sc, arm, la):
    """Each cycle's gain, replayed on the recorded points with the Python
    pipeline's warm loop, within GAIN_REL of scipy's; the C cycle took the
    same path in the same steps, and its unconstrained commands are that
    gain's."""
    rec, _ = _recorded_run(sc, arm, la)
    cfg = sc.controller_config
    P, worst, paths, refused = None, 0.0, [], []
    for k, (dx, x, u_prev, r) in enumerate(rec.calls):
        A, B = arm.linearize(x, u_prev)
        warm = la.riccati_warm(A, B, cfg.Q, cfg.R, P) if P is not None else None
        if warm is None and P is not None:
            # refused: the spectral radius of the warm start's first gain (numpy)
            K0 = np.linalg.solve(cfg.R + B.T @ P @ B, B.T @ P @ A)
            refused.append(np.abs(np.linalg.eigvals(A - B @ K0)).max())
        if warm is None:
            K, P = la.riccati(A, B, cfg.Q, cfg.R)
            path, steps = "cold", 0
        else:
            K, P, steps = warm
            path = "warm"
        assert (r.gains_path, r.newton_steps) == (path, steps), k
        paths.append(path)
        K_ref, P_ref = dare(A, B, cfg.Q, cfg.R)
        worst = max(worst, np.abs(K - K_ref).max() / np.abs(K_ref).max())
        np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-10 * np.abs(P_ref).max())
        if r.status is ControlStatus.OPTIMAL_UNCONSTRAINED:
            np.testing.assert_allclose(r.du, -K @ dx, rtol=0, atol=1e-9 * (1 + np.abs(K @ dx).max()))
    assert worst <= GAIN_REL, worst
    return paths, refused


@pytest.mark.parametrize("name", [s.name for s in paper_scenarios()])
def test_warm_gains_along_every_paper_run_are_scipys_dare_gain(arm, la, name):
    sc = next(s for s in paper_scenarios() if s.name == name)
    paths, _ = _check_run_against_scipy(sc, arm, la)
    # The first cycle is cold; the model moves little in 10 ms, so every later one is warm.
    assert paths[0] == "cold" and set(paths[1:]) == {"warm"}, paths.count("cold")


def test_warm_gains_along_a_panda_run_are_scipys_dare_gain():
    """Fourteen states: the Stein equations by doubling, in C and Python,
    which converge only for a stabilising gain. During the late kick the
    previous P's gain does not stabilise the new model on some cycles (48 of
    600 measured): exactly those are cold."""
    panda = robots.load("panda")
    sc = load_scenario(PAPER_SCENARIO_DIR / "panda-lq-late.toml")
    la14 = CycleLinearAlgebra(nx=panda.nx, nu=panda.nu)
    assert not la14.direct_stein
    paths, refused = _check_run_against_scipy(sc, panda, la14)
    assert paths[0] == "cold" and paths.count("warm") >= 0.85 * len(paths)
    assert len(refused) == paths.count("cold") - 1 and min(refused) > 1.0


def _uncertified_loop(A, B, Q, R, P, tol, steps=8):
    """The warm loop without its certificate, on scipy's Stein solver: the oracle."""

    def gain(X):
        return np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)

    K = gain(P)
    for _ in range(steps):
        X = sla.solve_discrete_lyapunov((A - B @ K).T, Q + K.T @ R @ K)
        K_next = gain(X)
        if np.abs(K_next - K).max() <= tol * np.abs(K_next).max():
            return K_next
        K = K_next
    return None


def _non_stabilising_start(Q, R):
    """A seeded P_prev from which the Newton steps, unchecked, settle on a
    DARE solution whose gain does not stabilise (A_OK, B_OK): scipy says so."""
    from robotmpc.model.linalg_algorithms import GAIN_TOL

    rng = np.random.default_rng(0)
    for _ in range(5000):
        M = rng.standard_normal((4, 4))
        P = (M + M.T) * 10 ** rng.uniform(-2, 4)
        K = _uncertified_loop(A_OK, B_OK, Q, R, P, GAIN_TOL)
        if K is not None and np.abs(np.linalg.eigvals(A_OK - B_OK @ K)).max() > 1.05:
            return P
    raise AssertionError("no non-stabilising start found")


@pytest.mark.parametrize("backend", ["c", "python"])
def test_a_non_stabilising_warm_start_takes_the_cold_path_and_says_so(arm, la, backend):
    """Handed a P_prev whose Newton steps converge to a destabilising gain,
    the certificate refuses it: the cycle is cold, bit for bit a fresh
    controller's first cycle; the next one is warm again."""
    cfg = ControllerConfig()
    P_bad = _non_stabilising_start(cfg.Q, cfg.R)
    assert la.riccati_warm(A_OK, B_OK, cfg.Q, cfg.R, P_bad) is None
    fresh = LQ(cfg, arm=arm, linalg=la, backend=backend).compute(np.full(4, 0.01), model=(A_OK, B_OK))
    assert (fresh.gains_path, fresh.newton_steps) == ("cold", 0)
    ctl = LQ(cfg, arm=arm, linalg=la, backend=backend)
    ctl.compute(np.full(4, 0.02), model=(A_OK, B_OK))
    if backend == "c":
        ctl._cycle.warm_p = P_bad
    else:
        ctl._P_warm = P_bad
    r = ctl.compute(np.full(4, 0.01), model=(A_OK, B_OK))
    assert (r.gains_path, r.newton_steps) == ("cold", 0)
    np.testing.assert_array_equal(r.du, fresh.du)
    again = ctl.compute(np.full(4, 0.01), model=(A_OK, B_OK))
    assert (again.gains_path, again.newton_steps) == ("warm", 1)


def test_a_warm_start_a_few_cycles_old_still_converges_and_is_certified(arm, la):
    """From the P of a distant operating point the Newton steps take longer
    but end at scipy's gain; a zero P_prev (K = 0: the open loop, unstable
    under gravity) is either refused or led to the stabilising gain."""
    cfg = ControllerConfig()
    rng = np.random.default_rng(5)
    from conftest import random_arm_point

    more = 0
    for _ in range(40):
        (x0, u0), (x1, u1) = random_arm_point(rng), random_arm_point(rng)
        A0, B0 = arm.linearize(x0, u0)
        A1, B1 = arm.linearize(x1, u1)
        _, P0 = dare(A0, B0, cfg.Q, cfg.R)
        K_ref, _ = dare(A1, B1, cfg.Q, cfg.R)
        for start in (P0, np.zeros((4, 4))):
            got = la.riccati_warm(A1, B1, cfg.Q, cfg.R, start)
            if got is None:
                continue
            K, _, steps = got
            more += steps > 2
            assert np.abs(K - K_ref).max() <= GAIN_REL * np.abs(K_ref).max()
            assert np.abs(np.linalg.eigvals(A1 - B1 @ K)).max() < 1
    assert more > 0


def test_the_warm_start_of_a_c_context_is_read_set_and_checked(arm):
    ctl = LQ(arm=arm, backend="c")
    assert ctl._cycle.warm_p is None
    ctl.compute(np.full(4, 0.01), model=(A_OK, B_OK))
    P = ctl._cycle.warm_p
    _, P_ref = dare(A_OK, B_OK, ControllerConfig().Q, ControllerConfig().R)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9)
    bad = P.copy()
    bad[1, 2] = np.nan
    with pytest.raises(InputError, match="P contains NaN or inf"):
        ctl._cycle.warm_p = bad
    np.testing.assert_array_equal(ctl._cycle.warm_p, P)  # refused: unchanged
    ctl._cycle.warm_p = None
    assert ctl._cycle.warm_p is None
    assert ctl.compute(np.full(4, 0.01), model=(A_OK, B_OK)).gains_path == "cold"


@pytest.mark.parametrize("backend", ["c", "python"])
def test_a_reset_controller_is_a_fresh_one_warm_start_included(arm, la, backend):
    """50 cycles of lmt-late, reset, the same 50 again: bit for bit the first
    run, starting cold; the warm start is gone after the reset."""
    sc = next(s for s in paper_scenarios() if s.name == "lmt-late")
    ctl = LMT(sc.controller_config, arm=arm, linalg=la, backend=backend)
    rec, _ = _recorded_run(sc, arm, la)
    calls = rec.calls[:50]
    U = np.zeros((sc.controller_config.horizon, 2))

    def fly():
        return [ctl.compute(dx, U + 10.0, x=x, u_prev=u) for dx, x, u, _ in calls]

    first = fly()
    ctl.reset()
    if backend == "c":
        assert ctl._cycle.warm_p is None
    else:
        assert ctl._P_warm is None
    second = fly()
    assert first[0].gains_path == "cold" and second[0].gains_path == "cold"
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a.du, b.du)
        assert (a.status, a.alpha, a.beta, a.gains_path, a.newton_steps) == (
            b.status,
            b.alpha,
            b.beta,
            b.gains_path,
            b.newton_steps,
        )
