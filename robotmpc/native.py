"""Calling generated C from Python with preallocated buffers.

A `NativeFunction` wraps one flat entry point (``<symbol>_flat``, see
`robotmpc.codegen`): it owns one C-ordered float64 buffer per input and
output, computes their addresses once, and calls through ctypes with those
addresses. Loading an input is one copy; the foreign call passes plain ints.
"""

from __future__ import annotations

import ctypes

import numpy as np

from . import contract

_F64 = np.dtype(np.float64)

# The input contract's bound per input name of the arm's functions (robotmpc.contract).
BOUNDS = {
    "x": contract.STATE_BOUND,
    "u": contract.TORQUE_BOUND,
    "q": contract.ANGLE_BOUND,
    "dq": contract.RATE_BOUND,
    "ddq": contract.ACCEL_BOUND,
}

_ERRORS = {
    1: (ValueError, "input contains NaN or inf"),
    2: (FloatingPointError, "result is not finite (state far outside the model's range?)"),
    3: (RuntimeError, "generated function reported an error"),
}


class NativeFunction:
    """One flat C entry point with its preallocated input/output buffers."""

    __slots__ = ("name", "fn", "ins", "outs", "in_names", "addresses", "bounds")

    def __init__(self, lib, spec: dict, name: str):
        self.name = name
        self.fn = getattr(lib, spec["flat_symbol"])
        shapes_in = [tuple(s) for _, s in spec["inputs"]]
        self.in_names = [n for n, _ in spec["inputs"]]
        self.ins = [np.zeros(s) for s in shapes_in]
        self.outs = [np.zeros(tuple(s)) for _, s in spec["outputs"]]
        self.fn.argtypes = [ctypes.c_void_p] * (len(self.ins) + len(self.outs))
        self.fn.restype = ctypes.c_int
        self.addresses = [a.ctypes.data for a in self.ins + self.outs]
        # Per input, its bound repeated per element (a plain list: checked in
        # Python at ~0.1 us per element, cheaper than numpy's reductions).
        self.bounds = [
            np.broadcast_to(BOUNDS[n], buf.shape).ravel().tolist() if n in BOUNDS else None
            for n, buf in zip(self.in_names, self.ins)
        ]

    def load(self, index: int, value) -> None:
        """Copy input ``index`` into its buffer after the input contract's
        checks (`robotmpc.contract`: kind, shape, finite, bounded)."""
        buf = self.ins[index]
        # Fast path for the common case (an ndarray of the right shape); the
        # explicit shape check keeps numpy broadcasting from accepting a
        # scalar or a (1,) array in place of a vector.
        if type(value) is not np.ndarray or value.dtype is not _F64 or value.shape != buf.shape:
            value = contract.real_array(self.in_names[index], value, buf.shape)
        bounds = self.bounds[index]
        if bounds is not None:
            for v, b in zip(value.tolist() if value.ndim == 1 else value.ravel().tolist(), bounds):
                if not -b <= v <= b:  # also NaN
                    contract.real_array(self.in_names[index], value, buf.shape, BOUNDS[self.in_names[index]])
        buf[...] = value

    def call(self) -> None:
        rc = self.fn(*self.addresses)
        if rc:
            exc, msg = _ERRORS.get(rc, (RuntimeError, f"unknown error code {rc}"))
            raise exc(f"{self.name}: {msg}")


def deliver(buf: np.ndarray, out: np.ndarray | None) -> np.ndarray:
    if out is None:
        return buf.copy()
    if type(out) is not np.ndarray or out.shape != buf.shape or out.dtype is not _F64:
        raise ValueError(f"out must be a float64 ndarray of shape {buf.shape}, got {out!r:.60}")
    out[...] = buf
    return out
