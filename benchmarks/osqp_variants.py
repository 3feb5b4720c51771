"""The OSQP settings variants benchmarks/osqp_settings.py replays: their names and values,
how they split into what `OSQPSettings` exposes and what it does not, and the `SimplexQP`
local to the benchmark that passes the others to OSQP's setup (the project is not changed).
"""

from __future__ import annotations

import dataclasses

import osqp

from robotmpc.problem.qp import RHO0, SimplexQP
from robotmpc.problem.settings import OSQPSettings

# The variants: OSQP setting name -> value ({} is the project's defaults). Where OSQPSettings has
# a field of that name (OSQP's "polishing" is its "polish") it is set by dataclasses.replace.
RHOS = (0.01, 0.1, 1.0, 10.0)
VARIANTS = (
    [("defaults", {})]
    + [(f"rho={r:g}", {"rho": r}) for r in RHOS]
    + [(f"rho={r:g} adaptive_rho=off", {"rho": r, "adaptive_rho": 0}) for r in RHOS]
    + [(f"alpha={a:g}", {"alpha": a}) for a in (1.0, 1.6)]
    + [("check_termination=1", {"check_termination": 1})]
)
FIELD_OF = {"polishing": "polish"}  # OSQP's name -> OSQPSettings'


def split_settings(changes: dict) -> tuple[dict, dict]:
    """(the OSQPSettings fields to replace, the OSQP settings OSQPSettings does not expose)."""
    fields = {f.name for f in dataclasses.fields(OSQPSettings)}
    exposed, extra = {}, {}
    for key, value in changes.items():
        name = FIELD_OF.get(key, key)
        (exposed if name in fields else extra)[name if name in fields else key] = value
    return exposed, extra


class TunedQP(SimplexQP):
    """`SimplexQP` set up with extra OSQP settings (those OSQPSettings does not expose).

    `rebuild` sets the instance up as `SimplexQP.rebuild` does (the same
    call, checked by the variants equal to the defaults) plus ``extra``;
    ``rho`` replaces `RHO0` there and in `cold_start`.
    """

    def __init__(self, n, rows, settings, extra: dict):
        self._extra = dict(extra)
        super().__init__(n, rows, settings)

    def rebuild(self) -> None:
        super().rebuild()  # the initial data back, the cap reset
        s = self._settings
        kwargs = dict(
            verbose=False,
            eps_abs=s.eps_abs,
            eps_rel=s.eps_rel,
            max_iter=s.max_iter,
            polishing=s.polish,
            warm_starting=True,
            rho=RHO0,
        )
        kwargs.update(self._extra)
        self.solver = osqp.OSQP()
        self.solver.setup(self._P, self._q, self._A, self._l, self._u, **kwargs)

    def cold_start(self) -> None:
        super().cold_start()
        if "rho" in self._extra:
            self.solver.update_settings(rho=self._extra["rho"])
