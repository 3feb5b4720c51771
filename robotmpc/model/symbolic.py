"""Symbolic description of the two-link arm in CasADi (the "describe" stage).

Everything the generated C contains is built here, from `ArmParams`, as CasADi
SX functions:

* the Lagrangian form ``u = D(q) ddq + h(q, dq) + c(q)`` (paper eq. 1) in
  closed form, checked against the Euler-Lagrange equations applied to the
  link energies by automatic differentiation;
* inverse dynamics by the recursive Newton-Euler algorithm, written as that
  recursion (outward velocity/acceleration pass, inward force/torque pass)
  and independent of D, h, c so that the two can check each other;
* forward dynamics ``xdot = f(x, u)``;
* the discrete one-step map ``x_{k+1} = F(x_k, u_k)``: classical Runge-Kutta 4
  with ``substeps`` equal substeps over ``dt``, input held constant (ZOH);
* its Jacobians ``A = dF/dx`` and ``B = dF/du`` by forward (tangent)
  sensitivities through the same RK4 stages (`robotmpc.model.integrators`).

Conventions (reading notes): q1 is link 1's angle from the horizontal, q2 link
2's angle relative to link 1, counter-clockwise positive; gravity pulls along
-y; state ``x = [q1, dq1, q2, dq2]``, input ``u = [u1, u2]`` in N m.

Matrix outputs are emitted transposed so that CasADi's column-major storage is
the row-major (C order) layout numpy expects: the compiled ``A`` can be
written straight into a C-ordered (4, 4) array.
"""

from __future__ import annotations

import casadi as ca

from .integrators import rk4_step, rk4_tangent
from .params import ArmParams

NX = 4
NU = 2
NQ = 2


def _split_state(x):
    """[q1, dq1, q2, dq2] -> (q, dq) as 2-vectors."""
    return ca.vertcat(x[0], x[2]), ca.vertcat(x[1], x[3])


def _join_state(q, dq):
    return ca.vertcat(q[0], dq[0], q[1], dq[1])


def link_kinematics(p: ArmParams, q, dq):
    """Centre-of-mass positions and velocities and link angular rates.

    Returns
    -------
    list of (pc, vc, omega)
        Per link: CoM position (2,), CoM velocity (2,) [m, m/s] and absolute
        angular rate [rad/s].
    """
    th1 = q[0]
    th2 = q[0] + q[1]
    e1 = ca.vertcat(ca.cos(th1), ca.sin(th1))
    e2 = ca.vertcat(ca.cos(th2), ca.sin(th2))
    p_c1 = p.lc1 * e1
    p_c2 = p.l1 * e1 + p.lc2 * e2
    # Velocities by differentiating positions along dq (chain rule), so the
    # Lagrangian needs no hand-derived kinematics either.
    v_c1 = ca.jtimes(p_c1, q, dq)
    v_c2 = ca.jtimes(p_c2, q, dq)
    return [(p_c1, v_c1, dq[0]), (p_c2, v_c2, dq[0] + dq[1])]


def energies(p: ArmParams, q, dq):
    """Kinetic and potential energy [J] (potential zero at y = 0)."""
    kinetic = 0
    potential = 0
    for (pc, vc, om), m, inertia in zip(link_kinematics(p, q, dq), (p.m1, p.m2), (p.I1, p.I2)):
        kinetic += 0.5 * m * ca.dot(vc, vc) + 0.5 * inertia * om**2
        potential += m * p.g * pc[1]
    return kinetic, potential


