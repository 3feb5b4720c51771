"""Full constrained linear MPC: the optimality reference for LMT.

Same relinearised model, horizon and input limits as LM/LMT, solved by OSQP
in the sparse (non-condensed) form, set up once and updated each cycle:

    min  sum_{i<N} dx_i' Q dx_i + du_i' R du_i  +  dx_N' P_LQ dx_N
    s.t. dx_0 = dx,  dx_{i+1} = A dx_i + B du_i,
         -u_max - U_N,k+i <= du_i <= u_max - U_N,k+i     (i < N)

The terminal weight P_LQ (the LQ Riccati solution of the same model) makes
the finite-horizon cost the infinite-horizon one whenever the LQ law meets
the limits beyond N, so its closed-loop J is directly comparable with LMT's.
"""

from __future__ import annotations

import time

import numpy as np

from ..model.contract import TORQUE_BOUND
from ..problem.config import ControllerConfig
from ..problem.mpc_qp import setup_solver, sparse_mpc
from ..problem.qp import Status
from .base import Controller, _vector
from .result import ControlResult, ControlStatus, PhaseTimes

_clock = time.perf_counter_ns


class MPC(Controller):
    """Sparse-form constrained linear MPC by OSQP (see module docstring).

    The optimality reference for LMT: the same cycle as the other
    controllers (`robotmpc.control.base.Controller`: ``compute``, ``reset``,
    ``warm_up``, ``gains``, ``prediction``), with the QP over all N inputs
    instead of the interpolation. Its result's ``du`` is the QP's first
    input clipped to the limits (``alpha = beta = 0``, ``cost`` the QP's
    objective); if OSQP returns no solved, finite answer, the LQ command
    clipped (status ``solver-failed-recovered``). `prediction` is the QP's
    solution (N inputs, N + 1 states), none on that recovery.

    State bounds, if configured, are not imposed (the paper's results use
    input limits only); a ValueError says so rather than ignore them.
    The MPC's solves are not capped by ``config.deadline_us``.

    Parameters
    ----------
    config : ControllerConfig, optional
        Q, R, u_max, the horizon N and OSQP's settings (paper defaults if
        omitted); no state bounds.
    arm : Arm, optional
        Linearised at ``x``, ``u_prev`` as for the other controllers.
    linalg : CycleLinearAlgebra, optional
        For the LQ gain and P_LQ (the terminal weight).
    directory : path, optional
        Generated-code directory.
    backend : {"c", "python"}, optional
        ``"c"`` (the default, as for `robotmpc.control.base.Controller`)
        runs the whole cycle in the generated C (the same QP on OSQP's
        embedded C, `robotmpc.native.cycle_codegen`; see ``Controller`` for
        what happens without a build); ``"python"`` on OSQP's Python
        interface.
    """

    name = "mpc"
    clock_pays_gains = False  # not paid from the clock, its QP not capped (robotmpc.control.deadline)
    n_params = 0

    def __init__(
        self, config: ControllerConfig | None = None, arm=None, linalg=None, directory=None, backend: str | None = None
    ):
        if config is not None and config.has_state_bounds:
            raise ValueError("MPC peer: state bounds are not supported (input limits only)")
        super().__init__(config, arm, linalg, directory, backend=backend)
        c = self.config
        N = c.horizon
        self._N = N
        qp = self._qp_structure = sparse_mpc(N, self.nx, self.nu)
        self._nxv, self._nv, self._m, self._n_eq = qp.nxv, qp.nv, qp.m, qp.n_eq
        self._P = qp.P.copy()
        self._P.data[:] = qp.P_data(c.Q, c.R, np.zeros((self.nx, self.nx)))
        self._P_terminal, self._terminal_rows, self._terminal_cols = qp.positions(qp.P_tags, "T")
        self._Ax = qp.A_template()
        self._A_pos, self._A_ij = {}, {}
        for kind in ("A", "B"):
            pos, i, j = qp.positions(qp.A_tags, kind)
            self._A_pos[kind], self._A_ij[kind] = pos, (i, j)
        self._l = np.zeros(qp.m)
        self._u = np.zeros(qp.m)
        self._sparse = qp
        self._solver = setup_solver(qp, c)

    def reset(self) -> None:
        """Before a new run: OSQP set up anew, as a fresh controller has it."""
        super().reset()
        if getattr(self, "_solver", None) is not None:
            self._solver = setup_solver(self._sparse, self.config)

    def _finish(self, dx, A, B, K_lq, P_lq, u_nominal, x_nominal, ts):
        t0, t1, t2 = ts
        c, N = self.config, self._N
        Px = self._P.data.copy()
        Px[self._P_terminal] = 2.0 * P_lq[self._terminal_rows, self._terminal_cols]
        Ax = self._Ax
        Ax[self._A_pos["A"]] = -A[self._A_ij["A"]]
        Ax[self._A_pos["B"]] = -B[self._A_ij["B"]]
        t3 = _clock()
        nx, nu = self.nx, self.nu
        U = _vector("u_nominal", u_nominal, (N, nu), TORQUE_BOUND)
        l, u = self._l, self._u
        l[:nx] = dx
        u[:nx] = dx
        l[self._n_eq :] = (-c.u_max - U).ravel()
        u[self._n_eq :] = (c.u_max - U).ravel()
        t4 = _clock()
        self._solver.update(Px=Px, Ax=Ax, l=l, u=u)
        res = self._solver.solve(raise_error=False)
        status = Status(res.info.status_val)
        z = res.x
        if status in (Status.OSQP_NON_CVX, Status.OSQP_UNSOLVED):
            self._solver = setup_solver(self._sparse, c)  # no later cycle inherits a broken instance
        t5 = _clock()
        ok = status is Status.OSQP_SOLVED and z is not None and np.all(np.isfinite(z))
        nxv = self._nxv
        # prediction(): the QP's inputs and states, or none when it was not solved.
        plan = (z[nxv:].reshape(N, nu).copy(), z[:nxv].reshape(N + 1, nx).copy()) if ok else None
        self._split = (None, None, None, plan)
        if ok:
            du = np.clip(
                z[self._nxv : self._nxv + nu], l[self._n_eq : self._n_eq + nu], u[self._n_eq : self._n_eq + nu]
            )
            cstatus = ControlStatus.OPTIMAL_CONSTRAINED
            cost = float(res.info.obj_val)
        else:
            # Recovery: the LQ command clipped to the limits (always finite).
            du = np.clip(-K_lq @ dx, l[self._n_eq : self._n_eq + nu], u[self._n_eq : self._n_eq + nu])
            cstatus = ControlStatus.SOLVER_FAILED_RECOVERED
            cost = float("nan")
        return ControlResult(
            np.array(du),
            0.0,
            0.0,
            cstatus,
            cost,
            0.0,
            status.name,
            int(res.info.iter),
            PhaseTimes(t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4),
        )
