"""What `Controller.compute` accepts as its model, the warm-up's stand-in model,
and the nominal windows the nonlinear peers (do-mpc, Crocoddyl) take.

A cycle's model is the pair ``(A, B)`` of the discrete map
``x+ = A x + B u``, or anything with ``.A`` and ``.B`` attributes: a
python-control ``StateSpace`` in discrete time (``control.ss(A, B, C, D,
dt)``; C and D are not read). Duck typing, no import of python-control: a
tuple or list costs what it did before, and only another object's ``dt``
is looked at. A continuous-time system (``dt = 0``) or one of unspecified
timebase (``dt = None``) is refused, as is a sampling period other than the
controller's (its arm's ``dt``), with `robotmpc.model.contract.InputError`
naming ``model``.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from ..model.contract import InputError, real_array

# Relative difference between a model's dt and the controller's period still taken as the same period.
PERIOD_RTOL = 1e-9


def caller_level() -> int:
    """The stack level of the first frame outside robotmpc.control (the
    user's constructor call, through subclasses' __init__)."""
    import sys

    frame, level = sys._getframe(1), 1
    while frame is not None and frame.f_globals.get("__name__", "").startswith("robotmpc.control"):
        frame, level = frame.f_back, level + 1
    return level


def model_pair(model, nx: int = 4, nu: int = 2, period: float | None = None):
    """``(A, B)`` of a cycle's ``model`` argument, unchecked (the caller checks
    shapes and values as ``A`` and ``B``).

    Parameters
    ----------
    model : (array_like, array_like) or object with ``.A`` and ``.B``
        A pair, or a discrete-time state-space model (python-control
        ``StateSpace``: ``dt`` a positive number or True; an object without
        ``dt`` is taken as discrete).
    nx, nu : int
        The controller's sizes (for the message).
    period : float, optional
        The controller's period T [s]: a model whose ``dt`` is a number
        must equal it (relative `PERIOD_RTOL`). None: not checked.

    Returns
    -------
    tuple
        ``(A, B)`` as given.

    Raises
    ------
    robotmpc.model.contract.InputError
        Naming ``model``: neither a pair nor a state-space model, a
        continuous-time or unspecified timebase, another sampling period.
    """
    if isinstance(model, (tuple, list)):
        if len(model) == 2:
            return model
    elif hasattr(model, "A") and hasattr(model, "B"):
        _check_dt(getattr(model, "dt", True), period)
        return model.A, model.B
    raise InputError(
        "model",
        f"must be a pair (A ({nx}, {nx}), B ({nx}, {nu})) or a discrete-time state-space model with .A and .B "
        f"(python-control's StateSpace), got {type(model).__name__}",
    )


def _check_dt(dt, period: float | None) -> None:
    if dt is True:  # python-control: discrete, period unspecified
        return
    if dt is None:
        raise InputError(
            "model",
            "has an unspecified timebase (dt = None): give the discrete model of the controller's period, "
            "e.g. control.ss(A, B, C, D, dt=T)",
        )
    if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, numbers.Real) or not math.isfinite(float(dt)):
        raise InputError("model", f"has dt = {dt!r}: a discrete model's sampling period [s] (or True) is needed")
    if dt == 0:
        raise InputError(
            "model",
            "is continuous-time (dt = 0): the controllers need the discrete map x+ = A x + B u over their "
            "period T, e.g. control.c2d(sys, T) or control.ss(A, B, C, D, dt=T)",
        )
    if dt < 0:
        raise InputError("model", f"has dt = {dt!r}: a sampling period must be positive [s]")
    if period is not None and not math.isclose(float(dt), period, rel_tol=PERIOD_RTOL):
        raise InputError(
            "model",
            f"is sampled at dt = {float(dt):g} s, the controller runs at T = {period:g} s (its arm's dt): "
            "discretise at T (control.sample_system(sys, T))",
        )


def warm_up_model(nu: int) -> tuple[np.ndarray, np.ndarray]:
    """`Controller.warm_up`'s stand-in model: ``nu`` gravity-unstable double
    integrators over 10 ms, coupled through B (the paper arm's for nu = 2).

    Parameters
    ----------
    nu : int
        Joints (the state has ``2 nu`` entries).

    Returns
    -------
    A : ndarray (2 nu, 2 nu)
    B : ndarray (2 nu, nu)
    """
    if nu == 2:
        A = np.eye(4) + np.array([[0, 0.01, 0, 0], [0.4, 0, 0, 0], [0, 0, 0, 0.01], [0, 0, 0.4, 0]])
        B = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])
        return A, B
    A = np.eye(2 * nu)
    B = np.zeros((2 * nu, nu))
    for i in range(nu):
        A[2 * i, 2 * i + 1] = 0.01
        A[2 * i + 1, 2 * i] = 0.4
        B[2 * i + 1, i] = 0.05
        if i + 1 < nu:
            B[2 * i + 1, i + 1] = -0.02
    return A, B


def peer_window(name: str, value, width: int, horizon: int, config_horizon: int) -> np.ndarray:
    """A nonlinear peer's nominal window: its first ``horizon`` rows, checked.

    Parameters
    ----------
    name : str
        ``"u_nominal"`` or ``"x_nominal"`` (for the messages).
    value : array_like, shape (>= horizon, width)
        What the loop passes (``config_horizon`` rows).
    width : int
        Its columns: the inputs or the (interleaved) state.
    horizon, config_horizon : int
        The peer's horizon and its config's.

    Returns
    -------
    ndarray, shape (horizon, width)

    Raises
    ------
    ValueError
        If it is missing, complex, of another shape, or holds NaN or inf.
    """
    if value is None:
        raise ValueError(f"{name} ({config_horizon}, {width}) is needed: the NMPC tracks the nominal window")
    if np.iscomplexobj(value):
        raise ValueError(f"{name} must be real, got a complex array")
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != width or arr.shape[0] < horizon:
        raise ValueError(f"{name} must have shape (>= {horizon}, {width}), got {arr.shape}")
    arr = arr[:horizon]
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def peer_inputs(
    who: str, nx: int, nu: int, horizon: int, config_horizon: int, dx, u_nominal, x, u_prev, model, x_nominal
):
    """A nonlinear peer's cycle inputs, checked before anything changes.

    Parameters
    ----------
    who : str
        The peer, for the messages (``"do-mpc peer"``).
    nx, nu : int
        State and input sizes.
    horizon, config_horizon : int
        As `peer_window`.
    dx, u_nominal, x, u_prev, model, x_nominal
        As `robotmpc.control.do_mpc_peer.DoMPC.compute` takes them.

    Returns
    -------
    dx, x : ndarray, shape (nx,)
    U : ndarray, shape (horizon, nu)
    X : ndarray, shape (horizon, nx)

    Raises
    ------
    ValueError
        On ``model=`` (the NMPC predicts with the nonlinear arm), a missing
        ``x`` or window, wrong shapes, or NaN/inf in any input.
    """
    if model is not None:
        raise ValueError(
            f"{who}: model= is not accepted; the NMPC predicts with the nonlinear arm "
            "(give x, the measured state, instead)"
        )
    dx = real_array("dx", dx, (nx,))
    if x is None:
        raise ValueError("x (the measured state) is needed: the NMPC predicts from the absolute state")
    x = real_array("x", x, (nx,))
    if u_prev is not None:
        real_array("u_prev", u_prev, (nu,))
    U = peer_window("u_nominal", u_nominal, nu, horizon, config_horizon)
    X = peer_window("x_nominal", x_nominal, nx, horizon, config_horizon)
    return dx, x, U, X
