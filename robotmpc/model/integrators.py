"""The discretisation every generated model shares: classical RK4 with the
input held over the period (ZOH), and its Jacobians by forward (tangent)
sensitivities through the same stages.

Written once for CasADi's SX and MX: the paper arm's hand-written model
(`robotmpc.model.symbolic`) calls them on SX expressions, an arm read from a
URDF (`robotmpc.model.robot_functions`) on MX graphs that call an SX stage.
A description module: its text is in every generated library's hash.
"""

from __future__ import annotations

import casadi as ca


def rk4_step(f: ca.Function, x, u, dt: float, substeps: int):
    """Classical RK4 of ``xdot = f(x, u)``, ``substeps`` equal substeps over ``dt``, ``u`` held.

    Parameters
    ----------
    f : casadi.Function
        ``(x, u) -> xdot``.
    x, u : casadi.SX or casadi.MX
        State (nx,) and input (nu,).
    dt : float
        The period [s].
    substeps : int
        RK4 substeps per period.
    """
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk, u)
        k2 = f(xk + 0.5 * h * k1, u)
        k3 = f(xk + 0.5 * h * k2, u)
        k4 = f(xk + h * k3, u)
        xk = xk + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return xk


def rk4_tangent(fj: ca.Function, x, u, dt: float, substeps: int, nx: int, nu: int):
    """``(x_next, A, B)``: `rk4_step` and its Jacobians ``A = dx_next/dx``,
    ``B = dx_next/du`` by forward sensitivities: each stage's derivative is
    ``df/dx S + df/du [0 I]`` with ``S = d(stage state)/d(x, u)``.

    Parameters
    ----------
    fj : casadi.Function
        ``(x, u) -> (xdot, df/dx (nx, nx), df/du (nx, nu))``.
    x, u : casadi.SX or casadi.MX
        State (nx,) and input (nu,).
    dt : float
        The period [s].
    substeps : int
        RK4 substeps per period.
    nx, nu : int
        The sizes.
    """
    sym = ca.SX if isinstance(x, ca.SX) else ca.MX
    h = dt / substeps
    du = ca.horzcat(sym.zeros(nu, nx), sym.eye(nu))
    xk, s = x, ca.horzcat(sym.eye(nx), sym.zeros(nx, nu))

    def stage(xs, ss):
        k, jx, ju = fj(xs, u)
        return k, ca.mtimes(jx, ss) + ca.mtimes(ju, du)

    for _ in range(substeps):
        k1, d1 = stage(xk, s)
        k2, d2 = stage(xk + 0.5 * h * k1, s + 0.5 * h * d1)
        k3, d3 = stage(xk + 0.5 * h * k2, s + 0.5 * h * d2)
        k4, d4 = stage(xk + h * k3, s + h * d3)
        xk = xk + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        s = s + (h / 6.0) * (d1 + 2 * d2 + 2 * d3 + d4)
    return xk, s[:, :nx], s[:, nx:]
