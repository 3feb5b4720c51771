"""Joint friction in the plants: where it comes from, the step it needs, and the model engine's integrator.

The controller's model has no friction; a plant may (`PlantSpec`: ``viscous``
and ``coulomb`` given per joint, or ``friction = "urdf"``: each chain joint's
``<dynamics damping friction>``, `plant_friction`). Both engines integrate
the same equations of motion with classical RK4,

    M(q) ddq = u - h(q, dq) - c(q) - B dq + f,     B = diag(viscous),

f the Coulomb friction torque (zero without ``coulomb``; below). The
``model`` engine (`FrictionRK4`: RK4 in Python over the compiled
``Arm.forward_dynamics``, or ``Arm.lagrange`` with Coulomb friction) and the
``mujoco`` engine (MuJoCo's RK4, joint ``damping`` and ``frictionloss``)
take the same substeps (`stable_substeps`), so with viscous friction alone
the two plants agree to rounding.

Viscous damping is stiff: the substeps
---------------------------------------
Damping B on a light link decays the link's rate at up to
``rho = max eig(M(q)^-1 B)`` [1/s]: the xArm7's own URDF damping (10, 10, 5,
5, 5, 2, 2 N m s/rad) on its wrist (1.4e-4 kg m^2 about joint 7) gives
rho = 1.49e4 /s. Classical RK4 is stable for ``h rho < 2.785``; at the
plant's 16 substeps of 10 ms h rho = 9.3, and both plants blew up in the
first period. `stable_substeps` therefore takes
``max(plant_substeps, ceil(T rho_max / RK4_STIFF_BOUND))`` substeps with
`RK4_STIFF_BOUND` = 2 (28 % inside RK4's bound) and rho_max the largest rho
over `RHO_SAMPLES` seeded configurations inside the joint limits: 75 for the
xArm7, 16 (unchanged) for the paper arm, the Panda and the UR5 at their
files' damping. MuJoCo's ``implicitfast`` integrator treats damping
implicitly and is stable at 16, but it is implicit *Euler*: one period of the
xArm7 with its damping is off by 1.8e-2 (max; 1e-2 median) against a tight
stiff solution (scipy Radau, rtol = atol = 1e-12), 1.8e-3 at 160 substeps,
where RK4 at the chosen 75 is off by 3e-7 (the frictionless plant's own
error at 16 is 2e-7): see `robotmpc.sim.plants.measure.measure_damping` for
the table and the command. With viscous friction the MuJoCo plant stays on
RK4 with these substeps.

Coulomb friction: stick by a rate constraint
---------------------------------------------
MuJoCo's ``frictionloss`` (`robotmpc.sim.plants.mujoco`, its docstring) is a
soft constraint: per RK4 stage the friction torques f, each bounded by
|f_i| <= c_i, are those that bring the joints' accelerations to
``a_ref = -dq / tau_c``, as near as the bounds allow, in the metric of
the arm's inertia. The model engine solves the same problem *hard* (no
regularisation): with ``A = M^-1`` and ``a_free`` the acceleration without
Coulomb friction,

    f = argmin_{|f_i| <= c_i}  f' A f / 2 + f' (a_free - a_ref),     ddq = a_free + A f,

a box-constrained QP (`box_qp`, exact active set). A joint whose bound is not
reached has ``ddq_i = -dq_i / tau_c``: its rate decays to zero within a few
tau_c and, from rest, stays exactly at rest (static friction up to c_i); a
joint at its bound feels ``-c_i sign(ddq_i + dq_i / tau_c)``, which is
``-c_i sign(dq_i)`` (ideal Coulomb friction) unless the joint is within ~tau_c
of stopping. ``tau_c = d max(FRICTION_TIME, 2 h) / 2`` with d =
`FRICTION_IMPEDANCE` is MuJoCo's own ``1 / b`` for the solref and solimp the
MuJoCo plant sets (0.99 ms from 16 substeps of 10 ms up), so the engines
differ only by MuJoCo's softness: the 1 % impedance leak (MuJoCo's sticking
joint keeps ~(1 - d) of its free acceleration) and its regulariser. A
sliding joint feels exactly ``-c sign(dq)`` in both. The friction torque is a
continuous function of the state (the solution of a strictly convex QP), so
RK4 keeps working, at low order across a joint's start and stop; the
constraint's own rate 1 / tau_c gives h / tau_c <= 1.01 at any substep count:
stable.
"""

