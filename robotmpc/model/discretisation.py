"""How many RK4 substeps a robot's prediction model needs: the fewest whose
Jacobians stay within a stated tolerance of a fine reference.

The controller's model is ``x_next = step(x, u)``, classical RK4 over the
period with the input held (`robotmpc.model.integrators`), and the cycle
linearises it every period: its cost grows with the substeps (each one is
four evaluations of the dynamics and their Jacobians, and the sensitivities'
products). On the Panda and the UR5 at 10 ms, 2 substeps instead of 8 leave
(A, B) within 1e-4 of a 64-substep reference, and the closed-loop J of most
of their bundled runs within 3e-5 (`python benchmarks/substeps.py`; the
performance page has the runs where it moves more).

`discretisation_error` measures one substep count on seeded points of the
robot's own box (positions within the joint limits, velocities within the
velocity limits, torques within the effort limits); `fewest_substeps` picks
the smallest of `CANDIDATES` within `DISCRETISATION_TOL`. Both evaluate the
same CasADi expressions the generated C is made from, numerically (no
compiler). The build of a robot's model records the error of its substep
count in the manifest and warns when it is above the tolerance
(`robotmpc.native.arm`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .integrators import rk4_tangent
from .robot import Robot
from .robot_functions import dynamics_functions

# Relative error of (A - I) and of B (max-abs norms, worst over the points)
# accepted against the reference: far below what the plan's tracking or a
# margin resolves (the Panda's J moves 3e-5 at 8.6e-5, 4e-4 at 1e-3).
DISCRETISATION_TOL = 1e-4
# The reference: RK4 converges as h^4, so 64 substeps are 4^-4 of 16's error
# (below 1e-9 relative on the bundled arms at 10 ms).
REFERENCE_SUBSTEPS = 64
CANDIDATES = (1, 2, 4, 8, 16, 32)
# Seeded points of the robot's box where the Jacobians are compared.
POINTS = 20
SEED = 0
# Where a joint has no finite position or velocity limit, the box takes these.
UNBOUNDED_POSITION = math.pi  # rad
UNBOUNDED_VELOCITY = math.pi  # rad/s


def sample_points(robot: Robot, count: int = POINTS, seed: int = SEED) -> tuple[np.ndarray, np.ndarray]:
    """Seeded states and inputs inside the robot's limits.

    Parameters
    ----------
    robot : Robot
    count : int
        How many points.
    seed : int
        Seed of numpy's generator.

    Returns
    -------
    x : ndarray, shape (count, nx)
        Interleaved states ``[q1, dq1, ..., qn, dqn]``: positions uniform
        within the joint limits (``+-UNBOUNDED_POSITION`` where a limit is
        infinite), velocities within ``+-`` the velocity limits
        (``UNBOUNDED_VELOCITY`` where infinite).
    u : ndarray, shape (count, nu)
        Efforts uniform within ``+-`` the effort limits [N m or N].
    """
    rng = np.random.default_rng(seed)
    lo, hi = robot.position_limits
    lo = np.where(np.isfinite(lo), lo, -UNBOUNDED_POSITION)
    hi = np.where(np.isfinite(hi), hi, UNBOUNDED_POSITION)
    vmax = np.where(np.isfinite(robot.velocity_limits), robot.velocity_limits, UNBOUNDED_VELOCITY)
    q = rng.uniform(lo, hi, size=(count, robot.nq))
    dq = rng.uniform(-1.0, 1.0, size=(count, robot.nq)) * vmax
    u = rng.uniform(-1.0, 1.0, size=(count, robot.nu)) * robot.effort_limits
    x = np.empty((count, robot.nx))
    x[:, 0::2], x[:, 1::2] = q, dq
    return x, u


def stage_function(robot: Robot) -> ca.Function:
    """The robot's stage function ``fj(x, u) -> (xdot, df/dx, df/du)``, as the
    generated model's (`robotmpc.model.robot_functions.dynamics_functions`)."""
    return dynamics_functions(robot, "discretisation")[1]