def lagrangian_terms(p: ArmParams, q, dq):
    """D(q), h(q, dq), c(q) of eq. 1 in the textbook closed form.

    This is what the forward dynamics (and hence the integrator and its
    Jacobians) use, because it is compact: four trigonometric calls and a few
    dozen flops. Two independent derivations check it in the tests: the
    Euler-Lagrange equations applied to the energies by automatic
    differentiation (`lagrangian_terms_from_energy`) and Newton-Euler.
    """
    c2, s2 = ca.cos(q[1]), ca.sin(q[1])
    m2l1lc2 = p.m2 * p.l1 * p.lc2
    d22 = p.m2 * p.lc2**2 + p.I2
    d12 = d22 + m2l1lc2 * c2
    d11 = p.m1 * p.lc1**2 + p.I1 + p.m2 * (p.l1**2 + p.lc2**2) + p.I2 + 2 * m2l1lc2 * c2
    D = ca.vertcat(ca.horzcat(d11, d12), ca.horzcat(d12, d22))
    hq = m2l1lc2 * s2
    h = ca.vertcat(-hq * (2 * dq[0] * dq[1] + dq[1] ** 2), hq * dq[0] ** 2)
    g12 = p.m2 * p.lc2 * p.g * ca.cos(q[0] + q[1])
    c = ca.vertcat((p.m1 * p.lc1 + p.m2 * p.l1) * p.g * ca.cos(q[0]) + g12, g12)
    return D, h, c


def lagrangian_terms_from_energy(p: ArmParams, q, dq):
    """D(q), h(q, dq), c(q) from the Euler-Lagrange equations, by AD.

    With L = T - V and T = dq' D(q) dq / 2:
    D = d^2 T / d dq^2, c = dV/dq and
    h = d/dt(dT/d dq) - dT/dq - D ddq = (d(D dq)/dq) dq - dT/dq.
    Used as an oracle for the closed form; nothing in the hot path uses it.
    """
    kinetic, potential = energies(p, q, dq)
    D = ca.hessian(kinetic, dq)[0]
    c = ca.gradient(potential, q)
    momentum = ca.mtimes(D, dq)
    h = ca.mtimes(ca.jacobian(momentum, q), dq) - ca.gradient(kinetic, q)
    return D, h, c


def _cross(a, b):
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def newton_euler(p: ArmParams, q, dq, ddq):
    """Joint torques by the recursive Newton-Euler algorithm [N m].

    Vectors are 3-D and expressed in the world frame (z out of the plane),
    so the rotations between link frames are implicit in the absolute link
    angles. Gravity enters as an upward acceleration of the base (the usual
    RNEA device), so the torques include it.
    """
    z = ca.DM([0.0, 0.0, 1.0])
    masses = (p.m1, p.m2)
    inertias = (p.I1, p.I2)
    lengths = (p.l1, p.l2)
    centres = (p.lc1, p.lc2)

    # Outward pass: angular velocity/acceleration of each link, linear
    # acceleration of each joint origin and of each centre of mass.
    omega = ca.DM.zeros(3)
    alpha = ca.DM.zeros(3)
    acc_joint = ca.DM([0.0, p.g, 0.0])  # base accelerates up at g == gravity
    theta = 0
    per_link = []
    for i in range(NQ):
        theta = theta + q[i]
        omega = omega + dq[i] * z
        alpha = alpha + ddq[i] * z
        axis = ca.vertcat(ca.cos(theta), ca.sin(theta), 0)
        r_c = centres[i] * axis  # joint i -> CoM i
        r_next = lengths[i] * axis  # joint i -> joint i+1
        acc_com = acc_joint + _cross(alpha, r_c) + _cross(omega, _cross(omega, r_c))
        per_link.append((omega, alpha, r_c, r_next, acc_com))
        acc_joint = acc_joint + _cross(alpha, r_next) + _cross(omega, _cross(omega, r_next))

    # Inward pass: force and moment each link receives from its parent.
    force = ca.DM.zeros(3)
    moment = ca.DM.zeros(3)
    tau = [None] * NQ
    for i in reversed(range(NQ)):
        omega_i, alpha_i, r_c, r_next, acc_com = per_link[i]
        inertia = inertias[i]
        f_inertial = masses[i] * acc_com
        # Planar links: I is diagonal about z, so omega x (I omega) vanishes;
        # it is kept for the form of the recursion.
        n_inertial = inertia * alpha_i + _cross(omega_i, inertia * omega_i)
        moment = n_inertial + moment + _cross(r_c, f_inertial) + _cross(r_next, force)
        force = f_inertial + force
        tau[i] = moment[2]
    return ca.vertcat(*tau)


