"""The C backend: one control cycle = one call into the generated cycle library.

`CCycle` loads ``libcycle_<hash>.so`` (`robotmpc.cycle_codegen`, built by
``make codegen``) through the manifest's guard, creates one C context
(allocated once, by C) and calls ``<prefix>_cycle`` over preallocated
buffers: the per-cycle cost from Python is one foreign call plus copying
the inputs. The Python pipeline (`robotmpc.controllers.base`) stays the
readable reference; `LQ(..., backend="c")` selects this one.

So far the C cycle runs LQ (issue 10, step 1); LM and LMT follow.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np

from ..manifest import load_library
from ..params import ArmParams
from .result import ControlResult, ControlStatus, PhaseTimes

# rmpc_code, rmpc_arg, rmpc_error, rmpc_status (the C header's enums)
OK, BAD_INPUT, RECOVERED, INTERNAL_ERROR = 0, 1, 2, 3
ARGUMENTS = {1: "context", 2: "settings", 3: "dx", 4: "x", 5: "u_prev", 6: "u_nominal", 7: "x_nominal"}
ERRORS = {1: "the linearisation is not finite (state far outside the model's range?)",
          2: "the Riccati solver did not converge", 3: "the computed command is not finite",
          10: "Q must be finite and symmetric", 11: "R must be finite, symmetric and positive definite",
          12: "u_max must be finite and positive", 13: "this controller has no C cycle yet",
          14: "riccati_tol must be finite and positive", 20: "out of memory"}
STATUSES = [ControlStatus.OPTIMAL_UNCONSTRAINED, ControlStatus.OPTIMAL_CONSTRAINED,
            ControlStatus.INFEASIBLE_RECOVERED, ControlStatus.SOLVER_FAILED_RECOVERED]
CONTROLLER_IDS = {"lq": 0, "lm": 1, "lmt": 2}


ERR_MODEL, ERR_RICCATI, ERR_COMMAND = 1, 2, 3


class CycleError(RuntimeError):
    """The C cycle returned no valid command (``RMPC_INTERNAL_ERROR``);
    ``error`` is the C side's rmpc_error."""

    def __init__(self, error: int, message: str):
        super().__init__(message)
        self.error = error


def _structs(nx: int, nu: int):
    class Settings(ctypes.Structure):
        _fields_ = [("controller", ctypes.c_int32), ("Q", ctypes.c_double * (nx * nx)),
                    ("R", ctypes.c_double * (nu * nu)), ("u_max", ctypes.c_double * nu),
                    ("riccati_tol", ctypes.c_double)]

    class Result(ctypes.Structure):
        _fields_ = [("du", ctypes.c_double * nu), ("alpha", ctypes.c_double), ("beta", ctypes.c_double),
                    ("status", ctypes.c_int32), ("error", ctypes.c_int32), ("bad_argument", ctypes.c_int32),
                    ("solver_status", ctypes.c_int32), ("qp_iterations", ctypes.c_int32),
                    ("reserved", ctypes.c_int32), ("cost", ctypes.c_double), ("max_violation", ctypes.c_double),
                    ("ns", ctypes.c_int64 * 5)]

    return Settings, Result