from __future__ import annotations

import math

import numpy as np

from ...model.params import ArmParams
from ...model.payload import lumped_tip_payload
from ...model.robot import Robot
from .body import plant_params, plant_robot
from .spec import PlantSpec

# RK4's stability interval on the negative real axis is h rho < 2.785; the
# substeps keep the sampled stiffest rate at 2 (a 28 % margin for
# configurations between the samples: rho varies by 3 % over the xArm7's).
RK4_STIFF_BOUND = 2.0
RHO_SAMPLES = 64
RHO_SEED = 20260601
# The Coulomb rate constraint's time constant, shared with the MuJoCo plant's
# frictionloss (solref = (FRICTION_TIME, 1), solimp d = FRICTION_IMPEDANCE):
# see robotmpc.sim.plants.mujoco.
FRICTION_TIME = 0.002
FRICTION_IMPEDANCE = 0.99
# Active-set iterations of `box_qp` before it falls back to scipy's BVLS.
_QP_ITERATIONS = 50


def _what(params) -> str:
    return f"robot {params.name!r}" if isinstance(params, Robot) else "the arm"


def plant_friction(spec: PlantSpec, params) -> tuple[np.ndarray, np.ndarray]:
    """The joint friction the plant ``spec`` makes of ``params`` applies.

    Parameters
    ----------
    spec : PlantSpec
    params : ArmParams or Robot
        The controller's (nominal) arm.

    Returns
    -------
    viscous : ndarray, shape (n,)
        [N m s/rad; N s/m for a prismatic joint].
    coulomb : ndarray, shape (n,)
        [N m; N].

    Raises
    ------
    ValueError
        ``friction = "urdf"`` for the paper arm's `ArmParams` (no URDF), or
        per-joint fields that do not fit the arm (`PlantSpec.per_joint`).
    """
    if spec.friction == "urdf":
        if not isinstance(params, Robot):
            raise ValueError(
                "plant.friction = \"urdf\" reads a Robot's URDF; the paper arm's ArmParams has none (give "
                'plant.viscous and plant.coulomb, or run the paper URDF: [robot] name = "paper")'
            )
        return (
            np.array([float(j.damping) for j in params.joints]),
            np.array([float(j.friction) for j in params.joints]),
        )
    n = params.nq if isinstance(params, Robot) else 2
    viscous, coulomb, _ = spec.per_joint(n, _what(params))
    return viscous, coulomb


def plant_body(spec: PlantSpec, params) -> ArmParams | Robot | tuple:
    """The plant's rigid body, for its mass matrix: a `Robot` with the payload lumped into the tip
    body; for the paper arm ``(ArmParams with the mass scales, payload_kg, payload_offset)``
    (a payload may sit where `robotmpc.sim.plants.base.lumped_payload` refuses it: MuJoCo carries it as a body)."""
    if isinstance(params, Robot):
        return lumped_tip_payload(plant_robot(spec, params), spec.payload_kg, spec.payload_offset)
    return plant_params(spec, params), spec.payload_kg, spec.payload_offset


def _paper_mass_matrix(body) -> tuple:
    """``M(q)`` of the two-link arm with a point payload on link 2's line, and the sampled q."""
    p, mp, offset = body
    parts = [(p.m2, p.lc2, p.I2), (mp, p.l2 + offset, 0.0)]

    def mass(q):
        c2 = math.cos(q[1])
        m11 = p.I1 + p.m1 * p.lc1**2 + sum(i + m * (p.l1**2 + d**2 + 2 * p.l1 * d * c2) for m, d, i in parts)
        m12 = sum(i + m * (d**2 + p.l1 * d * c2) for m, d, i in parts)
        m22 = sum(i + m * d**2 for m, d, i in parts)
        return np.array([[m11, m12], [m12, m22]])

    return mass, (np.full(2, -math.pi), np.full(2, math.pi))


