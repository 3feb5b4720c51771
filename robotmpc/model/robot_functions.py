"""The functions a robot's compiled model exposes, built from `robotmpc.model.rigid_body`.

The same set, names and conventions as the paper arm's hand-written model
(`robotmpc.model.symbolic.build_functions`), for any serial `Robot`:

* ``forward_dynamics(x, u) -> xdot``;
* ``step(x, u) -> x_next``: classical RK4 with ``robot.substeps`` substeps over
  ``dt``, input held (zero-order hold);
* ``plant_step(x, u) -> x_next``: the same with ``robot.plant_substeps``;
* ``linearize(x, u) -> (A, B)``: the exact Jacobians of `step`, propagated
  forward through the RK4 stages (tangent sensitivities,
  ``S <- S + h/6 (dk1 + 2 dk2 + 2 dk3 + dk4)`` with ``dk = J_f S``);
* ``inverse_dynamics(q, dq, ddq) -> tau`` (Newton-Euler);
* ``lagrange(q, dq) -> (D, h, c)`` with ``D = M(q)``, ``c`` the gravity
  efforts and ``h`` the Coriolis and centrifugal ones.

The integrators are CasADi MX graphs that call one SX function per stage
(the dynamics, or the dynamics with its Jacobians) rather than inlining it
32 times: the generated C of a seven-joint arm stays a few thousand lines.
Matrix outputs are emitted transposed, as in `robotmpc.model.symbolic`, so
the compiled (A, B) land in C-ordered arrays.
"""

from __future__ import annotations

import casadi as ca

from .integrators import rk4_step, rk4_tangent
from .rigid_body import forward_dynamics_expr, forward_jacobian_expr, mass_matrix, rnea
from .robot import Robot

# CasADi's common-subexpression elimination on the SX functions (CasADi >= 3.6).
SX_OPTIONS = {"cse": True}


def dynamics_functions(robot: Robot, prefix: str) -> tuple[ca.Function, ca.Function]:
    """``f(x, u) -> xdot`` and ``fj(x, u) -> (xdot, df/dx, df/du)`` as SX functions."""
    x = ca.SX.sym("x", robot.nx)
    u = ca.SX.sym("u", robot.nu)
    xdot = forward_dynamics_expr(robot, x, u)[0]
    f = ca.Function(f"{prefix}_f", [x, u], [xdot], ["x", "u"], ["xdot"], SX_OPTIONS)
    xdot_j, jx, ju = forward_jacobian_expr(robot, x, u)
    fj = ca.Function(f"{prefix}_fj", [x, u], [xdot_j, jx, ju], ["x", "u"], ["xdot", "jx", "ju"], SX_OPTIONS)
    return f, fj


def build_functions(robot: Robot, prefix: str) -> dict[str, ca.Function]:
    """Every function the compiled model of ``robot`` exposes, named ``<prefix>_<name>``.

    Parameters
    ----------
    robot : Robot
    prefix : str
        The C symbol prefix.

    Returns
    -------
    dict of str to casadi.Function
        ``forward_dynamics``, ``step``, ``plant_step``, ``linearize``,
        ``inverse_dynamics`` and ``lagrange``, as the module docstring lists.
    """
    nx, nu, nq = robot.nx, robot.nu, robot.nq
    f, fj = dynamics_functions(robot, prefix)
    x, u = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
    x_next, a, b = rk4_tangent(fj, x, u, robot.dt, robot.substeps, nx, nu)
    q, dq, ddq = ca.SX.sym("q", nq), ca.SX.sym("dq", nq), ca.SX.sym("ddq", nq)
    zero = ca.SX.zeros(nq)
    gravity = rnea(robot, q, zero, zero)
    coriolis = rnea(robot, q, dq, zero) - gravity

    def fn(name, inputs, outputs, names_in, names_out, options=None):
        outputs = [ca.densify(o) for o in outputs]
        return ca.Function(f"{prefix}_{name}", inputs, outputs, names_in, names_out, options or {})

    return {
        "forward_dynamics": fn("forward_dynamics", [x, u], [f(x, u)], ["x", "u"], ["xdot"]),
        "step": fn("step", [x, u], [rk4_step(f, x, u, robot.dt, robot.substeps)], ["x", "u"], ["x_next"]),
        "plant_step": fn(
            "plant_step", [x, u], [rk4_step(f, x, u, robot.dt, robot.plant_substeps)], ["x", "u"], ["x_next"]
        ),
        "linearize": fn("linearize", [x, u], [a.T, b.T], ["x", "u"], ["A", "B"]),
        # The stage function, for the C of the linearisation (robotmpc.native.kernels.TangentKernel).
        "fj": fj,
        "inverse_dynamics": fn(
            "inverse_dynamics", [q, dq, ddq], [rnea(robot, q, dq, ddq)], ["q", "dq", "ddq"], ["tau"], SX_OPTIONS
        ),
        "lagrange": fn(
            "lagrange", [q, dq], [mass_matrix(robot, q).T, coriolis, gravity], ["q", "dq"], ["D", "h", "c"], SX_OPTIONS
        ),
    }
