"""The seeded cases of the rollout-policy tests: one model and one generator.

tests/test_rollout_policy.py (the Python pipeline against its oracle) and
tests/test_rollout_c.py (the C cycle against the Python pipeline) draw their
cycles from `kicked_window`, on the model (A0, B0): gravity-unstable double
integrators coupled through B, stabilisable, at the paper's limits and
horizon (the controller config's defaults).
"""

from __future__ import annotations

import numpy as np

from robotmpc.control import ControllerConfig

_PAPER = ControllerConfig()
N = _PAPER.horizon
U_MAX = np.asarray(_PAPER.u_max)
A0 = np.eye(4) + np.array([[0, 0.01, 0, 0], [0.4, 0, 0, 0], [0, 0, 0, 0.01], [0, 0, 0.4, 0]])
B0 = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])


def kicked_window(rng: np.random.Generator, hard: bool, bound: float = 0.99) -> tuple[np.ndarray, np.ndarray]:
    """A kick ``dx`` and a nominal window ``U`` (N x 2) near the limits, drawn from ``rng``.

    ``hard``: a large kick and a window at 0.95 of the limits, which no plan
    of the simplex meets (mostly infeasible for LM and LMT); otherwise a
    small kick whose LQ plan breaks a row, mostly with a feasible point
    somewhere. The window is clipped to ``bound`` times the limits."""
    scale = [0.3, 3.0, 0.3, 3.0] if hard else [0.05, 0.8, 0.05, 0.8]
    dx = rng.normal(scale=scale)
    level = 0.95 if hard else 0.7
    U = rng.uniform(-1, 1, 2) * level * U_MAX + rng.normal(scale=2.0 if hard else 1.0, size=(N, 2))
    return dx, np.clip(U, -bound * U_MAX, bound * U_MAX)
