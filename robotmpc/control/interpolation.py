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

from ..problem.config import InfeasibilityPolicy, RolloutScope
from ..problem.layout import DEADLINE_RESERVE_NS, ROLLOUT_SETUP, TIE_REL, TIE_VIOL, rollout_candidate_ns
from ..problem.qp import MIN_ITER, QPSolution, Status
from . import rollout
from .base import Controller, _clock
from .result import ControlResult, ControlStatus, PhaseTimes

# Statuses of a solve that ended by itself (not cut by its iteration cap).
_FINISHED = (Status.OSQP_SOLVED, Status.OSQP_PRIMAL_INFEASIBLE, Status.OSQP_DUAL_INFEASIBLE)


def cheapest(candidates, cost):
    """The first of `candidates` whose cost is within `TIE_REL` of the least.

    Parameters
    ----------
    candidates : list of ndarray, shape (n,)
        Points of the simplex, in the fixed order of the recovery: the pure
        candidates, OSQP's point, then the segments from each pure one.
    cost : callable
        theta -> J.

    Returns
    -------
    ndarray, shape (n,)
        The chosen point (one of `candidates`).
    """
    J = [cost(th) for th in candidates]
    bar = min(J)
    bar += TIE_REL * abs(bar)
    return candidates[next(i for i, j in enumerate(J) if j <= bar)]


def toward_feasible(v, p, H, f, G, lo, hi):
    """The cheapest point of the segment from the feasible ``v`` towards ``p``
    that keeps every row inside its bounds. The rows are linear in theta: a
    ratio test, against the bounds themselves, so the point is feasible with
    the tolerance to spare; the cost is a parabola along the segment.

    Parameters
    ----------
    v, p : ndarray (n,)
        The feasible start and the point aimed at (interpolation weights).
    H, f : ndarray (n, n), (n,)
        The QP's cost ``J0 + f' theta + 0.5 theta' H theta``.
    G, lo, hi : ndarray (rows, n), (rows,), (rows,)
        The rows ``lo <= G theta <= hi``.

    Returns
    -------
    ndarray (n,)
    """
    d = p - v
    gv, gd = G @ v, G @ d
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(gd > 0, (hi - gv) / gd, np.inf)
        down = np.where(gd < 0, (lo - gv) / gd, np.inf)
    s = max(min(1.0, float(up.min()), float(down.min())), 0.0)
    slope, curv = float((f + H @ v) @ d), float(d @ H @ d)
    t = min(max(-slope / curv, 0.0), s) if curv > 0 else s
    return v + t * d


class LQ(Controller):
    """Unconstrained LQ: ``du = -K_LQ dx`` (eq. 9). Ignores the limits (the
    actuator clips); its status is always optimal-unconstrained.

    Parameters
    ----------
    config, arm, linalg, directory, backend
        As `robotmpc.control.Controller`.
    """

    name = "lq"
    n_params = 0

    def _finish(self, dx, A, B, K_lq, P_lq, u_nominal, x_nominal, ts):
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


