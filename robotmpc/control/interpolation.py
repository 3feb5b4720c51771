"""LQ, LM and LMT (paper section 5) on the shared pipeline of `.base`.

All three work on deviations from the nominal trajectory, ``dx = x - x_N``,
``du = u - U_N``. Each cycle (phases timed in `PhaseTimes`):

model        (A, B) of the discrete arm at (x_k, u_{k-1}) (or given)
gains        K_LQ and K_ML from two discrete Riccati equations (R and
             R * ml_factor), by generated doubling iterations
cost_matrix  P (8x8) of the two-mode prediction, ``J = [w; z]' P [w; z]``
constraints  predicted du_i (and x_i) over the horizon for the candidate
             splits, as rows linear in the interpolation parameters
qp           the (alpha, beta) QP by OSQP, checked, with named recovery

The LQ plan is checked first: when it meets every horizon constraint it is
the optimum (see below), and the cycle ends there without K_ML, P or a QP.

Interpolation (reading notes; one convention everywhere):

* LM (eq. 10-13): ``w = (1 - alpha) dx``, ``z = alpha dx``; alpha is the ML
  weight.
* LMT (eq. 15): weights (1 - alpha - beta) on LQ, alpha on the tail, beta on
  ML. The tail continues the previous plan, ``t = Phi_LQ,k-1 w_{k-1}`` (the
  previous cycle's Phi: what that plan predicted for now), so
  ``w = (1 - alpha - beta) dx + alpha t`` and ``z = dx - w``.

The LQ plan (alpha = beta = 0) is the unconstrained optimum of J, so whenever
it meets every horizon constraint it is returned as is, without a QP.
"""

from __future__ import annotations

import numpy as np

from ..problem.layout import DEADLINE_RESERVE_NS
from ..problem.settings import RolloutScope
from .answer import Answer, toward_feasible
from .base import Controller, _clock
from .deadline import EST_CHECK, EST_COST, EST_ML, EST_ROWS, late, lq_fallback_result, lq_violation
from .result import ControlResult, ControlStatus, PhaseTimes


class LQ(Controller):
    """Unconstrained LQ: ``du = -K_LQ dx`` (eq. 9). Ignores the limits (the
    actuator clips); its status is always optimal-unconstrained.

    Parameters
    ----------
    config, arm, linalg, directory, backend
        As `robotmpc.control.base.Controller`.
    """

    name = "lq"
    n_params = 0

    def _finish(self, dx, A, B, K_lq, P_lq, u_nominal, x_nominal, ts):
        self._split = (None, dx, None, None)  # w = dx, z = 0 (gains(), prediction())
        du = -K_lq @ dx
        t3 = _clock()
        t0, t1, t2 = ts
        return ControlResult(
            du,
            0.0,
            0.0,
            ControlStatus.OPTIMAL_UNCONSTRAINED,
            float(dx @ P_lq @ dx),
            float("nan"),
            "not-run",
            0,
            PhaseTimes(t1 - t0, t3 - t1, 0, 0, 0),
        )