def forward_dynamics_expr(p: ArmParams, x, u):
    """xdot = f(x, u) from D ddq = u - h - c."""
    q, dq = _split_state(x)
    D, h, c = lagrangian_terms(p, q, dq)
    r = u - h - c
    # Explicit 2x2 inverse: D is symmetric positive definite (det > 0), and
    # this is far fewer operations than CasADi's generic symbolic solve.
    det = D[0, 0] * D[1, 1] - D[0, 1] * D[1, 0]
    ddq = ca.vertcat(D[1, 1] * r[0] - D[0, 1] * r[1], D[0, 0] * r[1] - D[1, 0] * r[0]) / det
    return _join_state(dq, ddq)


def dynamics_function(p: ArmParams) -> ca.Function:
    """``f(x, u) -> xdot`` as an SX function (the integrators' stage)."""
    x, u = ca.SX.sym("x", NX), ca.SX.sym("u", NU)
    return ca.Function("f", [x, u], [forward_dynamics_expr(p, x, u)])


def rk4_step_expr(p: ArmParams, x, u, substeps: int):
    """Classical RK4, ``substeps`` equal substeps over dt, u held (ZOH)."""
    return rk4_step(dynamics_function(p), x, u, p.dt, substeps)


def build_functions(p: ArmParams, prefix: str = "arm") -> dict[str, ca.Function]:
    """Every function the compiled model exposes, named ``<prefix>_<name>``.

    Returns
    -------
    dict
        ``forward_dynamics(x, u) -> xdot``, ``step(x, u) -> x_next``,
        ``plant_step(x, u) -> x_next`` (finer RK4, for simulation),
        ``linearize(x, u) -> (A, B)`` (emitted transposed, see module docstring),
        ``inverse_dynamics(q, dq, ddq) -> tau`` (Newton-Euler),
        ``lagrange(q, dq) -> (D, h, c)`` (closed form),
        ``lagrange_from_energy(q, dq) -> (D, h, c)`` and
        ``energy(q, dq) -> E`` (total mechanical energy, J).
    """
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    q = ca.SX.sym("q", NQ)
    dq = ca.SX.sym("dq", NQ)
    ddq = ca.SX.sym("ddq", NQ)

    step = rk4_step_expr(p, x, u, p.substeps)
    # (A, B) by forward sensitivities through the same RK4 stages (as an arm
    # from a URDF): 17% fewer operations than one reverse sweep per row of
    # [A B], and equal to it to roundoff (tests/test_model.py).
    xdot = forward_dynamics_expr(p, x, u)
    fj = ca.Function("fj", [x, u], [xdot, ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
    _, A, B = rk4_tangent(fj, x, u, p.dt, p.substeps, NX, NU)
    D, h, c = lagrangian_terms(p, q, dq)
    De, he, ce = lagrangian_terms_from_energy(p, q, dq)
    kinetic, potential = energies(p, q, dq)

    def fn(name, inputs, outputs, names_in, names_out):
        return ca.Function(f"{prefix}_{name}", inputs, [ca.densify(o) for o in outputs], names_in, names_out)

    return {
        "forward_dynamics": fn("forward_dynamics", [x, u], [forward_dynamics_expr(p, x, u)], ["x", "u"], ["xdot"]),
        "step": fn("step", [x, u], [step], ["x", "u"], ["x_next"]),
        "plant_step": fn("plant_step", [x, u], [rk4_step_expr(p, x, u, p.plant_substeps)], ["x", "u"], ["x_next"]),
        "linearize": ca.Function(
            f"{prefix}_linearize", [x, u], [ca.densify(A.T), ca.densify(B.T)], ["x", "u"], ["A", "B"], {"cse": True}
        ),
        "inverse_dynamics": fn(
            "inverse_dynamics", [q, dq, ddq], [newton_euler(p, q, dq, ddq)], ["q", "dq", "ddq"], ["tau"]
        ),
        "lagrange": fn("lagrange", [q, dq], [D.T, h, c], ["q", "dq"], ["D", "h", "c"]),
        "lagrange_from_energy": fn("lagrange_from_energy", [q, dq], [De.T, he, ce], ["q", "dq"], ["D", "h", "c"]),
        "energy": fn("energy", [q, dq], [kinetic + potential], ["q", "dq"], ["E"]),
    }