class _Interpolating(Controller):
    """LM and LMT: the (alpha, beta) QP over the horizon constraints."""

    def _columns(self, dx) -> None:
        """Fill V = [s0, S] with [w; z] = s0 + S th."""
        raise NotImplementedError

    def _after(self, A, B, K_lq, w0) -> None:
        """Hook run with the chosen split (LMT stores its tail)."""

    def _finish(self, dx, A, B, K_lq, P_lq, u_nominal, x_nominal, ts):
        t0, t1, t2 = ts
        self._t_cycle = t0
        cfg, la, n = self.config, self.linalg, self.n_params
        N, nx, nu = cfg.horizon, self.nx, self.nu
        self._bounds(u_nominal, x_nominal)
        lo_raw, hi_raw = self._lo, self._hi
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
            self._after(A, B, K_lq, dx)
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
        # The deadline's budget for this cycle's QP solves (see _solve).
        self._budget_ns = int(cfg.deadline_us * 1e3) - DEADLINE_RESERVE_NS
        self._deadline_hit = False

        K_ml = la.riccati(A, B, cfg.Q, self._R_ml, **self._no_fallback)[0]
        t_ml = _clock()
        P = la.cost_matrix(A, B, K_lq, K_ml, P_lq, cfg.Q, cfg.R, **self._no_fallback)
        t3 = _clock()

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
        if self._deadline_hit and status is not ControlStatus.OPTIMAL_CONSTRAINED:
            status = ControlStatus.DEADLINE_FALLBACK
        du = DU[0:nu, 0] + DU[0:nu, 1 : 1 + n] @ theta
        w0 = V[:nx, 0] + V[:nx, 1 : 1 + n] @ theta
        self._after(A, B, K_lq, w0)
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
        )

    def _letters(self, theta) -> tuple[float, float]:
        raise NotImplementedError

    def _solve(self, qp, *data, refine: bool = False):
        """One OSQP call within the deadline: capped at the iterations the
        cycle's budget still pays for (`robotmpc.problem.qp.iteration_ns`),
        or not made when fewer than MIN_ITER remain or (``deadline_clock``)
        the cycle's clock has passed ``deadline_us``; either way the cycle is
        marked, and ends in DEADLINE_FALLBACK unless an answer was accepted."""
        cap = int(self._budget_ns // qp.iter_ns)
        c = self.config
        if cap < MIN_ITER or (c.deadline_clock and _clock() - self._t_cycle > c.deadline_us * 1e3):
            self._deadline_hit = True
            return QPSolution(None, 0.0, Status.OSQP_TIME_LIMIT_REACHED, 0)
        sol = qp.refine(max_iter=cap) if refine else qp.solve(*data, max_iter=cap)
        self._budget_ns -= sol.iterations * qp.iter_ns
        if cap < qp.max_iter and sol.iterations >= cap and sol.status not in _FINISHED:
            self._deadline_hit = True
        return sol

    # ------------------------------------------------------------ QP checking
    def _project(self, theta):
        """Nearest simplex point if theta is within tolerance of it, else None.

        (On Python floats: for one or two numbers numpy's per-call overhead
        is most of the cost, and this runs on every QP cycle.)
        """
        if theta is None:
            return None
        tol = self.config.osqp.simplex_tol
        t = theta.tolist()
        total = sum(t)
        if min(t) < -tol or max(t) > 1.0 + tol or total > 1.0 + tol:
            return None
        p = [min(max(v, 0.0), 1.0) for v in t]
        total = sum(p)
        if total > 1.0:
            p = [v / total for v in p]
        return np.array(p)

    def _accept(self, sol, violation, cost, toward):
        tol = self.config.osqp.constraint_tol
        theta = self._project(sol.theta)
        if sol.status is Status.OSQP_SOLVED and theta is not None and violation(theta) <= tol:
            return theta, ControlStatus.OPTIMAL_CONSTRAINED
        if sol.status in (Status.OSQP_SOLVED, Status.OSQP_SOLVED_INACCURATE):
            # Polishing failed and plain ADMM accuracy misses the checks: one
            # tighter, warm-started OSQP solve usually settles it.
            sol = self._solve(self._active_qp, refine=True)
            theta = self._project(sol.theta)
            if sol.status is Status.OSQP_SOLVED and theta is not None and violation(theta) <= tol:
                return theta, ControlStatus.OPTIMAL_CONSTRAINED
        # Anything else: gather the feasible candidates we can certify.
        vertices = [v for v in self._vertices if violation(v) <= tol]
        theta_ok = theta is not None and violation(theta) <= tol
        feasible = vertices + ([theta] if theta_ok else [])
        claimed_infeasible = sol.status in (Status.OSQP_PRIMAL_INFEASIBLE, Status.OSQP_PRIMAL_INFEASIBLE_INACCURATE)
        if feasible:
            if sol.theta is not None and not theta_ok:
                # OSQP's last iterate (cut short, or not accurate enough) is not
                # feasible, but points towards where the optimum lies: the best
                # feasible point on the way there from each feasible vertex.
                p = np.clip(sol.theta, 0.0, 1.0)
                total = float(p.sum())
                if total > 1.0:
                    p = p / total
                for v in vertices:
                    q = toward(v, p)
                    if violation(q) <= tol:
                        feasible.append(q)
            # Feasible after all (whatever OSQP said): the cheapest certified point.
            return cheapest(feasible, cost), ControlStatus.SOLVER_FAILED_RECOVERED
        chosen = self._infeasible(violation, cost)
        status = ControlStatus.INFEASIBLE_RECOVERED if claimed_infeasible else ControlStatus.SOLVER_FAILED_RECOVERED
        return chosen, status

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

    def _rollout(self, vertex):
        """ROLLOUT: the candidate of `rollout_grid` whose input plan, clipped
        and rolled out on this cycle's model, costs least
        (`rollout.rollout_costs`); ``vertex`` (saturate's) if no cost is finite.

        The deadline pays for whole candidates, as it pays for ADMM
        iterations: a cycle whose budget (or, with ``deadline_clock``, its
        clock) runs short ranks the first ones it can pay for, the vertices
        first, and none if it cannot pay for one (then ``vertex``); either
        way the cycle is marked for DEADLINE_FALLBACK."""
        A, B, K_lq, K_ml, P_lq, dx, rows_u = self._cycle_model
        c = self.config
        N, nx, nu, n = c.horizon, self.nx, self.nu, self.n_params
        cand = self._grid
        per = rollout_candidate_ns(nx, nu, N)
        late = c.deadline_clock and _clock() - self._t_cycle > c.deadline_us * 1e3
        # the setup (A - B K_LQ) is budgeted as ROLLOUT_SETUP candidates
        can = max(self._budget_ns, 0) // per - ROLLOUT_SETUP
        paid = 0 if late or can < 1 else int(min(len(cand), can))
        if paid < len(cand):
            self._deadline_hit = True
        self._budget_ns -= (paid + ROLLOUT_SETUP) * per if paid else 0
        cand = cand[:paid]
        tail = dx if n == 1 or self._tail is None else self._tail
        lo, hi = self._lo[:rows_u].reshape(N, nu), self._hi[:rows_u].reshape(N, nu)
        k = (
            rollout.rank(rollout.rollout_costs(A, B, c.Q, c.R, P_lq, K_lq, K_ml, dx, tail, cand, lo, hi))
            if paid
            else -1
        )
        if k >= 0:
            self._soft_note = "; rollout" if paid == len(self._grid) else f"; rollout: {paid} of {len(self._grid)} paid"
        else:
            self._soft_note = "; rollout: " + ("no finite cost" if paid else "no budget") + ", pure candidate kept"
        return cand[k].copy() if k >= 0 else vertex

    def _infeasible(self, violation, cost):
        """The configured policy's choice when no candidate is feasible.

        SATURATE: the least-bad pure candidate (smallest worst predicted
        violation, ties within `TIE_VIOL` to the cheaper, as `cheapest`). SOFT: the slack QP's point, kept
        whenever it is finite, in the simplex and violates less than that
        candidate by more than `TIE_VIOL` (also when OSQP stopped early);
        otherwise the candidate.
        Either way `solver_status` says what the soft solve returned. The
        soft solve starts cold every time (see `SimplexQP.cold_start`).
        """
        viol = [violation(th) for th in self._vertices]
        least = min(viol) + TIE_VIOL
        vertex = cheapest([th for th, v in zip(self._vertices, viol) if v <= least], cost)
        if self.config.policy is InfeasibilityPolicy.ROLLOUT:
            return self._rollout(vertex)
        if self._soft is None:
            return vertex
        H, f, compact, G_q, lo_q, hi_q = self._qp_data
        soft = self._soft_small if compact else self._soft
        # From a defined point (zero, OSQP's first rho), not from the last soft
        # solve, which may be any earlier cycle: a solve the deadline cuts
        # then depends on this cycle's data alone (benchmarks/soft_history.py).
        soft.cold_start()
        sol = self._solve(soft, H, f, G_q, lo_q, hi_q)
        theta = self._project(sol.theta)
        # (by more than TIE_VIOL: a soft point at the vertex, as OSQP rounds
        # it, is the vertex, and the backends round it differently)
        if theta is not None and violation(theta) < violation(vertex) - TIE_VIOL:
            self._soft_note = f"; soft: {sol.status.name}"
            return theta
        self._soft_note = f"; soft: {sol.status.name}, pure candidate kept"
        return vertex


class LM(_Interpolating):
    """LQ interpolated with the mean-level solution (eq. 10-13):
    ``w = (1 - alpha) dx``, ``z = alpha dx``, 0 <= alpha <= 1.

    Parameters
    ----------
    config, arm, linalg, directory, backend
        As `robotmpc.control.Controller`.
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
        As `robotmpc.control.Controller`.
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
