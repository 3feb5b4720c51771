"""An input behaviour an audit's own mutants broke with the whole suite green (issue 33, item 7).

7. A bool inside a nested list (a row of ``u_nominal`` or ``x_nominal``, a row
   of a model matrix given as lists) is refused like a flat one (numpy would
   read ``True`` as 1.0), on every array argument of ``compute``, on both
   backends, plain and offset-free; and the refused calls change no state: the
   later results are bit for bit those of a twin that never saw them.

Items 4-6: tests/test_pinned_loop_behaviours.py, tests/test_pinned_supervisor_behaviours.py.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from test_pinned_loop_behaviours import CLASSES, U_MAX, N, T, _make, _same

from robotmpc.control import ControllerConfig
from robotmpc.model.contract import InputError

# ==================================================================== 7. a bool inside a nested list
A_OK = np.eye(4) + np.array([[0, 0.01, 0, 0], [0.4, 0, 0, 0], [0, 0, 0, 0.01], [0, 0, 0.4, 0]])
B_OK = np.array([[0.0, 0.0], [0.01, -0.02], [0.0, 0.0], [-0.02, 0.07]])
BOOLS = {"True": True, "False": False, "np.True_": np.True_, "np.False_": np.False_}


def _good(seed: int, n: int):
    """Seeded chained cycles near the torque limits: (dx, U, X, x, u)."""
    rng = np.random.default_rng(seed)
    x, u = np.array([0.5, 0.3, -0.4, 0.2]), np.array([60.0, -8.0])
    out = []
    for _ in range(n):
        dx = rng.normal(scale=[0.05, 0.8, 0.05, 0.6])
        U = np.clip(u + rng.normal(scale=4.0, size=(N, 2)), -0.97 * U_MAX, 0.97 * U_MAX)
        X = np.tile(x, (N, 1)) + rng.normal(scale=0.01, size=(N, 4))
        out.append((dx, U, X, x.copy(), u.copy()))
        x = x + rng.normal(scale=[0.01, 0.05, 0.01, 0.05])
        u = np.clip(U[0] + rng.normal(scale=3.0, size=2), -U_MAX, U_MAX)
    return out


def _with_bool(arr: np.ndarray, index: tuple, value, rows_as: str):
    """``arr`` as nested lists (or a list of ndarray rows) with a bool at ``index``.
    Its value as numpy would read it is within the contract, so only the kind refuses it."""
    if rows_as == "lists":
        out = arr.tolist()
        if arr.ndim == 1:
            out[index[0]] = value
        else:
            out[index[0]][index[1]] = value
        return out
    # a list of rows, the bool's row an ndarray of bools (np.asarray makes the whole a float array)
    rows = [r.copy() for r in arr]
    rows[index[0]] = np.array([bool(v) for v in arr[index[0]]])
    rows[index[0]][index[1]] = bool(value)
    return rows


def _positions(shape):
    """Every entry of a small array; the first, second, middle and last rows of a window."""
    if len(shape) == 1:
        return [(i,) for i in range(shape[0])]
    rows = range(shape[0]) if shape[0] <= 4 else sorted({0, 1, shape[0] // 2, shape[0] - 1})
    return [(r, c) for r in rows for c in range(shape[1])]


def _refused_calls(dx, U, X, x, u):
    """(argument, label, args, kwargs): a bool inside each array argument of compute."""
    model = (A_OK, B_OK)
    calls = []
    for (_, bval), rows_as in [(b, "lists") for b in BOOLS.items()] + [(("True", True), "ndarray-rows")]:
        for p in _positions(U.shape):
            calls.append(("u_nominal", (dx, _with_bool(U, p, bval, rows_as)), {"x": x, "u_prev": u}))
        for p in _positions(X.shape):
            calls.append(("x_nominal", (dx, U), {"x": x, "u_prev": u, "x_nominal": _with_bool(X, p, bval, rows_as)}))
        for p in _positions(A_OK.shape):
            calls.append(("A", (dx, U), {"model": (_with_bool(A_OK, p, bval, rows_as), B_OK)}))
        for p in _positions(B_OK.shape):
            calls.append(("B", (dx, U), {"model": (A_OK, _with_bool(B_OK, p, bval, rows_as))}))
        if rows_as == "lists":  # the flat ones, as lists
            for p in _positions((4,)):
                calls.append(("dx", (_with_bool(dx, p, bval, rows_as), U), {"x": x, "u_prev": u}))
                calls.append(("x", (dx, U), {"x": _with_bool(x, p, bval, rows_as), "u_prev": u}))
                calls.append(("dx", (_with_bool(dx, p, bval, rows_as), U), {"model": model}))
            for p in _positions((2,)):
                calls.append(("u_prev", (dx, U), {"x": x, "u_prev": _with_bool(u, p, bval, rows_as)}))
        # the model as a tuple of tuples, and as a state-space object (.A, .B, dt) holding lists
        A_t = tuple(tuple(r) for r in _with_bool(A_OK, (3, 1), bval, "lists"))
        calls.append(("A", (dx, U), {"model": (A_t, B_OK)}))
        ss = SimpleNamespace(A=A_OK, B=_with_bool(B_OK, (2, 0), bval, rows_as), dt=T)
        calls.append(("B", (dx, U), {"model": ss}))
    return calls


def _pair(model):
    if model is None:
        return None, None
    return (model.A, model.B) if isinstance(model, SimpleNamespace) else model


def _as_read(value):
    """What numpy would make of the refused input (the bool read as 0.0 or 1.0)."""
    return np.asarray(value, dtype=float)


def test_every_refused_input_is_within_the_contract_once_numpy_has_read_it():
    """The oracle's premise: each refused input is finite, of the right shape and inside its bound
    once numpy has turned its bool into a number -- only its kind makes it wrong."""
    dx, U, X, x, u = _good(1, 1)[0]
    shapes = {"u_nominal": (N, 2), "x_nominal": (N, 4), "A": (4, 4), "B": (4, 2), "dx": (4,), "x": (4,), "u_prev": (2,)}
    calls = _refused_calls(dx, U, X, x, u)
    assert len(calls) == 306
    for argument, args, kwargs in calls:
        value = {
            "dx": args[0],
            "u_nominal": args[1],
            "x_nominal": kwargs.get("x_nominal"),
            "x": kwargs.get("x"),
            "u_prev": kwargs.get("u_prev"),
            "A": _pair(kwargs.get("model"))[0],
            "B": _pair(kwargs.get("model"))[1],
        }[argument]
        arr = _as_read(value)
        assert arr.shape == shapes[argument] and np.isfinite(arr).all() and np.abs(arr).max() <= 100.0


@pytest.mark.parametrize("offset_free", [False, True], ids=["plain", "offset-free"])
@pytest.mark.parametrize("backend", ["python", "c"])
@pytest.mark.parametrize("name", ["lq", "lm", "lmt", "mpc"])
def test_a_bool_inside_a_nested_list_is_refused_and_changes_no_state(arm, la, name, backend, offset_free):
    ctrl = _make(name, arm, la, backend, offset_free)
    twin = _make(name, arm, la, backend, offset_free)
    good = _good(47, 4)
    refused = 0
    for i, (dx, U, X, x, u) in enumerate(good):
        a = ctrl.compute(dx, U, x=x, u_prev=u, x_nominal=X)
        b = twin.compute(dx, U, x=x, u_prev=u, x_nominal=X)
        _same(a, b, f"cycle {i}")
        ga, gb = ctrl.gains(), twin.gains()
        np.testing.assert_array_equal(ga.K_lq, gb.K_lq)
        pa, pb = ctrl.prediction(), twin.prediction()
        np.testing.assert_array_equal(pa.du, pb.du)
        np.testing.assert_array_equal(pa.dx, pb.dx)
        if i == len(good) - 1:
            break
        for argument, args, kwargs in _refused_calls(*good[i + 1]):
            with pytest.raises(InputError, match=r"must be real numbers") as info:
                ctrl.compute(*args, **kwargs)
                pytest.fail(f"cycle {i}: a bool inside {argument} was accepted ({kwargs.keys()})")
            assert info.value.argument == argument
            refused += 1
    assert refused == 3 * 306
    if offset_free:
        assert np.any(ctrl.torque_offset != 0.0)  # the observer was running


@pytest.mark.parametrize("name", ["lm", "lmt"])
def test_a_bool_inside_a_window_that_is_read_is_refused(arm, la, name):
    """With state bounds LM and LMT read x_nominal (and always u_nominal): a
    bool in a row they read is refused, not read as 1.0 into a constraint.
    (Python backend: no C cycle is built for a state-bounded layout.)"""
    cfg = ControllerConfig(x_min=[-np.inf, -3.0, -np.inf, -3.0], x_max=[np.inf, 3.0, np.inf, 3.0])
    ctrl, fresh = (CLASSES[name](cfg, arm=arm, linalg=la, backend="python") for _ in range(2))
    (dx, U, X, x, u), (dx2, U2, X2, x2, u2) = _good(5, 2)
    _same(ctrl.compute(dx, U, x=x, u_prev=u, x_nominal=X), fresh.compute(dx, U, x=x, u_prev=u, x_nominal=X), "first")
    for p in _positions(X2.shape):
        with pytest.raises(InputError, match=r"^x_nominal must be real numbers"):
            ctrl.compute(dx2, U2, x=x2, u_prev=u2, x_nominal=_with_bool(X2, p, True, "lists"))
        with pytest.raises(InputError, match=r"^u_nominal must be real numbers"):
            ctrl.compute(dx2, _with_bool(U2, (p[0], p[1] % 2), False, "lists"), x=x2, u_prev=u2, x_nominal=X2)
    _same(
        ctrl.compute(dx2, U2, x=x2, u_prev=u2, x_nominal=X2),
        fresh.compute(dx2, U2, x=x2, u_prev=u2, x_nominal=X2),
        "after the refusals",
    )