def mass_matrices(body, samples: int = RHO_SAMPLES, seed: int = RHO_SEED) -> np.ndarray:
    """``M(q)`` at the zero configuration and ``samples`` seeded configurations inside the joint limits.

    Parameters
    ----------
    body : Robot or tuple
        `plant_body`.
    samples : int
    seed : int

    Returns
    -------
    ndarray, shape (samples + 1, n, n)
        [kg m^2; kg for a prismatic joint], from robotmpc's own rigid-body
        equations (CasADi in process: no compiled arm, no MuJoCo), so both
        engines see the same numbers.
    """
    if isinstance(body, Robot):
        import casadi as ca

        from ...model.rigid_body import mass_matrix

        q = ca.SX.sym("q", body.nq)
        fn = ca.Function("plant_mass_matrix", [q], [mass_matrix(body, q)])
        lower, upper = body.position_limits
        n = body.nq
        evaluate = None
    else:
        evaluate, (lower, upper) = _paper_mass_matrix(body)
        n = 2
    lower = np.where(np.isfinite(lower), lower, -math.pi)
    upper = np.where(np.isfinite(upper), upper, math.pi)
    rng = np.random.default_rng(seed)
    qs = np.vstack([np.clip(np.zeros(n), lower, upper), rng.uniform(lower, upper, size=(samples, n))])
    if evaluate is not None:
        return np.array([evaluate(q) for q in qs])
    out = np.asarray(fn.map(len(qs))(qs.T), dtype=float)  # (n, n * len(qs)), blocks side by side
    return out.reshape(n, len(qs), n).transpose(1, 0, 2)


def damping_rate(body, viscous) -> float:
    """``rho_max``: the largest ``eig(M(q)^-1 B)`` over `mass_matrices` [1/s] (0 without damping)."""
    from scipy.linalg import eigh

    b = np.diag(np.asarray(viscous, dtype=float))
    if not b.any():
        return 0.0
    return float(max(eigh(b, m, eigvals_only=True)[-1] for m in mass_matrices(body)))


def stable_substeps(body, viscous, base: int, dt: float) -> int:
    """RK4 substeps per period that keep viscous damping stable (module docstring).

    Parameters
    ----------
    body : Robot or tuple
        The plant's rigid body (`plant_body`).
    viscous : array_like, shape (n,)
        [N m s/rad].
    base : int
        The substeps without damping (``plant_substeps``).
    dt : float
        The period T [s].

    Returns
    -------
    int
        ``max(base, ceil(dt rho_max / RK4_STIFF_BOUND))``; ``base`` without damping.
    """
    if not np.any(viscous):
        return int(base)
    return max(int(base), math.ceil(dt * damping_rate(body, viscous) / RK4_STIFF_BOUND))


def friction_time_constant(timestep: float) -> float:
    """``tau_c`` [s] of the Coulomb rate constraint for RK4 steps of ``timestep`` [s]: MuJoCo's
    ``1 / b = d max(FRICTION_TIME, 2 timestep) / 2`` for solref (FRICTION_TIME, 1), d = FRICTION_IMPEDANCE."""
    return FRICTION_IMPEDANCE * max(FRICTION_TIME, 2.0 * timestep) / 2.0


def box_qp(a: np.ndarray, g: np.ndarray, c: np.ndarray, start: np.ndarray | None = None):
    """``argmin_{|f_i| <= c_i} f' a f / 2 + g' f`` for a symmetric positive definite ``a``.

    A primal-dual active-set method (Hintermueller, Ito & Kunisch 2003), exact
    when its sets repeat; after `_QP_ITERATIONS` without (a cycle, possible
    for a matrix that is not an M-matrix) scipy's BVLS (Stark & Parker) on
    the same problem as a bounded least-squares one.

    Parameters
    ----------
    a : ndarray, shape (n, n)
    g : ndarray, shape (n,)
    c : ndarray, shape (n,)
        The bounds, >= 0 (0: that f_i is 0).
    start : ndarray of int, shape (n,), optional
        The active set to start from: -1 lower bound, +1 upper, 0 free.

    Returns
    -------
    f : ndarray, shape (n,)
    active : ndarray of int, shape (n,)
        The final active set (a warm start for a nearby problem).
    """
    n = len(g)
    fixed = c <= 0.0
    side = np.zeros(n, dtype=int) if start is None else start.copy()
    side[fixed] = 1  # at the bound c_i = 0
    f = np.empty(n)
    for _ in range(_QP_ITERATIONS):
        bound = side != 0
        free = ~bound
        f[bound] = side[bound] * c[bound]
        if free.any():
            rhs = -(g[free] + a[np.ix_(free, bound)] @ f[bound])
            f[free] = np.linalg.solve(a[np.ix_(free, free)], rhs)
        lam = -(a @ f + g)  # the bounds' multipliers (0 on the free set)
        lam[free] = 0.0
        trial = f + lam
        new = np.where(trial > c, 1, np.where(trial < -c, -1, 0))
        new[fixed] = 1
        if np.array_equal(new, side):
            return f, side
        side = new
    return _box_qp_bvls(a, g, c), _sides(f, c)  # pragma: no cover - a cycle: not met in the tests


