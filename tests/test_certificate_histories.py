"""Long seeded histories of in-contract cycles on the three bundled robots,
both backends, LQ, LM and LMT: every gain a controller applies stabilises its
model (numpy's eigenvalues of A - B K), and every cycle a warm controller
refuses, a fresh controller refuses too.

Each history wanders through the contract: mostly small steps of the state
and the last torque (the warm start carried between neighbouring models, as
in a run), with jumps anywhere in the contract (a warm start from an
unrelated model, as the audit's pairs) and occasional large deviations (so
LM and LMT solve their mean level and QP). An audit found, before the
certificate read every pivot, LQ applying gains of spectral radius up to 1.96
and LM and LMT refusing 106 of 3,000 cycles of one C history that a fresh
controller answers.
"""

from __future__ import annotations

import numpy as np
import pytest

from robotmpc import Arm, robots
from robotmpc.control import LM, LMT, LQ, ControllerConfig
from robotmpc.control.linalg import CycleLinearAlgebra
from robotmpc.model.contract import ANGLE_BOUND, RATE_BOUND, InputError

# Cycles per controller: 3 controllers x 3,400 = 10,200 per robot on the C
# backend (the default), and 3 x 400 on the Python pipeline (its calls cost
# several times the C's).
CYCLES = {"c": 3400, "python": 400}
HORIZON = 50


@pytest.fixture(scope="module", params=["paper", "ur5", "panda"])
def robot(request):
    """(arm, configuration, linear algebra) of one bundled robot."""
    if request.param == "paper":
        arm = Arm()
        return request.param, arm, ControllerConfig(), CycleLinearAlgebra()
    arm = robots.load(request.param)
    return request.param, arm, ControllerConfig.for_robot(arm), CycleLinearAlgebra(nx=arm.nx, nu=arm.nu)


def _history(rng, n: int, nq: int, u_max: np.ndarray, cycles: int):
    """``cycles`` in-contract inputs ``(x, u_prev, dx, u_nominal row)``."""
    q_lim, dq_lim = ANGLE_BOUND, RATE_BOUND

    def anywhere():
        wide = rng.random() < 0.5  # half the jumps anywhere in the contract, half in the working range
        q = rng.uniform(-q_lim, q_lim, nq) if wide else rng.uniform(-np.pi, np.pi, nq)
        dq = rng.uniform(-dq_lim, dq_lim, nq) if wide else rng.uniform(-2.0, 2.0, nq)
        return np.column_stack([q, dq]).ravel(), rng.uniform(-1, 1, nq) * u_max

    x, u = anywhere()
    for _ in range(cycles):
        if rng.random() < 0.1:
            x, u = anywhere()
        else:
            x = x + np.column_stack([rng.normal(0, 0.05, nq), rng.normal(0, 0.3, nq)]).ravel()
            x = np.clip(x, -np.tile([q_lim, dq_lim], nq), np.tile([q_lim, dq_lim], nq))
            u = np.clip(u + rng.normal(0, 0.05, nq) * u_max, -u_max, u_max)
        big = rng.random() < 0.2
        dx = np.column_stack(
            [rng.uniform(-1, 1, nq) * (0.5 if big else 0.02), rng.uniform(-1, 1, nq) * (5.0 if big else 0.2)]
        ).ravel()
        yield x, u, dx, rng.uniform(-0.8, 0.8, nq) * u_max


def _spectral_radius(A, B, K) -> float:
    return float(np.abs(np.linalg.eigvals(A - B @ K)).max())


@pytest.mark.parametrize("backend", ["c", "python"])
def test_every_applied_gain_stabilises_and_every_warm_refusal_is_a_fresh_one(robot, backend):
    name, arm, cfg, la = robot
    nq = arm.nx // 2
    seed = {"paper": 0, "ur5": 1, "panda": 2}[name] * 10 + (backend == "python")
    counts = {"answered": 0, "refused": 0, "warm": 0, "ml": 0}
    for k, cls in enumerate((LQ, LM, LMT)):
        rng = np.random.default_rng(seed * 3 + k)
        warm = cls(cfg, arm=arm, linalg=la, backend=backend)
        fresh = cls(cfg, arm=arm, linalg=la, backend=backend)
        for x, u_prev, dx, u_nom in _history(rng, arm.nx, nq, cfg.u_max, CYCLES[backend]):
            U = np.tile(u_nom, (HORIZON, 1))
            try:
                r = warm.compute(dx, U, x=x, u_prev=u_prev)
            except InputError as exc:
                assert exc.argument == "model", exc
                counts["refused"] += 1
                fresh.reset()
                with pytest.raises(InputError) as again:
                    fresh.compute(dx, U, x=x, u_prev=u_prev)
                assert again.value.argument == "model"
                continue
            counts["answered"] += 1
            counts["warm"] += r.gains_path == "warm"
            A, B = arm.linearize(x, u_prev)
            gains = warm.gains()
            rho = _spectral_radius(A, B, gains.K_lq)
            assert rho < 1, (cls.name, r.gains_path, r.newton_steps, rho)
            if gains.K_ml is not None:
                counts["ml"] += 1
                assert _spectral_radius(A, B, gains.K_ml) < 1, cls.name
    # The histories exercised what they are for: warm starts, mean-level gains.
    assert counts["warm"] >= 0.5 * counts["answered"] and counts["ml"] > 0, counts