def jacobians(robot: Robot, substeps: int, x: np.ndarray, u: np.ndarray, fj=None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of RK4 with ``substeps`` substeps at each point.

    Parameters
    ----------
    robot : Robot
    substeps : int
    x : ndarray, shape (count, nx)
    u : ndarray, shape (count, nu)
    fj : casadi.Function, optional
        `stage_function` of ``robot``, when the caller already has it.

    Returns
    -------
    A : ndarray, shape (count, nx, nx)
    B : ndarray, shape (count, nx, nu)
    """
    fj = stage_function(robot) if fj is None else fj
    xs, us = ca.MX.sym("x", robot.nx), ca.MX.sym("u", robot.nu)
    _, A_sym, B_sym = rk4_tangent(fj, xs, us, robot.dt, substeps, robot.nx, robot.nu)
    fn = ca.Function("jacobians", [xs, us], [A_sym, B_sym]).map(len(x))
    A, B = fn(np.asarray(x, float).T, np.asarray(u, float).T)
    nx, nu = robot.nx, robot.nu
    A = np.asarray(A).reshape(nx, len(x), nx).transpose(1, 0, 2)
    B = np.asarray(B).reshape(nx, len(x), nu).transpose(1, 0, 2)
    return A, B


def relative_errors(A, B, A_ref, B_ref) -> tuple[float, float]:
    """Worst relative errors of (A - I) and of B over the points (max-abs norms).

    Parameters
    ----------
    A, A_ref : ndarray, shape (count, nx, nx)
    B, B_ref : ndarray, shape (count, nx, nu)

    Returns
    -------
    error_A, error_B : float
        ``max_k |A_k - A_ref,k|_max / |A_ref,k - I|_max`` and the same for B
        (against ``|B_ref,k|_max``).
    """
    eye = np.eye(A_ref.shape[-1])
    a = np.abs(A - A_ref).max(axis=(1, 2)) / np.abs(A_ref - eye).max(axis=(1, 2))
    b = np.abs(B - B_ref).max(axis=(1, 2)) / np.abs(B_ref).max(axis=(1, 2))
    return float(a.max()), float(b.max())


def reference_errors(robot: Robot, points=None):
    """``errors(substeps) -> (error_A, error_B)`` against one reference, made once.

    Parameters
    ----------
    robot : Robot
    points : (x, u), optional
        As `sample_points` returns (its default points if None).

    Returns
    -------
    callable
        ``errors(substeps)``: `relative_errors` of RK4 with ``substeps``
        against `REFERENCE_SUBSTEPS`, at the same points (the stage function
        and the reference are computed once, for every count asked).
    """
    x, u = sample_points(robot) if points is None else points
    fj = stage_function(robot)
    ref = jacobians(robot, REFERENCE_SUBSTEPS, x, u, fj)
    return lambda substeps: relative_errors(*jacobians(robot, substeps, x, u, fj), *ref)


def discretisation_error(robot: Robot, substeps: int | None = None, points=None) -> tuple[float, float]:
    """How far RK4 with ``substeps`` (default ``robot.substeps``) is from the reference.

    Parameters
    ----------
    robot : Robot
    substeps : int, optional
    points : (x, u), optional
        As `sample_points` returns (its default points if None).

    Returns
    -------
    error_A, error_B : float
        As `relative_errors`, against `REFERENCE_SUBSTEPS` substeps.
    """
    return reference_errors(robot, points)(robot.substeps if substeps is None else substeps)


def fewest_within(robot: Robot, tol: float = DISCRETISATION_TOL, errors=None) -> tuple[int | None, float]:
    """The fewest of `CANDIDATES` within ``tol`` (None if none is) and its
    error (or the last candidate's), as `fewest_substeps` without raising;
    ``errors`` a `reference_errors` of ``robot`` already made."""
    errors = reference_errors(robot) if errors is None else errors
    for s in CANDIDATES:
        error = max(errors(s))
        if error <= tol:
            return s, error
    return None, error


def fewest_substeps(robot: Robot, tol: float = DISCRETISATION_TOL) -> int:
    """The fewest of `CANDIDATES` whose (A, B) are within ``tol`` of the reference.

    Parameters
    ----------
    robot : Robot
        Its ``substeps`` is ignored.
    tol : float
        Largest accepted relative error of (A - I) and of B.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        If no candidate is within ``tol`` (a period far too long for the
        robot's dynamics).
    """
    s, error = fewest_within(robot, tol)
    if s is not None:
        return s
    raise ValueError(
        f"robot {robot.name!r}: even {CANDIDATES[-1]} RK4 substeps over dt = {robot.dt:g} s leave (A, B) "
        f"{error:.2g} off {REFERENCE_SUBSTEPS} substeps (tolerance {tol:g}): shorten the period"
    )