def _sides(f: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.where(f >= c, 1, np.where(f <= -c, -1, 0))


def _box_qp_bvls(a, g, c) -> np.ndarray:  # pragma: no cover - the fallback of a cycle
    from scipy.optimize import lsq_linear

    f = np.zeros(len(g))
    live = c > 0.0
    if live.any():
        low = np.linalg.cholesky(a[np.ix_(live, live)])  # a = L L': |L' f + L^-1 g|^2 / 2 + const
        rhs = -np.linalg.solve(low, g[live])
        f[live] = lsq_linear(low.T, rhs, bounds=(-c[live], c[live]), method="bvls", tol=1e-14).x
    return f


class FrictionRK4:
    """The model engine's plant step with joint friction: classical RK4 in Python (module docstring).

    Parameters
    ----------
    arm : robotmpc.native.arm.Arm
        The plant's compiled rigid body (its ``forward_dynamics`` and
        ``lagrange``).
    viscous, coulomb : array_like, shape (n,)
        [N m s/rad], [N m].
    substeps : int
        RK4 steps per period (`stable_substeps`).

    Notes
    -----
    Cost per period, measured by `robotmpc.sim.plants.measure.measure_damping`:
    ~4 us of C and ~6 us of numpy per RK4 stage with viscous friction alone
    (the xArm7 at 75 substeps: ~3 ms), ~4x that with Coulomb friction (the
    QP). The generated ``Arm.plant_step`` (no friction) takes 3 - 60 us.
    """

    def __init__(self, arm, viscous, coulomb, substeps: int):
        self.arm = arm
        self.viscous = np.asarray(viscous, dtype=float)
        self.coulomb = np.asarray(coulomb, dtype=float)
        self.substeps = int(substeps)
        self.h = arm.dt / self.substeps
        self.tau_c = friction_time_constant(self.h)
        self._coulomb = bool(self.coulomb.any())
        self._active = None

    def rate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``xdot`` with the friction [rad/s, rad/s^2, ...] at state ``x`` (2 n,) under torque ``u`` (n,)."""
        dq = x[1::2]
        tau = u - self.viscous * dq
        if not self._coulomb:
            return self.arm.forward_dynamics(x, tau)
        m, h, c = self.arm.lagrange(x[0::2], dq)
        a = np.linalg.inv(m)
        a = (a + a.T) / 2.0
        free = a @ (tau - h - c)
        f, self._active = box_qp(a, free + dq / self.tau_c, self.coulomb, self._active)
        out = np.empty_like(x)
        out[0::2] = dq
        out[1::2] = free + a @ f
        return out

    def coulomb_torque(self, x, u) -> np.ndarray:
        """The Coulomb friction torque f (n,) [N m] the plant applies at ``(x, u)`` (zeros without it)."""
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        if not self._coulomb:
            return np.zeros_like(u)
        self._active = None
        dq = x[1::2]
        m, h, c = self.arm.lagrange(x[0::2], dq)
        a = np.linalg.inv(m)
        a = (a + a.T) / 2.0
        free = a @ (u - self.viscous * dq - h - c)
        return box_qp(a, free + dq / self.tau_c, self.coulomb)[0]

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One period T: ``substeps`` RK4 steps with ``u`` held, the state (2 n,) after it."""
        self._active = None  # each period from a cold start: a function of (x, u) alone
        h = self.h
        for _ in range(self.substeps):
            k1 = self.rate(x, u)
            k2 = self.rate(x + 0.5 * h * k1, u)
            k3 = self.rate(x + 0.5 * h * k2, u)
            k4 = self.rate(x + h * k3, u)
            x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        return x
