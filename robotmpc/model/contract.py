"""The input contract: what every public entry accepts, and the one error it raises.

Every public entry (`robotmpc.Arm`'s functions, the controllers' `compute`,
`ControllerConfig`, `Disturbance`, scenario files) checks its inputs here:
finite real numbers of the right shape, inside the physical bounds below.
Anything else raises `InputError`, a `ValueError` that names the argument
and, for a magnitude, the bound it broke. Numeric strings, bools, ``None``
inside arrays, object and complex arrays are refused everywhere (numpy
would turn ``"1.5"`` or ``True`` into a number silently).

The bounds are generous for the arm (PUMA 560 links 2 and 3: its joints turn
at a few rad/s and its motors give tens of N m) and tight enough that
everything derived from an accepted input stays finite and well scaled in
double precision: the model's Jacobians, the Riccati solutions, OSQP's data.

=====================  ==========================================  =========
quantity               bound                                       unit
=====================  ==========================================  =========
joint angle q          ``|q| <= ANGLE_BOUND`` = 3 pi (1.5 turns)   rad
joint rate dq          ``|dq| <= RATE_BOUND`` = 50                 rad/s
joint acceleration     ``|ddq| <= ACCEL_BOUND`` = 1e4              rad/s^2
torque (any)           ``|u| <= TORQUE_BOUND`` = 1e4               N m
state deviation dx     twice the state's bound (the difference     rad, rad/s
                       of two admissible states)
model entries A, B     ``|a_ij| <= MODEL_BOUND`` = 1e6             -
=====================  ==========================================  =========

Weights (`ControllerConfig`): Q symmetric PSD with eigenvalues up to
``WEIGHT_MAX`` = 1e8; R symmetric with eigenvalues in [``WEIGHT_MIN``,
``WEIGHT_MAX``] = [1e-6, 1e8] and a condition number up to ``R_CONDITION_MAX``
= 1e8; ``ml_factor`` in [1, ``ML_FACTOR_MAX``] = [1, 1e6]; the largest
eigenvalue of Q over the smallest of R up to ``Q_OVER_R_MAX`` = 1e12 (the
paper's: 1.5e4). Inside these the Riccati and Stein solutions of the arm's
models stay well posed; outside, they lose every digit (issue 11: R = 1e300 I
failed later with a LinAlgError that named no input).
"""

from __future__ import annotations

import functools
import math
import numbers

import numpy as np

ANGLE_BOUND = 3.0 * math.pi
RATE_BOUND = 50.0
ACCEL_BOUND = 1e4
TORQUE_BOUND = 1e4
MODEL_BOUND = 1e6
WEIGHT_MIN = 1e-6
WEIGHT_MAX = 1e8
R_CONDITION_MAX = 1e8
ML_FACTOR_MAX = 1e6
Q_OVER_R_MAX = 1e12

# Per state component [q1, dq1, q2, dq2] of the paper's arm (`state_bound` for n joints).
STATE_BOUND = np.array([ANGLE_BOUND, RATE_BOUND, ANGLE_BOUND, RATE_BOUND])
DEVIATION_BOUND = 2.0 * STATE_BOUND
STATE_BOUND.setflags(write=False)
DEVIATION_BOUND.setflags(write=False)

_F64 = np.dtype(np.float64)


def state_bound(nq: int) -> np.ndarray:
    """`STATE_BOUND` for an arm of ``nq`` joints: ``[ANGLE, RATE] * nq``, read-only, shape (2 nq,)
    (the module's `STATE_BOUND` itself for the paper arm's two)."""
    return STATE_BOUND if nq == 2 else _tiled(int(nq), 1.0)


def deviation_bound(nq: int) -> np.ndarray:
    """`DEVIATION_BOUND` for an arm of ``nq`` joints, read-only, shape (2 nq,)."""
    return DEVIATION_BOUND if nq == 2 else _tiled(int(nq), 2.0)


@functools.lru_cache(maxsize=32)
def _tiled(nq: int, factor: float) -> np.ndarray:
    out = factor * np.tile([ANGLE_BOUND, RATE_BOUND], nq)
    out.setflags(write=False)
    return out


class InputError(ValueError):
    """An input that breaks the contract (see the module docstring).

    Parameters
    ----------
    argument : str
        The argument's name.
    message : str
        What is wrong, completing ``"<argument> <message>"``.
    bound : float, optional
        The magnitude bound it broke.

    Attributes
    ----------
    argument : str
        The argument's name as the caller spelled it (``"dx"``, ``"Q"``,
        ``"disturbance.amplitude"``).
    bound : float or None
        The magnitude bound it broke, if that was the reason.
    """

    def __init__(self, argument: str, message: str, bound: float | None = None):
        super().__init__(f"{argument} {message}")
        self.argument = argument
        self.bound = bound
        self._init = (argument, message, bound)

    def __reduce__(self):
        # Rebuilt from the constructor's arguments: the default (the message alone) cannot be, so
        # an InputError raised in a worker process would break the pool instead of reaching the caller.
        return (type(self), self._init)


def _kind_error(argument: str, value, shape) -> InputError:
    what = f"shape {shape}" if shape is not None else "a number"
    return InputError(argument, f"must be real numbers ({what}), got {type(value).__name__} {value!r:.80}")