class _Interpolating(Answer, Controller):
    """LM and LMT: the (alpha, beta) QP over the horizon constraints (its
    solve, checks and recovery: `.answer.Answer`)."""

    def _columns(self, dx) -> None:
        """Fill V = [s0, S] with [w; z] = s0 + S th."""
        raise NotImplementedError

    def _finish(self, dx, A, B, K_lq, P_lq, u_nominal, x_nominal, ts):
        t0, t1, t2 = ts
        self._t_cycle = t0
        cfg, la, n = self.config, self.linalg, self.n_params
        N, nx, nu = cfg.horizon, self.nx, self.nu
        self._bounds(u_nominal, x_nominal)
        lo_raw, hi_raw = self._lo, self._hi
        est = self._phase_ns

        def fallback(phase, violation, times):  # no time for `phase` (robotmpc.control.deadline)
            self._after(A, B, K_lq, dx)
            self._split = (None, dx, None, None)
            return lq_fallback_result(dx, K_lq, P_lq, phase, violation, PhaseTimes(*times))

        if late(cfg, t0, t2, est, EST_CHECK):
            return fallback("constraints", float("nan"), (t1 - t0, t2 - t1, 0, 0, 0))
        # The LQ plan (alpha = beta = 0) first: it is the unconstrained
        # optimum, so if it meets every horizon constraint it is the answer
        # and neither the ML gain nor P is needed this cycle.
        sb = cfg.has_state_bounds
        n_pred = N + 1 if sb else N  # state rows need x_1 .. x_N
        du_lq, dx_lq = la.lq_prediction(A, B, K_lq, dx, n_pred)
        # (ndarray methods rather than np.all/np.max: the wrappers cost ~1 us
        # each, and this path runs every cycle)
        rows_u = nu * N
        feasible = bool((du_lq[:rows_u] >= lo_raw[:rows_u]).all() and (du_lq[:rows_u] <= hi_raw[:rows_u]).all())
        if feasible and sb:
            feasible = bool((dx_lq[nx:] >= lo_raw[rows_u:]).all() and (dx_lq[nx:] <= hi_raw[rows_u:]).all())
        if feasible:
            t3 = _clock()
            est[EST_CHECK] = t3 - t2
            self._after(A, B, K_lq, dx)
            self._split = (None, dx, None, None)
            return ControlResult(
                -K_lq @ dx,
                0.0,
                0.0,
                ControlStatus.OPTIMAL_UNCONSTRAINED,
                float(dx @ P_lq @ dx),
                0.0,
                "not-run",
                0,
                PhaseTimes(t1 - t0, t2 - t1, 0, t3 - t2, 0),
            )
        t_check = _clock()
        est[EST_CHECK] = t_check - t2

        def lq_broke():
            return lq_violation(du_lq, dx_lq, lo_raw, hi_raw, rows_u, nx, sb)

        if late(cfg, t0, t_check, est, EST_ML):
            return fallback("gains", lq_broke(), (t1 - t0, t2 - t1, 0, t_check - t2, 0))
        # The deadline's budget for this cycle's QP solves (see _solve).
        self._budget_ns = int(cfg.deadline_us * 1e3) - DEADLINE_RESERVE_NS
        self._deadline_hit = False

        K_ml = la.riccati(A, B, cfg.Q, self._R_ml, **self._no_fallback)[0]
        t_ml = _clock()
        est[EST_ML] = t_ml - t_check
        gains_ns = (t2 - t1) + (t_ml - t_check)
        if late(cfg, t0, t_ml, est, EST_COST):
            return fallback("cost_matrix", lq_broke(), (t1 - t0, gains_ns, 0, t_check - t2, 0))
        P = la.cost_matrix(A, B, K_lq, K_ml, P_lq, cfg.Q, cfg.R, **self._no_fallback)
        t3 = _clock()
        est[EST_COST] = t3 - t_ml
        if late(cfg, t0, t3, est, EST_ROWS):
            return fallback("constraints", lq_broke(), (t1 - t0, gains_ns, t3 - t_ml, t_check - t2, 0))

        self._columns(dx)
        V = self._V
        DU, DX = la.prediction(A, B, K_lq, K_ml, V, n_pred)
        off, G = self._c, self._G
        off[:rows_u] = DU[:rows_u, 0]
        G[:rows_u] = DU[:rows_u, 1 : 1 + n]
        if sb:
            off[rows_u:] = DX[nx:, 0]
            G[rows_u:] = DX[nx:, 1 : 1 + n]
        lo = lo_raw - off
        hi = hi_raw - off
        t4 = _clock()
        est[EST_ROWS] = t4 - t3
        if cfg.deadline_clock:  # the QP's budget is at most what the deadline leaves of it now
            self._budget_ns = min(self._budget_ns, int(cfg.deadline_us * 1e3) - (t4 - t0))

        s0 = V[:, 0]
        S = V[:, 1 : 1 + n]
        PS = P @ S
        H = 2.0 * (S.T @ PS)
        f = 2.0 * (PS.T @ s0)
        # A direction can be void (no tail yet: t = dx), leaving a flat
        # valley. A relative 1e-10 ridge picks its minimum-norm point (alpha
        # = 0 there) and changes nothing measurable elsewhere.
        ridge = 1e-10 * max(float(H.trace()), 1e-300)
        for i in range(n):
            H[i, i] += ridge
        J0 = float(s0 @ P @ s0)

        def violation(th):
            r = G @ th
            return float(max(0.0, (lo - r).max(), (r - hi).max()))

        def cost(th):
            return J0 + float(f @ th) + 0.5 * float(th @ H @ th)

        def toward(v, p):
            return toward_feasible(v, p, H, f, G, lo, hi)

        # A row is linear in theta, so over the simplex it ranges between its
        # values at the vertices (the pure candidates). That settles two
        # things exactly and cheaply: a row whose range misses [lo, hi] makes
        # the problem infeasible (no QP needed), and a row whose range lies
        # inside [lo, hi] can never bind (its bounds go to +-inf for OSQP,
        # which then converges on the few rows that matter).
        at_vertices = G @ self._vertices.T
        vmin, vmax = at_vertices.min(axis=1), at_vertices.max(axis=1)
        live = ~((vmin >= lo) & (vmax <= hi))
        self._qp_data = (H, f) + self._live_rows(G, lo, hi, live)
        self._soft_note = ""
        self._cycle_model = (A, B, K_lq, K_ml, P_lq, dx, rows_u)
        sol = None
        if cfg.rollout_scope is RolloutScope.CONSTRAINED:
            # Every constrained cycle ranked by its clipped rollout, no QP (RolloutScope).
            theta, status = self._infeasible(violation, cost), ControlStatus.ROLLOUT_RANKED
            not_run = "not-run (ranked by rollout)"
        elif (vmax < lo).any() or (vmin > hi).any():
            theta, status = self._infeasible(violation, cost), ControlStatus.INFEASIBLE_RECOVERED
            not_run = "not-run (a row is infeasible on the whole simplex)"
        else:
            compact, G_q, lo_q, hi_q = self._qp_data[2:]
            self._active_qp = self._qp_small if compact else self._qp
            sol = self._solve(self._active_qp, H, f, G_q, lo_q, hi_q)
            theta, status = self._accept(sol, violation, cost, toward)
        phase = ""
        if self._deadline_hit and status is not ControlStatus.OPTIMAL_CONSTRAINED:
            status, phase = ControlStatus.DEADLINE_FALLBACK, "qp"
        du = DU[0:nu, 0] + DU[0:nu, 1 : 1 + n] @ theta
        w0 = V[:nx, 0] + V[:nx, 1 : 1 + n] @ theta
        self._after(A, B, K_lq, w0)
        self._split = (K_ml, w0, V[nx:, 0] + V[nx:, 1 : 1 + n] @ theta, None)
        alpha, beta = self._letters(theta)
        J, viol = cost(theta), violation(theta)
        t5 = _clock()  # the result's bookkeeping counts as QP time, so the phases sum to the cycle
        solver_status = not_run if sol is None else sol.status.name
        return ControlResult(
            du,
            alpha,
            beta,
            status,
            J,
            viol,
            solver_status + self._soft_note,
            0 if sol is None else sol.iterations,
            PhaseTimes(
                model=t1 - t0,
                gains=(t2 - t1) + (t_ml - t_check),
                cost_matrix=t3 - t_ml,
                constraints=(t_check - t2) + (t4 - t3),
                qp=t5 - t4,
            ),
            deadline_phase=phase,
        )

    def _letters(self, theta) -> tuple[float, float]:
        raise NotImplementedError

    def _live_rows(self, G, lo, hi, live):
        """The rows OSQP must see: the live ones, packed into the compact
        instance's slots when they fit (then ``compact`` is True), else all
        rows with the idle ones freed."""
        idx = np.flatnonzero(live)
        n_live = idx.size
        if n_live <= self._slots:
            # Reused buffers (the soft solve reads them after the hard one).
            G_q, lo_q, hi_q = self._G_slots, self._lo_slots, self._hi_slots
            G_q[n_live:] = 0.0
            lo_q[n_live:] = -np.inf
            hi_q[n_live:] = np.inf
            G_q[:n_live], lo_q[:n_live], hi_q[:n_live] = G[idx], lo[idx], hi[idx]
            return True, G_q, lo_q, hi_q
        return False, G, np.where(live, lo, -np.inf), np.where(live, hi, np.inf)


