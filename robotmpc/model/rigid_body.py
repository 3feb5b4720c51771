"""Rigid-body dynamics of a serial `Robot` in CasADi (the "describe" stage for any arm).

Plain functions over the constant model data, as pinocchio writes them,
building CasADi SX expressions:

* `rnea`: inverse dynamics by the recursive Newton-Euler algorithm, in each
  body's own frame with spatial (angular, linear) vectors (Featherstone's
  form); gravity enters as an upward acceleration of the base;
* `mass_matrix`: ``M(q) = d rnea(q, 0, a) / d a`` without gravity, by
  automatic differentiation of the (linear in ``a``) recursion;
* `forward_dynamics_expr`: ``ddq = M^-1 (u - rnea(q, dq, 0))`` by an
  LDL' factorisation written out for the size (n^3 / 6 operations, no pivoting
  needed: M is positive definite);
* `forward_jacobian_expr`: the Jacobian of the state derivative, from the
  implicit-function identity ``d ddq / d(q, dq) = -M^-1 d rnea / d(q, dq)`` at
  ``a = ddq`` and ``d ddq / du = M^-1`` (the route of pinocchio's ABA
  derivatives), which is far smaller than differentiating through the
  factorisation.

`robotmpc.model.robot_functions` assembles them into the functions the C
exposes. Rotation entries within 1e-14 of 0 or +-1 (a URDF's ``rpy`` of
``pi / 2`` gives ``6e-17``) are snapped to those values, so the
expressions keep their structural zeros; that moves the model by 1e-17.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .robot import PRISMATIC, Robot

SNAP = 1e-14


def _snap(values: np.ndarray) -> np.ndarray:
    out = np.array(values, dtype=float)
    for target in (0.0, 1.0, -1.0):
        out[np.abs(out - target) < SNAP] = target
    return out


def _cross(a, b):
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _axis_rotation(axis: np.ndarray, c, s):
    """Rotation by the angle with cosine ``c`` and sine ``s`` about a unit ``axis``
    (Rodrigues: ``a a' + (I - a a') c + [a]x s``), zero terms left out."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    aa = _snap(np.outer(axis, axis))
    k = _snap(k)
    rows = []
    for r in range(3):
        row = []
        for col in range(3):
            entry = ca.SX(aa[r, col])
            if (1.0 if r == col else 0.0) - aa[r, col] != 0.0:
                entry = entry + ((1.0 if r == col else 0.0) - aa[r, col]) * c
            if k[r, col] != 0.0:
                entry = entry + k[r, col] * s
            row.append(entry)
        rows.append(ca.horzcat(*row))
    return ca.vertcat(*rows)


def joint_transforms(robot: Robot, q):
    """Per joint, ``(R, p)``: the rotation of its frame in the previous body's frame
    (3, 3) and the origin of its frame there (3,), at positions ``q``."""
    out = []
    for i, joint in enumerate(robot.joints):
        r0 = ca.DM(_snap(joint.rotation_matrix()))
        p0 = ca.DM(_snap(np.asarray(joint.translation)))
        axis = np.asarray(joint.axis)
        if joint.kind == PRISMATIC:
            out.append((r0, p0 + ca.mtimes(r0, ca.DM(_snap(axis))) * q[i]))
        else:
            out.append((ca.mtimes(r0, _axis_rotation(axis, ca.cos(q[i]), ca.sin(q[i]))), p0))
    return out


def _body_terms(robot: Robot):
    """Per body: mass, centre of mass (3,) and inertia about the joint origin (3, 3)."""
    out = []
    for joint in robot.joints:
        m = joint.body.mass
        c = np.asarray(joint.body.com)
        i_o = joint.body.inertia_matrix() + m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        out.append((m, ca.DM(c), ca.DM(i_o)))
    return out


def _apply_inertia(body, w, v):
    """Spatial momentum ``I [w; v]`` of a body about its frame's origin."""
    m, c, i_o = body
    return ca.mtimes(i_o, w) + m * _cross(c, v), m * v + m * _cross(w, c)


def rnea(robot: Robot, q, dq, ddq, gravity: bool = True, transforms=None):
    """Joint efforts ``tau = M(q) ddq + C(q, dq) dq + g(q)`` by Newton-Euler.

    Parameters
    ----------
    robot : Robot
    q, dq, ddq : casadi.SX, shape (nq,)
        Joint positions, rates and accelerations.
    gravity : bool
        Include gravity (``False`` for the mass matrix).
    transforms : list, optional
        `joint_transforms` at ``q``, when the caller has them already.

    Returns
    -------
    casadi.SX, shape (nq,)
        [N m or N].
    """
    transforms = transforms if transforms is not None else joint_transforms(robot, q)
    bodies = _body_terms(robot)
    zero = ca.SX.zeros(3)
    w, v, dw = zero, zero, zero
    dv = -ca.DM(robot.gravity) if gravity else zero
    per_body = []
    for i, joint in enumerate(robot.joints):
        r, p = transforms[i]
        e = r.T
        w_p, v_p = ca.mtimes(e, w), ca.mtimes(e, v + _cross(w, p))
        dw_p, dv_p = ca.mtimes(e, dw), ca.mtimes(e, dv + _cross(dw, p))
        axis = ca.DM(_snap(np.asarray(joint.axis)))
        s_w, s_v = (zero, axis) if joint.kind == PRISMATIC else (axis, zero)
        w = w_p + s_w * dq[i]
        v = v_p + s_v * dq[i]
        dw = dw_p + s_w * ddq[i] + _cross(w, s_w) * dq[i]
        dv = dv_p + s_v * ddq[i] + (_cross(w, s_v) + _cross(v, s_w)) * dq[i]
        n_a, f_a = _apply_inertia(bodies[i], dw, dv)
        n_v, f_v = _apply_inertia(bodies[i], w, v)
        # f = I a + v x* (I v)
        per_body.append([n_a + _cross(w, n_v) + _cross(v, f_v), f_a + _cross(w, f_v)])
    tau = [None] * robot.nq
    for i in reversed(range(robot.nq)):
        n, f = per_body[i]
        joint = robot.joints[i]
        axis = ca.DM(_snap(np.asarray(joint.axis)))
        tau[i] = ca.dot(axis, f if joint.kind == PRISMATIC else n)
        if i:
            r, p = transforms[i]
            f_parent = ca.mtimes(r, f)
            per_body[i - 1][0] += ca.mtimes(r, n) + _cross(p, f_parent)
            per_body[i - 1][1] += f_parent
    return ca.vertcat(*tau)


