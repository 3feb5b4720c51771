"""The C backend: one control cycle = one call into the generated cycle library.

`CCycle` loads ``libcycle_<hash>.so`` (`robotmpc.native.cycle_codegen`, built by
``make codegen`` for the paper's layout, or by
`robotmpc.native.cycle_codegen.build_cycle` for any other) through the manifest's
guard, creates one C context (allocated once, by C) and calls
``<prefix>_cycle`` over preallocated buffers: the per-cycle cost from Python
is one foreign call plus copying the inputs. The Python pipeline
(`robotmpc.control.base`, `.interpolation`) stays the readable reference;
``LQ/LM/LMT(..., backend="c")`` selects this one. What comes back is read by
`robotmpc.control.cycle_result`; what the last good cycle kept (its gains
and plan, for `Controller.gains` and `Controller.prediction`) by
``<prefix>_gains`` and ``<prefix>_plan``, only when asked.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from ..model import contract
from ..model.contract import InputError
from ..model.params import ArmParams
from ..native.cycle_header import ARRAYS, result_fields, settings_fields
from ..native.locate import load_or_build
from ..problem.settings import RolloutScope
from .cycle_result import (  # noqa: F401 (the C's codes, re-exported: robotmpc.control.backend reads them here)
    ERR_RICCATI,
    ERR_STEIN,
    ERRORS,
    OK,
    CycleError,
    ResultReader,
)
from .result import ControlResult, Prediction

CONTROLLER_IDS = {"lq": 0, "lm": 1, "lmt": 2, "mpc": 3}

_F64 = np.dtype(np.float64)
_CTYPES = {"int32_t": ctypes.c_int32, "int64_t": ctypes.c_int64, "double": ctypes.c_double}


def _ctypes_fields(fields):
    return [(name, _CTYPES[ctype] * count if name in ARRAYS else _CTYPES[ctype]) for name, ctype, count, _ in fields]


def _structs(nx: int, nu: int):
    class Settings(ctypes.Structure):
        _fields_ = _ctypes_fields(settings_fields(nx, nu))

    class Result(ctypes.Structure):
        _fields_ = _ctypes_fields(result_fields(nx, nu))

    return Settings, Result


class CCycle(ResultReader):
    """One C context of the generated cycle for an arm, a layout and a controller.

    Parameters
    ----------
    params : ArmParams or Robot
        The controller's arm (its cycle library must be built).
    controller : {"lq", "lm", "lmt", "mpc"}
        The controller the context runs.
    config : ControllerConfig
        Its layout (horizon, state bounds, policy, OSQP settings) selects the
        library; Q, R, u_max, ml_factor, the state bounds and the tolerances
        are copied into the context.
    directory : path, optional
        Generated-code directory.

    Raises
    ------
    GeneratedCodeError
        If the cycle library is missing, stale or foreign.
    ValueError
        If the C side refuses the settings (the message names the field).
    """

    def __init__(
        self, params: ArmParams, controller: str, config, directory: str | Path | None = None, build: str = "auto"
    ):
        from ..native.cycle_codegen import build_cycle, cycle_parameters, cycle_prefix, layout, layout_config

        if controller not in CONTROLLER_IDS:
            raise ValueError(f"controller must be one of {sorted(CONTROLLER_IDS)}, got {controller!r}")
        prefix = cycle_prefix(params, config, controller)
        parameters = cycle_parameters(params, config, controller)
        # First-use builds cover the layouts `robotmpc codegen` builds (the paper's, with each
        # policy), for any arm; another layout is built on request (build_cycle), not at start-up.
        lay = parameters["layout"]
        cfg = type(config)
        defaults = [cfg(policy="saturate"), cfg(policy="soft")]
        defaults += [cfg(policy="rollout", rollout_scope=s) for s in ("infeasible", "constrained")]
        built_by_default = lay in [layout(d, controller) for d in defaults]
        if config.nu != getattr(params, "nq", 2):
            raise InputError("config", f"is for {config.nu} joints, the arm has {getattr(params, 'nq', 2)}")
        nu_arm = getattr(params, "nq", 2)
        builder = (lambda d, cc: build_cycle(params, layout_config(lay, nu_arm), d, cc)) if built_by_default else None
        lib, entry = load_or_build(
            prefix,
            "cycle",
            parameters,
            Path(directory) if directory is not None else None,
            build,
            builder,
            f"the control cycle in C ({controller}, {lay['policy']} policy)",
        )
        self._lib = lib
        self.prefix = prefix
        self.library = Path(lib._name)
        nx, nu = entry["sizes"]["nx"], entry["sizes"]["nu"]
        self.nx, self.nu, self.horizon = nx, nu, config.horizon
        self.controller = controller
        self._ranked = config.rollout_scope is RolloutScope.CONSTRAINED
        Settings, Result = _structs(nx, nu)
        v = ctypes.c_void_p
        fns = {
            "create": ([ctypes.POINTER(Settings), ctypes.POINTER(v), ctypes.POINTER(ctypes.c_int32)], ctypes.c_int),
            "destroy": ([v], None),
            "reset": ([v], None),
            "cycle": ([v] * 7, ctypes.c_int),
            "cycle_model": ([v] * 7, ctypes.c_int),
            "tail": ([v, v], ctypes.c_int),
            "set_tail": ([v, v], ctypes.c_int),
            "warm_p": ([v, v], ctypes.c_int),
            "set_warm_p": ([v, v], ctypes.c_int),
            "gains": ([v, v, v], ctypes.c_int),
            "plan": ([v, ctypes.c_int32, v, v, v, v], ctypes.c_int),
        }
        for name, (argtypes, restype) in fns.items():
            f = getattr(lib, f"{prefix}_{name}")
            f.argtypes, f.restype = argtypes, restype
            setattr(self, f"_{name}", f)
        s = Settings()
        s.controller = CONTROLLER_IDS[controller]
        s.Q[:] = np.ascontiguousarray(config.Q, dtype=float).ravel().tolist()
        s.R[:] = np.ascontiguousarray(config.R, dtype=float).ravel().tolist()
        s.u_max[:] = np.asarray(config.u_max, dtype=float).tolist()
        if config.has_state_bounds:
            s.x_min[:] = np.asarray(config.x_min, dtype=float).tolist()
            s.x_max[:] = np.asarray(config.x_max, dtype=float).tolist()
        s.ml_factor = float(config.ml_factor)
        s.riccati_tol = float(config.riccati_tol)
        s.simplex_tol = float(config.osqp.simplex_tol)
        s.constraint_tol = float(config.osqp.constraint_tol)
        # The input contract's bounds (robotmpc.model.contract), checked by the C with the finiteness.
        s.state_bound[:] = contract.state_bound(nu).tolist()
        s.deviation_bound[:] = contract.deviation_bound(nu).tolist()
        s.torque_bound = contract.TORQUE_BOUND
        s.model_bound = contract.MODEL_BOUND
        s.deadline_us = float(config.deadline_us)
        s.deadline_clock = 1 if config.deadline_clock else 0
        self._bounds = {
            "dx": contract.deviation_bound(nu),
            "x": contract.state_bound(nu),
            "x_nominal": contract.state_bound(nu),
            "u_prev": contract.TORQUE_BOUND,
            "u_nominal": contract.TORQUE_BOUND,
            "A": contract.MODEL_BOUND,
            "B": contract.MODEL_BOUND,
        }
        ctx, err = ctypes.c_void_p(), ctypes.c_int32(0)
        code = self._create(ctypes.byref(s), ctypes.byref(ctx), ctypes.byref(err))
        if code != OK:
            raise ValueError(f"the C cycle refused the {controller} settings: {ERRORS.get(err.value, err.value)}")
        self._ctx = ctx
        # Preallocated buffers and their addresses: one copy in, one call.
        self._dx, self._x, self._u_prev = np.zeros(nx), np.zeros(nx), np.zeros(nu)
        self._A, self._B = np.zeros((nx, nx)), np.zeros((nx, nu))
        # The windows as the library's horizon sizes them. LQ's library has the
        # default layout whatever config.horizon says (LQ reads no horizon):
        # a window of another length is checked here, and only its first row
        # (the command's total torque) goes to the C, the rest zeros.
        self._U = np.zeros((lay["horizon"], nu))
        self._X = np.zeros((lay["horizon"], nx))
        self._window_in_python = controller == "lq" and config.horizon != lay["horizon"]
        self._tail_buf = np.zeros(nx)
        self._warm_buf = np.zeros((nx, nx))
        self._result = Result()
        self._du = np.ctypeslib.as_array(self._result.du)  # a view of the result's du
        self._u = np.ctypeslib.as_array(self._result.u)  # and of the clipped torque it implies
        r = ctypes.addressof(self._result)
        # The call's arguments, one tuple per (u_nominal given, x_nominal given):
        # a window not given is passed as NULL, which the C refuses where it
        # reads it (RMPC_BAD_MISSING) and allows elsewhere.
        front = (ctx.value, self._dx.ctypes.data)
        ends = {
            (u_given, x_given): (
                self._U.ctypes.data if u_given else None,
                self._X.ctypes.data if x_given else None,
                r,
            )
            for u_given in (False, True)
            for x_given in (False, True)
        }
        linearised = (self._x.ctypes.data, self._u_prev.ctypes.data)
        given = (self._A.ctypes.data, self._B.ctypes.data)
        self._args = {k: front + linearised + end for k, end in ends.items()}
        self._model_args = {k: front + given + end for k, end in ends.items()}
        self._solver_names: dict[tuple, str] = {}

    def __del__(self):
        ctx = getattr(self, "_ctx", None)
        if ctx is not None and ctx.value:
            self._destroy(ctx)
            self._ctx = None

    def reset(self) -> None:
        """Forget the plan and the QP solver state: as freshly created."""
        self._reset(self._ctx)

    @property
    def tail(self) -> np.ndarray | None:
        """LMT's tail (nx,), or None when there is none."""
        if self._tail(self._ctx, self._tail_buf.ctypes.data):
            return self._tail_buf.copy()
        return None

    @tail.setter
    def tail(self, value) -> None:
        if value is None:
            self._set_tail(self._ctx, None)
            return
        buf = self._tail_buf
        buf[...] = contract.real_array("tail", value, (self.nx,))
        if self._set_tail(self._ctx, buf.ctypes.data) != OK:
            raise InputError("tail", "contains NaN or inf")

    @property
    def warm_p(self) -> np.ndarray | None:
        """The LQ gain's warm start, the last cycle's P_LQ (nx, nx), or None."""
        if self._warm_p(self._ctx, self._warm_buf.ctypes.data):
            return self._warm_buf.copy()
        return None

    @warm_p.setter
    def warm_p(self, value) -> None:
        if value is None:
            self._set_warm_p(self._ctx, None)
            return
        buf = self._warm_buf
        buf[...] = contract.real_array("P", value, (self.nx, self.nx))
        if self._set_warm_p(self._ctx, buf.ctypes.data) != OK:
            raise InputError("P", "contains NaN or inf")

    def gains(self) -> tuple[np.ndarray, np.ndarray | None] | None:
        """The last good cycle's (K_LQ, K_ML or None), or None before the first
        (``<prefix>_gains``)."""
        K_lq, K_ml = np.empty((self.nu, self.nx)), np.empty((self.nu, self.nx))
        got = self._gains(self._ctx, K_lq.ctypes.data, K_ml.ctypes.data)
        return None if got == 0 else (K_lq, K_ml if got == 2 else None)

    def prediction(self, steps: int) -> Prediction | None:
        """The last good cycle's plan over ``steps`` periods, or None when it has
        none (``<prefix>_plan``: before the first cycle, an MPC QP not solved)."""
        du, x = np.empty((steps, self.nu)), np.empty((steps + 1, self.nx))
        w, z = np.empty(self.nx), np.empty(self.nx)
        got = self._plan(self._ctx, steps, du.ctypes.data, x.ctypes.data, w.ctypes.data, z.ctypes.data)
        if got < 0:
            raise ValueError(f"the C cycle has no plan of {steps} steps (its horizon: {self.horizon})")
        if got == 0:
            return None
        return Prediction(du, x) if self.controller == "mpc" else Prediction(du, x, w, z)

    def _load(self, name, buf, value) -> None:
        if type(value) is np.ndarray and value.dtype is _F64 and value.shape == buf.shape:
            buf[...] = value  # the common case, without the conversions below (they cost microseconds)
            return
        # Kinds and shapes by the contract; finiteness and magnitudes by the C.
        buf[...] = contract.real_array(name, value, buf.shape)

    def _window(self, u_nominal, x_nominal) -> tuple[bool, bool]:
        """The window loaded, and which of its arrays were given (the C checks
        each one given whole, and refuses a missing one it reads)."""
        if self._window_in_python:
            if u_nominal is not None:
                shape = (self.horizon, self.nu)
                self._U[0] = contract.real_array("u_nominal", u_nominal, shape, self._bounds["u_nominal"])[0]
            if x_nominal is not None:
                contract.real_array("x_nominal", x_nominal, (self.horizon, self.nx), self._bounds["x_nominal"])
            return u_nominal is not None, False
        if u_nominal is not None:
            self._load("u_nominal", self._U, u_nominal)
        if x_nominal is not None:
            self._load("x_nominal", self._X, x_nominal)
        return u_nominal is not None, x_nominal is not None

    def cycle(self, dx, x, u_prev, u_nominal=None, x_nominal=None) -> ControlResult:
        """One C cycle linearised at (x, u_prev) (shapes as `Controller.compute`);
        NaN/inf are refused by the C with the argument named (ValueError)."""
        self._load("dx", self._dx, dx)
        self._load("x", self._x, x)
        self._load("u_prev", self._u_prev, u_prev)
        return self._answer(self._cycle(*self._args[self._window(u_nominal, x_nominal)]))

    def cycle_model(self, dx, A, B, u_nominal=None, x_nominal=None) -> ControlResult:
        """One C cycle on the given discrete model (A (nx, nx), B (nx, nu))."""
        self._load("dx", self._dx, dx)
        self._load("A", self._A, A)
        self._load("B", self._B, B)
        return self._answer(self._cycle_model(*self._model_args[self._window(u_nominal, x_nominal)]))
