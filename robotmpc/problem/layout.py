"""The controllers' layout constants, shared by the controllers and the C generators.

Sizes, the compact QP's row slots, the deadline's reserve and the tie
tolerances of the recovery: the controllers (`robotmpc.control`) read them
and the generators (`robotmpc.native.cycle_codegen`, `robotmpc.native.qp_codegen`)
compile them into the C cycle, so they live here, below both. This module
is a description of the generated code: its text is in the cycle's and the
QP libraries' description hash (`robotmpc.native.description`).
"""

NX, NU = 4, 2  # the paper arm's state [q1, dq1, q2, dq2] and input [u1, u2]
QP_ROW_SLOTS = 12  # rows of the compact OSQP instance
# The deadline's reserve for a cycle's work outside the QP solves (linearise,
# gains, cost matrix, rows): what ControllerConfig.deadline_us leaves them [ns].
DEADLINE_RESERVE_NS = 100_000
# Ties when a candidate is chosen (recovery and the saturate policy): costs
# within TIE_REL of the cheapest (relative), violations within TIE_VIOL of the
# smallest (absolute), are equal, and the earlier candidate in the fixed order
# wins. Equal costs are structural, not rare: when the tail is the zero state
# (the plan before was the LQ one at dx = 0), alpha and beta are the same
# direction and every point has a mirror of the same cost, whose rounding
# differs between numpy's BLAS kernels (Intel, AMD) and the C cycle.
TIE_REL = 1e-9
TIE_VIOL = 1e-9

# The rollout policy (robotmpc.control.rollout): its candidates are the
# simplex's vertices, then the other points of a ROLLOUT_GRID_STEP grid, in
# `rollout_grid`'s order (both backends rank the same list). Its deadline
# cost model, as the QP's (robotmpc.problem.qp.iteration_ns): budgeted ns per
# step of one candidate's rollout (the split, the command and its clip, x'Qx,
# u'Ru, x <- A x + B u and the tail: about 3 nx^2 + 3 nx nu + nu^2
# multiply-adds), set above what the C cycle measures
# (benchmarks/rollout_cost.py), so a budget in candidates is a budget in
# time; the setup of a ranking (A - B K_LQ) is budgeted as ROLLOUT_SETUP
# candidates more.
ROLLOUT_GRID_STEP = 0.1
ROLLOUT_NS_PER_STEP = 20
ROLLOUT_NS_PER_MAC = 1
ROLLOUT_SETUP = 1


def rollout_candidate_ns(nx: int, nu: int, horizon: int) -> int:
    """Budgeted nanoseconds for one candidate's rollout over ``horizon`` steps
    (an integer, so the budget's arithmetic is exact and the same in C)."""
    macs = 3 * nx * nx + 3 * nx * nu + nu * nu
    return horizon * (ROLLOUT_NS_PER_STEP + ROLLOUT_NS_PER_MAC * macs)


def rollout_grid(n: int, step: float = ROLLOUT_GRID_STEP) -> list[tuple[float, ...]]:
    """The rollout policy's candidates: the vertices first (0, then each unit
    vector), then every other point of the ``step`` grid on ``{theta >= 0,
    sum(theta) <= 1}``, row by row.

    Parameters
    ----------
    n : int
        Interpolation weights: 1 (LM) or 2 (LMT).
    step : float
        Grid spacing; 1 / step must be an integer.

    Returns
    -------
    list of tuple, length C
        C = n + 1 + the grid's other points (LM: 11 in all; LMT: 66).
    """
    m = int(round(1.0 / step))
    if n not in (1, 2) or m < 1 or abs(m * step - 1.0) > 1e-12:
        raise ValueError(f"a grid of step 1/k on the 1- or 2-simplex, got n={n}, step={step}")
    vertices = [tuple(float(i == j) for j in range(n)) for i in range(-1, n)]
    if n == 1:
        grid = [(i / m,) for i in range(m + 1)]
    else:
        grid = [(i / m, j / m) for i in range(m + 1) for j in range(m + 1 - i)]
    return vertices + [g for g in grid if g not in vertices]
