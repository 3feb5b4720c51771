"""What LM and LMT do with the (alpha, beta) QP: one solve within the deadline, its checks, the recovery, the infeasibility policies.

The Python reference of the C cycle's ``csrc/answer.c`` and ``csrc/rollout.c``:

* `Answer._solve`: one OSQP call capped at the iterations the cycle's
  deadline budget still pays for.
* `Answer._accept`: OSQP's answer projected onto the simplex and checked
  against every horizon row; one tighter re-solve when polishing failed;
  otherwise the cheapest feasible point that can be certified (`cheapest`,
  `toward_feasible`).
* `Answer._infeasible`: the configured `InfeasibilityPolicy` when no point
  is feasible (saturate, soft, rollout: `robotmpc.control.rollout`).

`Answer` is a mixin of `robotmpc.control.interpolation._Interpolating`,
which sets the cycle's data it reads (``_qp_data``, ``_cycle_model``, the
rows, the budget) before calling it.
"""

from __future__ import annotations

import numpy as np

from ..problem.layout import ROLLOUT_SETUP, TIE_REL, TIE_VIOL, rollout_candidate_ns
from ..problem.qp import MIN_ITER, QPSolution, Status
from ..problem.settings import InfeasibilityPolicy
from . import rollout
from .base import _clock
from .result import ControlStatus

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


class Answer:
    """The QP's solve, checks, recovery and infeasibility policies (see the module)."""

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