def real_array(argument: str, value, shape: tuple | None = None, bound=None) -> np.ndarray:
    """``value`` as a float64 array after the contract's checks.

    Parameters
    ----------
    argument : str
        Name used in the error.
    value : array_like
        Real numbers: floats, ints, numpy real arrays, nested lists of them.
        Refused: strings, bools, None, objects, complex numbers, masked
        arrays (their mask would be ignored).
    shape : tuple, optional
        The required shape (not broadcast: a scalar is no vector).
    bound : float or array_like, optional
        ``|value| <= bound`` elementwise (broadcast against ``shape``).

    Returns
    -------
    ndarray
        A new float64 array, or ``value`` itself when it already is a
        float64 ndarray of the right shape.

    Raises
    ------
    InputError
    """
    if type(value) is np.ndarray and value.dtype is _F64:
        arr = value
    else:
        if isinstance(value, (str, bytes, bool, np.bool_)) or value is None:
            raise _kind_error(argument, value, shape)
        if isinstance(value, np.ma.MaskedArray):  # np.asarray would drop the mask and use the masked values
            raise InputError(argument, "is a masked array: pass the values to use (numpy.ma.filled)")
        try:
            raw = np.asarray(value)
        except (TypeError, ValueError):
            raise _kind_error(argument, value, shape) from None
        if raw.dtype.kind not in "fiu":  # b (bool), c (complex), O, U, S, ... are refused
            raise _kind_error(argument, value, shape)
        if not isinstance(value, np.ndarray) and _has_bool(value):  # [True, 15.0] is a float array to numpy
            raise _kind_error(argument, value, shape)
        arr = raw.astype(float)
    if shape is not None and arr.shape != shape and arr.shape != tuple(shape):
        raise InputError(
            argument, f"must have shape {tuple(shape)}, got {arr.shape}{_short_window(argument, arr, shape)}"
        )
    if bound is None:
        if not np.isfinite(arr).all():
            raise InputError(argument, "contains NaN or inf")
        return arr
    # One pass that fails on NaN and inf as well as on a magnitude (a comparison
    # with NaN is false); short vectors on Python floats, cheaper than numpy's
    # per-call overhead on the controllers' per-cycle inputs.
    if arr.ndim == 1 and arr.size <= 8:
        for v, b in zip(arr.tolist(), _bound_list(bound, arr.size)):
            if not -b <= v <= b:
                break
        else:
            return arr
    elif (np.abs(arr) <= bound).all():
        return arr
    if not np.isfinite(arr).all():
        raise InputError(argument, "contains NaN or inf")
    over = np.abs(arr) > bound
    i = int(np.flatnonzero(over)[0])
    b = float(np.broadcast_to(bound, arr.shape).flat[i])
    raise InputError(
        argument,
        f"is outside its bound: |{argument}[{_index(arr.shape, i)}]| = "
        f"{abs(arr.flat[i]):.6g} > {b:.6g} (robotmpc.model.contract)",
        bound=b,
    )


# The horizon windows of `Controller.compute`: one row per period of the horizon.
WINDOWS = ("u_nominal", "x_nominal")
WINDOW_HINT = (
    "; near the end of the plan, extend the window by repeating its last row (the end pose held, as "
    "robotmpc.sim.trajectory.nominal samples a quintic past its end and simulate samples N steps past the run)"
)


def _short_window(argument: str, arr: np.ndarray, shape) -> str:
    """`WINDOW_HINT` for a horizon window with too few rows, else ''."""
    short = argument in WINDOWS and arr.ndim == 2 and len(shape) == 2 and 0 < arr.shape[0] < shape[0]
    return WINDOW_HINT if short and arr.shape[1] == shape[1] else ""


_BOUND_LISTS: dict = {}


def _bound_list(bound, n: int) -> list:
    """``bound`` for n elements as a list of floats (vectors cached: the callers pass the module's constants)."""
    if isinstance(bound, float):
        return [bound] * n
    key = (id(bound), n)
    hit = _BOUND_LISTS.get(key)
    if hit is None or hit[0] is not bound:
        hit = _BOUND_LISTS[key] = (bound, np.broadcast_to(np.asarray(bound, dtype=float), (n,)).tolist())
    return hit[1]


def _has_bool(value) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return isinstance(value, np.ndarray) and value.dtype.kind == "b"


def _index(shape, flat: int) -> str:
    return ", ".join(str(i) for i in np.unravel_index(flat, shape)) if shape else ""


def real_number(
    argument: str, value, low: float | None = None, high: float | None = None, integer: bool = False
) -> float | int:
    """A real scalar (not a bool, string or complex) in [low, high]."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InputError(argument, f"must be a real number, got {type(value).__name__} {value!r:.80}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(argument, f"must be finite, got {value!r}")
    if integer and v != int(v):
        raise InputError(argument, f"must be an integer, got {value!r}")
    if low is not None and v < low:
        raise InputError(argument, f"must be >= {low:g}, got {v:.6g}", bound=low)
    if high is not None and v > high:
        raise InputError(argument, f"must be <= {high:g}, got {v:.6g}", bound=high)
    return int(v) if integer else v
