"""The stress benchmark's fault injection: a sensor that misreads, and the watched controller.

`_FaultyPlant` is the arm's own plant whose measurement is NaN or a
30 rad/s jump at given periods; `_Watched` stands in for the controller
under test in the closed loop: it injects the absurd deviations and the
resets, times each call, replays every good input on a twin controller
(bit-for-bit agreement, or the controller was poisoned) and counts what it
sees. What is injected when, and the run around it: `robotmpc.bench.stress`.
"""

from __future__ import annotations

import time

import numpy as np

from ..control import PHASES, ControlStatus
from ..model.contract import InputError
from ..sim.plants import ModelPlant, PlantSpec

_clock = time.perf_counter_ns


class _FaultyPlant(ModelPlant):
    """The arm's own plant whose sensor misreads at given periods."""

    def __init__(self, arm, faults: dict):
        super().__init__(PlantSpec(), arm.params, arm=arm)
        self.faults, self.k = faults, 0

    def reset(self, u_initial=None):
        super().reset(u_initial=u_initial)
        self.k = 0

    def measure(self, x):
        kind = self.faults.get(self.k)
        self.k += 1
        if kind is None:
            return x
        y = np.array(x, dtype=float)
        y[1] = np.nan if kind == "nan_measurement" else y[1] + 30.0
        return y


class _Watched:
    """The controller under test, its twin, and the injections (see the module docstring)."""

    def __init__(self, main, twin, absurd_at: set, reset_at: set, counts: dict, times: list, by_backend: list):
        self.main, self.twin, self.config, self.name = main, twin, main.config, main.name
        self.absurd_at, self.reset_at, self.counts, self.times = absurd_at, reset_at, counts, times
        self.by_backend = by_backend
        self.k = 0
        self.poisoned = False  # the twin disagreed at least once this run
        self.backend = getattr(main, "backend", None)

    def reset(self):
        self.main.reset()
        self.twin.reset()
        self.k = 0

    def compute(self, dx, u_nominal=None, **kw):
        c, k = self.counts, self.k
        self.k += 1
        if k in self.reset_at:
            c["faults"]["reset"]["injected"] += 1
            self.main.reset()
            self.twin.reset()
            c["faults"]["reset"]["handled"] += 1
        if k in self.absurd_at:
            c["faults"]["absurd_deviation"]["injected"] += 1
            bad = (np.array([0.0, 1e200, 0.0, 0.0]), np.array([np.nan, 0.0, 0.0, 0.0]), ["0.1", 0, 0, 0])[k % 3]
            try:
                self.main.compute(bad, u_nominal, **kw)
            except InputError:
                c["faults"]["absurd_deviation"]["handled"] += 1
        t0 = _clock()
        res = self.main.compute(dx, u_nominal, **kw)
        ns = _clock() - t0
        self.times.append(ns)
        self.by_backend.append(ns)
        worst = c["worst"].get(self.config.policy.value)
        if worst is None or ns > worst["us"] * 1e3:
            c["worst"][self.config.policy.value] = {
                "us": ns / 1e3,
                "controller": self.name,
                "backend": self.backend,
                "horizon": self.config.horizon,
                "state_bounds": self.config.has_state_bounds,
                "status": res.status.value,
                "solver_status": res.solver_status,
                "qp_iterations": res.qp_iterations,
                "phases_us": {p: getattr(res.times, p) / 1e3 for p in PHASES},
            }
        ref = self.twin.compute(dx, u_nominal, **kw)
        c["cycles"] += 1
        if not np.isfinite(res.du).all():
            c["non_finite_commands"] += 1
        if not np.array_equal(res.du, ref.du):
            c["poisoned_cycles"] += 1
            self.poisoned = True
        if res.status is ControlStatus.DEADLINE_FALLBACK:
            c["deadline_fallbacks"] += 1
            by = c["deadline_fallbacks_by_policy"]
            by[self.config.policy.value] = by.get(self.config.policy.value, 0) + 1
        if self.name != "lq" and res.status in (ControlStatus.OPTIMAL_UNCONSTRAINED, ControlStatus.OPTIMAL_CONSTRAINED):
            u = np.asarray(u_nominal, dtype=float)[0] + res.du
            if np.any(np.abs(u) > self.config.u_max + self.config.osqp.constraint_tol):
                c["infeasible_claimed_feasible"] += 1
        return res
