"""The compiled two-link arm, called from Python in microseconds.

`Arm` loads the shared object generated for its `ArmParams` (see
`robotmpc.codegen`) and calls the flat C entry points through ctypes with
preallocated buffers: inputs are copied into fixed arrays whose addresses are
computed once, so a call costs one copy, one foreign call and (unless
``out=`` is given) one array copy for the result.

Finiteness of inputs and outputs is checked in C (see the generated
``*_api.c``); shapes are checked here.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from .codegen import EXPOSED_ARM_FUNCTIONS, arm_prefix, load_library
from .params import ArmParams

_ERRORS = {
    1: (ValueError, "input contains NaN or inf"),
    2: (FloatingPointError, "result is not finite (state far outside the model's range?)"),
    3: (RuntimeError, "generated function reported an error"),
}


class _Entry:
    """One flat C entry point with its preallocated input/output buffers."""

    __slots__ = ("name", "fn", "ins", "outs", "in_names", "out_shapes", "addresses")

    def __init__(self, lib, spec: dict, name: str):
        self.name = name
        self.fn = getattr(lib, spec["flat_symbol"])
        shapes_in = [tuple(s) for _, s in spec["inputs"]]
        self.out_shapes = [tuple(s) for _, s in spec["outputs"]]
        self.in_names = [n for n, _ in spec["inputs"]]
        self.ins = [np.zeros(s) for s in shapes_in]
        self.outs = [np.zeros(s) for s in self.out_shapes]
        self.fn.argtypes = [ctypes.c_void_p] * (len(self.ins) + len(self.outs))
        self.fn.restype = ctypes.c_int
        self.addresses = [a.ctypes.data for a in self.ins + self.outs]

    def load(self, index: int, value) -> None:
        buf = self.ins[index]
        # Fast path for the common case (an ndarray of the right shape); the
        # explicit shape check keeps numpy broadcasting from accepting a
        # scalar or a (1,) array in place of a vector.
        if type(value) is not np.ndarray or value.shape != buf.shape:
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


_F64 = np.dtype(np.float64)


def _deliver(buf: np.ndarray, out: np.ndarray | None) -> np.ndarray:
    if out is None:
        return buf.copy()
    if type(out) is not np.ndarray or out.shape != buf.shape or out.dtype is not _F64:
        raise ValueError(f"out must be a float64 ndarray of shape {buf.shape}, got {out!r:.60}")
    out[...] = buf
    return out


class Arm:
    """The two-link arm of the paper as compiled C.

    Parameters
    ----------
    params : ArmParams, optional
        Physical parameters; the paper's by default.
    directory : path, optional
        Generated-code directory (default: $ROBOTMPC_GENERATED_DIR or
        ``<repo>/generated``).

    Raises
    ------
    robotmpc.codegen.GeneratedCodeError
        If no up-to-date shared object for ``params`` exists there. The
        message says to run ``make codegen`` (or ``codegen.build_arm``).

    Notes
    -----
    State ``x = [q1, dq1, q2, dq2]`` (rad, rad/s), input ``u = [u1, u2]``
    (N m). q1 is measured from the horizontal, q2 relative to link 1. An
    `Arm` holds preallocated buffers and is not thread-safe; make one per
    thread.
    """

    def __init__(self, params: ArmParams | None = None, directory: str | Path | None = None):
        self.params = params if params is not None else ArmParams()
        if not isinstance(self.params, ArmParams):
            raise TypeError(f"params must be an ArmParams, got {type(self.params).__name__}")
        self.prefix = arm_prefix(self.params)
        self._lib, self.manifest_entry = load_library(
            self.prefix, "arm", self.params.to_dict(), Path(directory) if directory is not None else None
        )
        specs = self.manifest_entry["functions"]
        missing = [n for n in EXPOSED_ARM_FUNCTIONS if n not in specs]
        if missing:
            raise RuntimeError(f"manifest lacks functions {missing}; run `make codegen`")
        self._fd = _Entry(self._lib, specs["forward_dynamics"], "forward_dynamics")
        self._step = _Entry(self._lib, specs["step"], "step")
        self._plant = _Entry(self._lib, specs["plant_step"], "plant_step")
        self._lin = _Entry(self._lib, specs["linearize"], "linearize")
        self._id = _Entry(self._lib, specs["inverse_dynamics"], "inverse_dynamics")
        self._lag = _Entry(self._lib, specs["lagrange"], "lagrange")

    @property
    def dt(self) -> float:
        """Sampling period T of the discrete model [s]."""
        return self.params.dt

    def _run2(self, e: _Entry, a, b) -> None:
        e.load(0, a)
        e.load(1, b)
        e.call()

    def forward_dynamics(self, x, u, out: np.ndarray | None = None) -> np.ndarray:
        """Continuous dynamics ``xdot = f(x, u)``.

        Parameters
        ----------
        x : array_like, shape (4,)
            State [q1, dq1, q2, dq2] [rad, rad/s].
        u : array_like, shape (2,)
            Joint torques [N m].
        out : ndarray, shape (4,), optional
            Written in place and returned (no allocation).

        Returns
        -------
        xdot : ndarray, shape (4,)
        """
        self._run2(self._fd, x, u)
        return _deliver(self._fd.outs[0], out)

    def step(self, x, u, out: np.ndarray | None = None) -> np.ndarray:
        """Discrete map ``x_{k+1} = F(x_k, u_k)`` over `dt`.

        Classical RK4 with ``params.substeps`` substeps, ``u`` held constant
        (zero-order hold). Shapes as `forward_dynamics`.
        """
        self._run2(self._step, x, u)
        return _deliver(self._step.outs[0], out)

    def plant_step(self, x, u, out: np.ndarray | None = None) -> np.ndarray:
        """The finer map used as the simulated plant: RK4 with
        ``params.plant_substeps`` substeps over `dt`, ``u`` held constant."""
        self._run2(self._plant, x, u)
        return _deliver(self._plant.outs[0], out)

    def linearize(self, x, u, out: tuple[np.ndarray, np.ndarray] | None = None):
        """Discrete Jacobians of `step` at ``(x, u)``.

        Parameters
        ----------
        x : array_like, shape (4,)
        u : array_like, shape (2,)
        out : (ndarray (4, 4), ndarray (4, 2)), optional
            Written in place and returned (no allocation).

        Returns
        -------
        A : ndarray, shape (4, 4)
            ``dF/dx`` [-].
        B : ndarray, shape (4, 2)
            ``dF/du`` [per N m].
        """
        e = self._lin
        self._run2(e, x, u)
        A, B = e.outs
        if out is None:
            return A.copy(), B.copy()
        return _deliver(A, out[0]), _deliver(B, out[1])

    def inverse_dynamics(self, q, dq, ddq, out: np.ndarray | None = None) -> np.ndarray:
        """Joint torques realising ``ddq`` at ``(q, dq)`` (Newton-Euler) [N m].

        Parameters
        ----------
        q, dq, ddq : array_like, shape (2,)
            Joint angles [rad], rates [rad/s], accelerations [rad/s^2].
        out : ndarray, shape (2,), optional

        Returns
        -------
        tau : ndarray, shape (2,)
        """
        e = self._id
        e.load(0, q)
        e.load(1, dq)
        e.load(2, ddq)
        e.call()
        return _deliver(e.outs[0], out)

    def lagrange(self, q, dq):
        """Terms of ``u = D(q) ddq + h(q, dq) + c(q)`` (eq. 1).

        Returns
        -------
        D : ndarray, shape (2, 2)
            Inertia matrix [kg m^2].
        h : ndarray, shape (2,)
            Coriolis and centrifugal torques [N m].
        c : ndarray, shape (2,)
            Gravity torques [N m].
        """
        e = self._lag
        self._run2(e, q, dq)
        return e.outs[0].copy(), e.outs[1].copy(), e.outs[2].copy()

    def __repr__(self) -> str:
        return f"Arm(prefix={self.prefix!r}, params={self.params!r})"