def mass_matrix(robot: Robot, q, transforms=None):
    """Joint-space inertia matrix ``M(q)``, (nq, nq) SX, symmetric positive definite."""
    a = ca.SX.sym("a", robot.nq)
    tau = rnea(robot, q, ca.SX.zeros(robot.nq), a, gravity=False, transforms=transforms)
    # rnea is linear in a, so its Jacobian holds no a. The factorisation reads
    # only the lower triangle; mirror it so that M is exactly symmetric.
    m = ca.jacobian(tau, a)
    return ca.tril(m) + ca.tril(m, False).T


def ldl(m):
    """``M = L diag(d) L'`` with unit lower-triangular L, written out (no pivoting)."""
    n = m.shape[0]
    lower = [[None] * n for _ in range(n)]
    d = [None] * n
    for j in range(n):
        d[j] = m[j, j] - sum((lower[j][k] ** 2 * d[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            lower[i][j] = (m[i, j] - sum((lower[i][k] * lower[j][k] * d[k] for k in range(j)), ca.SX(0))) / d[j]
    return lower, d


def ldl_solve(factor, b):
    """Solve ``M X = b`` for a (n,) or (n, k) right-hand side, given `ldl`'s factor."""
    lower, d = factor
    n = len(d)
    cols = []
    for c in range(b.shape[1]):
        y = [None] * n
        for i in range(n):
            y[i] = b[i, c] - sum((lower[i][k] * y[k] for k in range(i)), ca.SX(0))
        z = [y[i] / d[i] for i in range(n)]
        x = [None] * n
        for i in reversed(range(n)):
            x[i] = z[i] - sum((lower[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def split_state(robot: Robot, x):
    """``[q1, dq1, ..., qn, dqn]`` -> ``(q, dq)``."""
    return ca.vertcat(*[x[2 * i] for i in range(robot.nq)]), ca.vertcat(*[x[2 * i + 1] for i in range(robot.nq)])


def join_state(robot: Robot, q, dq):
    """``(q, dq)`` -> ``[q1, dq1, ..., qn, dqn]``."""
    return ca.vertcat(*[e for i in range(robot.nq) for e in (q[i], dq[i])])


def forward_dynamics_expr(robot: Robot, x, u):
    """``xdot = f(x, u)`` and what its Jacobian reuses: ``(xdot, ddq, factor)``."""
    q, dq = split_state(robot, x)
    transforms = joint_transforms(robot, q)
    m = mass_matrix(robot, q, transforms)
    bias = rnea(robot, q, dq, ca.SX.zeros(robot.nq), transforms=transforms)
    factor = ldl(m)
    ddq = ldl_solve(factor, u - bias)
    return join_state(robot, dq, ddq), ddq, factor


def forward_jacobian_expr(robot: Robot, x, u):
    """``(xdot, df/dx, df/du)``: the state derivative and its Jacobians, (nx,), (nx, nx), (nx, nu)."""
    n = robot.nq
    xdot, ddq, factor = forward_dynamics_expr(robot, x, u)
    q, dq = split_state(robot, x)
    # d rnea / d(q, dq) at a fixed acceleration a, then a = ddq.
    qs, dqs, a = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("a", n)
    tau = rnea(robot, qs, dqs, a)
    d_rnea = ca.Function("d_rnea", [qs, dqs, a], [ca.jacobian(tau, qs), ca.jacobian(tau, dqs)])
    dq_tau, ddq_tau = d_rnea(q, dq, ddq)
    d_ddq_q = -ldl_solve(factor, dq_tau)
    d_ddq_dq = -ldl_solve(factor, ddq_tau)
    d_ddq_u = ldl_solve(factor, ca.SX.eye(n))
    jx = ca.SX.zeros(2 * n, 2 * n)
    ju = ca.SX.zeros(2 * n, n)
    for i in range(n):
        jx[2 * i, 2 * i + 1] = 1.0
        for k in range(n):
            jx[2 * i + 1, 2 * k] = d_ddq_q[i, k]
            jx[2 * i + 1, 2 * k + 1] = d_ddq_dq[i, k]
            ju[2 * i + 1, k] = d_ddq_u[i, k]
    return xdot, jx, ju
