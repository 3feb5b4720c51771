"""Reading a C cycle's answer: the result struct as a `ControlResult`, a
refusal as the contract's `InputError`, the C's error codes and OSQP's
statuses as the Python pipeline words them.

`robotmpc.control.cycle_c.CCycle` loads the library and makes the call;
this is what it does with what comes back (`ResultReader`, mixed into it),
and the C header's enums (``<prefix>_cycle.h``, `robotmpc.native.cycle_header`)
as Python constants.
"""

from __future__ import annotations

import osqp

from ..model import contract
from ..model.contract import InputError
from ..problem.layout import rollout_grid
from .result import DEADLINE_PHASES, GAINS_PATHS, ControlResult, ControlStatus, deadline_note, fast_result, fast_times

# rmpc_code, rmpc_arg, rmpc_error, rmpc_status (the C header's enums)
OK, BAD_INPUT, RECOVERED, INTERNAL_ERROR = 0, 1, 2, 3
ARGUMENTS = {
    1: "context",
    2: "settings",
    3: "dx",
    4: "x",
    5: "u_prev",
    6: "u_nominal",
    7: "x_nominal",
    8: "A",
    9: "B",
    10: "tail",
}
ERRORS = {
    1: "the linearisation is not finite (state far outside the model's range?)",
    2: "the Riccati solver did not converge",
    3: "the computed command is not finite",
    4: "the cost matrix's Stein solver did not converge",
    5: "the horizon prediction is not finite",
    10: "Q must be finite and symmetric",
    11: "R must be finite, symmetric and positive definite (each Cholesky pivot >= max(1e-6, max R_ii / 1e8) / 2)",
    12: "u_max must be finite and positive",
    13: "a controller this library does not run (the MPC peer has no state bounds)",
    14: "riccati_tol, simplex_tol and constraint_tol must be finite and positive",
    15: "ml_factor must be finite and >= 1",
    16: "x_min, x_max must be free of NaN with x_min < x_max",
    17: "the input bounds must be finite and positive",
    18: "deadline_us must be finite and >= 150, deadline_clock 0 or 1",
    20: "out of memory",
}
BAD_NOT_FINITE, BAD_OUT_OF_BOUNDS, BAD_MISSING = 1, 2, 3  # rmpc_bad_reason
STATUSES = [
    ControlStatus.OPTIMAL_UNCONSTRAINED,
    ControlStatus.OPTIMAL_CONSTRAINED,
    ControlStatus.INFEASIBLE_RECOVERED,
    ControlStatus.SOLVER_FAILED_RECOVERED,
    ControlStatus.DEADLINE_FALLBACK,
    ControlStatus.ROLLOUT_RANKED,
]
SOLVER_NOT_RUN, SOLVER_ERROR = -1, -2
ERR_MODEL, ERR_RICCATI, ERR_COMMAND, ERR_STEIN, ERR_PREDICTION = 1, 2, 3, 4, 5  # rmpc_error


class CycleError(RuntimeError):
    """The C cycle returned no valid command (``RMPC_INTERNAL_ERROR``);
    ``error`` is the C side's rmpc_error."""

    def __init__(self, error: int, message: str):
        super().__init__(message)
        self.error = error


def _status_name(value: int) -> str:
    if value == SOLVER_ERROR:
        return "error (OSQP rejected the data; its instance was reset)"
    return osqp.SolverStatus(value).name


class ResultReader:
    """`robotmpc.control.cycle_c.CCycle`'s reading of the C result struct
    (``self._result``, its ``du`` and ``u`` views, the input buffers named
    by a refusal, ``self._bounds``, ``self.controller``, ``self._ranked``)."""

    def _answer(self, code: int) -> ControlResult:
        r = self._result
        if code == BAD_INPUT:
            self._refused(r)
        if code == INTERNAL_ERROR:
            raise CycleError(r.error, f"C cycle: {ERRORS.get(r.error, r.error)}")
        key = (
            r.solver_status,
            r.soft_status,
            r.soft_kept_candidate,
            r.status,
            r.rollout_ranked,
            r.rollout_kept_candidate,
            r.deadline_phase,
        )
        solver = self._solver_names.get(key)
        if solver is None:
            solver = self._solver_names[key] = self._solver_name(*key)
        ns = r.ns
        u = self._u.copy()
        if self.controller == "lq" and not all(v == v for v in u.tolist()):
            u = None  # no valid first row given: the Python side says why, if one was given
        return fast_result(
            self._du.copy(),
            r.alpha,
            r.beta,
            STATUSES[r.status],
            r.cost,
            r.max_violation,
            solver,
            r.qp_iterations,
            fast_times(ns[0], ns[1], ns[2], ns[3], ns[4]),
            u,
            GAINS_PATHS[r.gains_path],
            r.newton_steps,
            DEADLINE_PHASES[r.deadline_phase],
        )

    def _refused(self, r) -> None:
        """The InputError the C's refusal stands for, worded as the contract's."""
        name = ARGUMENTS.get(r.bad_argument, str(r.bad_argument))
        if r.bad_reason == BAD_OUT_OF_BOUNDS:
            buf = {
                "dx": self._dx,
                "x": self._x,
                "u_prev": self._u_prev,
                "u_nominal": self._U,
                "x_nominal": self._X,
                "A": self._A,
                "B": self._B,
            }[name]
            contract.real_array(name, buf, buf.shape, self._bounds[name])  # raises, naming the element and bound
        if r.bad_reason == BAD_NOT_FINITE:
            raise InputError(name, "contains NaN or inf")
        if r.bad_reason == BAD_MISSING and name == "u_nominal":
            raise InputError(name, f"({self.horizon}, {self.nu}) is needed by {self.controller.upper()}")
        if r.bad_reason == BAD_MISSING and name == "x_nominal":
            raise InputError(name, f"({self.horizon}, {self.nx}) is needed when state bounds are configured")
        raise InputError(name, "was refused by the C cycle")

    def _solver_name(
        self, solver_status: int, soft_status: int, kept: int, status: int, ranked: int, rollout_kept: int, phase: int
    ) -> str:
        """The result's ``solver_status`` text, worded as the Python pipeline's
        (cached per combination by `_answer`)."""
        if solver_status == SOLVER_NOT_RUN:
            if phase and DEADLINE_PHASES[phase] != "qp":
                solver = deadline_note(DEADLINE_PHASES[phase])
            elif status == 0 or self.controller == "lq":
                solver = "not-run"
            elif self._ranked:
                solver = "not-run (ranked by rollout)"
            else:
                solver = "not-run (a row is infeasible on the whole simplex)"
        else:
            solver = _status_name(solver_status)
        if soft_status != SOLVER_NOT_RUN:
            solver += f"; soft: {_status_name(soft_status)}" + (", pure candidate kept" if kept else "")
        if ranked >= 0:
            total = len(rollout_grid({"lm": 1, "lmt": 2}[self.controller]))
            if rollout_kept:
                solver += "; rollout: " + ("no finite cost" if ranked else "no budget") + ", pure candidate kept"
            else:
                solver += "; rollout" if ranked == total else f"; rollout: {ranked} of {total} paid"
        return solver

    @property
    def last(self):
        """The raw C result of the last cycle (live_rows, qp_instance, ...)."""
        return self._result