class LM(_Interpolating):
    """LQ interpolated with the mean-level solution (eq. 10-13):
    ``w = (1 - alpha) dx``, ``z = alpha dx``, 0 <= alpha <= 1.

    Parameters
    ----------
    config, arm, linalg, directory, backend
        As `robotmpc.control.base.Controller`.
    """

    name = "lm"
    n_params = 1

    def _columns(self, dx):
        V = self._V
        nx = self.nx
        V[:nx, 0] = dx
        V[nx:, 0] = 0.0
        V[:nx, 1] = -dx
        V[nx:, 1] = dx
        V[:, 2] = 0.0

    def _letters(self, theta):
        return float(theta[0]), 0.0


class LMT(_Interpolating):
    """LQ, the previous plan's tail and mean level (eq. 15-18):
    ``w = (1 - alpha - beta) dx + alpha t``, ``z = dx - w``, with
    ``t = Phi_LQ,k-1 w_{k-1}``; alpha, beta >= 0, alpha + beta <= 1.
    On the first cycle (or after `reset`) there is no plan and the tail
    equals the LQ candidate, ``t = dx``.

    Parameters
    ----------
    config, arm, linalg, directory, backend
        As `robotmpc.control.base.Controller`.
    """

    name = "lmt"
    n_params = 2

    def _columns(self, dx):
        t = dx if self._tail is None else self._tail
        V = self._V
        nx = self.nx
        V[:nx, 0] = dx
        V[nx:, 0] = 0.0
        V[:nx, 1] = t - dx  # alpha: towards the tail
        V[nx:, 1] = dx - t
        V[:nx, 2] = -dx  # beta: towards mean level
        V[nx:, 2] = dx

    def _after(self, A, B, K_lq, w0):
        self._tail = (A - B @ K_lq) @ w0

    def _letters(self, theta):
        return float(theta[0]), float(theta[1])


CONTROLLERS = {"lq": LQ, "lm": LM, "lmt": LMT}
