"""Calling generated C from Python with preallocated buffers.

A `NativeFunction` wraps one flat entry point (``<symbol>_flat``, see
`robotmpc.codegen`): it owns one C-ordered float64 buffer per input and
output, computes their addresses once, and calls through ctypes with those
addresses. Loading an input is one copy; the foreign call passes plain ints.
"""

from __future__ import annotations

import ctypes

import numpy as np

_F64 = np.dtype(np.float64)

_ERRORS = {
    1: (ValueError, "input contains NaN or inf"),
    2: (FloatingPointError, "result is not finite (state far outside the model's range?)"),
    3: (RuntimeError, "generated function reported an error"),
}


class NativeFunction:
    """One flat C entry point with its preallocated input/output buffers."""

    __slots__ = ("name", "fn", "ins", "outs", "in_names", "addresses")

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

    def load(self, index: int, value) -> None:
        buf = self.ins[index]
        # Fast path for the common case (an ndarray of the right shape); the
        # explicit shape check keeps numpy broadcasting from accepting a
        # scalar or a (1,) array in place of a vector.
        if type(value) is not np.ndarray or value.dtype is not _F64 or value.shape != buf.shape:
            if np.iscomplexobj(value):
                raise ValueError(f"{self.name}: {self.in_names[index]} must be real, got a complex array")
            value = np.asarray(value, dtype=float)
            if value.shape != buf.shape:
                raise ValueError(
                    f"{self.name}: {self.in_names[index]} must have shape {buf.shape}, got {value.shape}"
                )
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