class CCycle:
    """One C context of the generated cycle for an arm and a controller.

    Parameters
    ----------
    params : ArmParams
        The controller's arm (its cycle library must be built).
    controller : {"lq"}
        The controller the context runs.
    config : ControllerConfig
        Q, R, u_max and riccati_tol are copied into the context.
    directory : path, optional
        Generated-code directory.

    Raises
    ------
    GeneratedCodeError
        If the cycle library is missing, stale or foreign.
    ValueError
        If the C side refuses the settings (the message names the field).
    """

    def __init__(self, params: ArmParams, controller: str, config, directory: str | Path | None = None):
        from ..cycle_codegen import cycle_parameters, cycle_prefix

        prefix = cycle_prefix(params)
        lib, entry = load_library(prefix, "cycle", cycle_parameters(params),
                                  Path(directory) if directory is not None else None)
        self._lib = lib
        nx, nu = entry["sizes"]["nx"], entry["sizes"]["nu"]
        self.nx, self.nu, self.horizon = nx, nu, config.horizon
        Settings, Result = _structs(nx, nu)
        self._create = getattr(lib, f"{prefix}_create")
        self._create.argtypes = [ctypes.POINTER(Settings), ctypes.POINTER(ctypes.c_void_p),
                                 ctypes.POINTER(ctypes.c_int32)]
        self._create.restype = ctypes.c_int
        self._destroy = getattr(lib, f"{prefix}_destroy")
        self._destroy.argtypes = [ctypes.c_void_p]
        self._destroy.restype = None
        self._reset = getattr(lib, f"{prefix}_reset")
        self._reset.argtypes = [ctypes.c_void_p]
        self._reset.restype = None
        self._cycle = getattr(lib, f"{prefix}_cycle")
        self._cycle.argtypes = [ctypes.c_void_p] * 7
        self._cycle.restype = ctypes.c_int
        if controller not in CONTROLLER_IDS:
            raise ValueError(f"controller must be one of {sorted(CONTROLLER_IDS)}, got {controller!r}")
        s = Settings()
        s.controller = CONTROLLER_IDS[controller]
        s.Q[:] = np.ascontiguousarray(config.Q, dtype=float).ravel().tolist()
        s.R[:] = np.ascontiguousarray(config.R, dtype=float).ravel().tolist()
        s.u_max[:] = np.asarray(config.u_max, dtype=float).tolist()
        s.riccati_tol = float(config.riccati_tol)
        ctx, err = ctypes.c_void_p(), ctypes.c_int32(0)
        code = self._create(ctypes.byref(s), ctypes.byref(ctx), ctypes.byref(err))
        if code != OK:
            raise ValueError(f"the C cycle refused the {controller} settings: {ERRORS.get(err.value, err.value)}")
        self._ctx = ctx
        # Preallocated buffers and their addresses: one copy in, one call.
        self._dx, self._x, self._u_prev = np.zeros(nx), np.zeros(nx), np.zeros(nu)
        self._U = np.zeros((config.horizon, nu))
        self._X = np.zeros((config.horizon, nx))
        self._result = Result()
        self._args = [ctx.value, self._dx.ctypes.data, self._x.ctypes.data, self._u_prev.ctypes.data,
                      self._U.ctypes.data, self._X.ctypes.data, ctypes.addressof(self._result)]

    def __del__(self):
        ctx = getattr(self, "_ctx", None)
        if ctx is not None and ctx.value:
            self._destroy(ctx)
            self._ctx = None

    def reset(self) -> None:
        self._reset(self._ctx)

    def cycle(self, dx, x, u_prev, u_nominal=None, x_nominal=None) -> ControlResult:
        """One C cycle (shapes as `Controller.compute`); NaN/inf are refused
        by the C with the argument named (ValueError)."""
        for name, buf, value in (("dx", self._dx, dx), ("x", self._x, x), ("u_prev", self._u_prev, u_prev)):
            if np.iscomplexobj(value):
                raise ValueError(f"{name} must be real, got a complex array")
            v = np.asarray(value, dtype=float)
            if v.shape != buf.shape:
                raise ValueError(f"{name} must have shape {buf.shape}, got {v.shape}")
            buf[...] = v
        args = self._args
        if u_nominal is not None:
            self._U[...] = u_nominal
        if x_nominal is not None:
            self._X[...] = x_nominal
        code = self._cycle(*args)
        r = self._result
        if code == BAD_INPUT:
            name = ARGUMENTS.get(r.bad_argument, r.bad_argument)
            raise ValueError(f"{name} contains NaN or inf" if name in ("dx", "x", "u_prev", "u_nominal", "x_nominal")
                             else f"bad {name}")
        if code == INTERNAL_ERROR:
            raise CycleError(r.error, f"C cycle: {ERRORS.get(r.error, r.error)}")
        ns = r.ns
        return ControlResult(np.array(r.du[:]), r.alpha, r.beta, STATUSES[r.status], r.cost,
                             r.max_violation if not math.isnan(r.max_violation) else float("nan"),
                             "not-run" if r.solver_status < 0 else str(r.solver_status), r.qp_iterations,
                             PhaseTimes(ns[0], ns[1], ns[2], ns[3], ns[4]))
