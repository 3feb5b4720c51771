"""The C cycle's own checks an audit found no test aimed at (issue 33).

Each test calls the generated C (robotmpc/native/csrc/) so that its own check,
not Python's contract in front of it, is the one that decides. The oracles are
not the code under test: the error texts documented in
robotmpc/control/cycle_result.py (``ERRORS``) under the codes the C header
documents (robotmpc/native/cycle_header.py, read from its text here), a twin
context that saw none of the refused calls (bit for bit), hand arithmetic of
the deadline's documented cost model, and the Python pipeline. All inputs are
seeded.

1. ``test_a_setting_the_c_refuses_is_named_and_changes_nothing``: past the
   config's own checks (``object.__setattr__``), Q or R with NaN / inf, u_max
   with NaN, inf, 0 or a negative entry, riccati_tol / simplex_tol /
   constraint_tol 0, negative or NaN, ml_factor below 1 or NaN, deadline_us
   below 150, NaN or inf (LQ and LMT), and
   (``test_an_input_bound_the_c_refuses_is_named_and_changes_nothing``) the
   contract's input bounds, monkeypatched in robotmpc.model.contract where
   CCycle reads them at create, 0, negative, NaN or inf (LQ, LM, LMT): each
   create refused with its field's documented message; a context created
   before runs on bit for bit as a twin that saw no refusal (command, split,
   cost, violation, status, solver status, iterations, gains path, tail, warm
   start). ``test_state_bounds_the_c_refuses_are_named_and_change_nothing``:
   the same for x_min >= x_max or NaN on the state-bounded layout (LM, LMT),
   while LQ (whose library has no state bounds) accepts them.
2. ``test_a_refused_input_names_its_first_bad_element``: a NaN, inf or
   out-of-bounds entry at a seeded position of dx, A, B, u_nominal or
   x_nominal, handed to CCycle.cycle_model as float64 arrays (which go to the
   C unchecked): the result struct names the argument, the reason and the
   row-major index of the first offending element (the header's
   ``bad_index``), and the context runs on as its twin.
3. ``test_set_tail_and_set_warm_p_refuse_nan_and_change_nothing``: the raw
   ``<prefix>_set_tail`` / ``<prefix>_set_warm_p`` with a NaN or inf entry
   return RMPC_BAD_INPUT; the tail and warm start stay, and the next cycles
   equal a twin's bit for bit.
Items 4-6 (the plan's steps, the cold Riccati residual, the deadline's
minimum cap): tests/test_cycle_c_solve_checks.py.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import background_job, random_arm_point
from test_controllers_qp import random_dx, random_instance, random_U
from test_cycle_c_branches import _same
from test_cycle_c_equivalence import bounded_soft_config

from robotmpc import ArmParams
from robotmpc.control import ControllerConfig, ControlStatus, OSQPSettings
from robotmpc.control.cycle_c import CCycle
from robotmpc.control.cycle_result import ERRORS
from robotmpc.model import contract
from robotmpc.model.contract import InputError
from robotmpc.native.cycle_header import COMMON_HEADER

OPT_C = ControlStatus.OPTIMAL_CONSTRAINED
D = ControlStatus.DEADLINE_FALLBACK
N = ControllerConfig().horizon


def _code(name: str) -> int:
    """An enum value as the C header documents it (``RMPC_... = <value>``)."""
    return int(re.search(rf"\b{name}\s*=\s*(-?\d+)", COMMON_HEADER).group(1))


BAD_INPUT = _code("RMPC_BAD_INPUT")
ARG = {a: _code(f"RMPC_ARG_{a.upper()}") for a in ("dx", "u_nominal", "x_nominal", "A", "B")}
NOT_FINITE, OUT_OF_BOUNDS = _code("RMPC_BAD_NOT_FINITE"), _code("RMPC_BAD_OUT_OF_BOUNDS")
# The documented message of each settings error (cycle_result.ERRORS), by the header's code.
MESSAGES = {
    "Q": (_code("RMPC_ERR_SETTINGS_Q"), "Q must be finite and symmetric"),
    "R": (_code("RMPC_ERR_SETTINGS_R"), "R must be finite, symmetric and positive definite"),
    "u_max": (_code("RMPC_ERR_SETTINGS_U_MAX"), "u_max must be finite and positive"),
    "tol": (_code("RMPC_ERR_SETTINGS_TOL"), "riccati_tol, simplex_tol and constraint_tol must be finite and positive"),
    "ml_factor": (_code("RMPC_ERR_SETTINGS_ML_FACTOR"), "ml_factor must be finite and >= 1"),
    "x_bounds": (_code("RMPC_ERR_SETTINGS_X_BOUNDS"), "x_min, x_max must be free of NaN with x_min < x_max"),
    "input_bounds": (_code("RMPC_ERR_SETTINGS_INPUT_BOUNDS"), "the input bounds must be finite and positive"),
    "deadline": (_code("RMPC_ERR_SETTINGS_DEADLINE"), "deadline_us must be finite and >= 150"),
}


def _refused(controller: str, what: str) -> str:
    code, text = MESSAGES[what]
    assert ERRORS[code].startswith(text), (code, ERRORS[code])  # the documented text is under the header's code
    return f"^the C cycle refused the {controller} settings: " + re.escape(text)


def _bypassed(cfg: ControllerConfig, field: str, value) -> ControllerConfig:
    """``cfg`` (a fresh copy) with ``field`` set past the config's own checks;
    simplex_tol and constraint_tol live in a fresh OSQPSettings."""
    cfg = ControllerConfig(**{f: getattr(cfg, f) for f in cfg.__dataclass_fields__})
    if field in ("simplex_tol", "constraint_tol"):
        osqp = OSQPSettings(**{f: getattr(cfg.osqp, f) for f in cfg.osqp.__dataclass_fields__})
        object.__setattr__(osqp, field, value)
        object.__setattr__(cfg, "osqp", osqp)
    else:
        object.__setattr__(cfg, field, np.asarray(value, dtype=float) if np.ndim(value) else value)
    return cfg


def _with(M, index, value):
    M = np.array(M, dtype=float)
    M[index] = value
    return M


Q0, R0, U0 = np.array(ControllerConfig().Q), np.array(ControllerConfig().R), np.asarray(ControllerConfig().u_max)
NAN, INF = float("nan"), float("inf")
SETTINGS = [
    ("Q", _with(Q0, (0, 0), NAN), "Q"),
    ("Q", _with(Q0, (3, 3), INF), "Q"),
    ("Q", _with(Q0, (2, 1), -INF), "Q"),
    ("R", _with(R0, (0, 0), NAN), "R"),
    ("R", _with(R0, (1, 1), INF), "R"),
    ("u_max", _with(U0, 0, NAN), "u_max"),
    ("u_max", _with(U0, 1, INF), "u_max"),
    ("u_max", _with(U0, 0, 0.0), "u_max"),
    ("u_max", _with(U0, 1, 0.0), "u_max"),
    ("u_max", _with(U0, 1, -5.0), "u_max"),
    ("riccati_tol", 0.0, "tol"),
    ("riccati_tol", -1e-8, "tol"),
    ("riccati_tol", NAN, "tol"),
    ("riccati_tol", INF, "tol"),
    ("simplex_tol", 0.0, "tol"),
    ("simplex_tol", -1e-6, "tol"),
    ("simplex_tol", NAN, "tol"),
    ("constraint_tol", 0.0, "tol"),
    ("constraint_tol", -1e-6, "tol"),
    ("constraint_tol", NAN, "tol"),
    ("ml_factor", 0.999, "ml_factor"),
    ("ml_factor", 0.0, "ml_factor"),
    ("ml_factor", NAN, "ml_factor"),
    ("ml_factor", INF, "ml_factor"),
    ("deadline_us", 149.9, "deadline"),
    ("deadline_us", 0.0, "deadline"),
    ("deadline_us", NAN, "deadline"),
    ("deadline_us", INF, "deadline"),
]
# The contract's bounds CCycle copies into the settings at create (cycle_c.py).
BOUNDS = [
    ("TORQUE_BOUND", 0.0),
    ("TORQUE_BOUND", NAN),
    ("MODEL_BOUND", -1.0),
    ("MODEL_BOUND", INF),
    ("state_bound", 0),
    ("state_bound", 3),
    ("deviation_bound", 1),
    ("deviation_bound", 2),
]


def _cycles(ctx: CCycle, part, X=None):
    """Two cycles per seeded instance on a CCycle; their results, tails and warm starts."""
    out = []
    for (A1, B1), (A2, B2), dx1, dx2, U1, U2 in part:
        for A, B, dx, U in ((A1, B1, dx1, U1), (A2, B2, dx2, U2)):
            r = ctx.cycle_model(dx, A, B, U, X)
            out.append((r, ctx.tail, ctx.warm_p))
    return out


def _same_runs(a, b) -> None:
    assert len(a) == len(b)
    for (ra, ta, pa), (rb, tb, pb) in zip(a, b):
        _same(ra, rb)
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(pa, pb)


def seeded_instances(arm):
    """Eight seeded two-cycle instances (also tests/test_cycle_c_solve_checks.py's)."""
    rng = np.random.default_rng(3301)
    return [random_instance(rng, arm, ControllerConfig()) for _ in range(8)]


@pytest.fixture(scope="module")
def instances(arm):
    return seeded_instances(arm)


@pytest.fixture(scope="module")
def reference(arm, instances):
    """What a context that sees no refused call gives: cycles on instances[:2], then on instances[2:4]."""
    twin = CCycle(arm.params, "lmt", ControllerConfig())
    first = _cycles(twin, instances[:2])
    assert [r.status for r, _, _ in first].count(OPT_C) >= 1  # the QP instances are in use
    return first, _cycles(twin, instances[2:4])


# ------------------------------------------------------- 1. the settings
@pytest.mark.parametrize("controller", ["lq", "lmt"])
@pytest.mark.parametrize("field, value, what", SETTINGS, ids=[f"{f}-{i}" for i, (f, _, _) in enumerate(SETTINGS)])
def test_a_setting_the_c_refuses_is_named_and_changes_nothing(
    arm, instances, reference, controller, field, value, what
):
    used = CCycle(arm.params, "lmt", ControllerConfig())
    _same_runs(_cycles(used, instances[:2]), reference[0])
    with pytest.raises(ValueError, match=_refused(controller, what)):
        CCycle(arm.params, controller, _bypassed(ControllerConfig(), field, value))
    _same_runs(_cycles(used, instances[2:4]), reference[1])


@pytest.mark.parametrize("name, at", BOUNDS, ids=[f"{n}-{a}" for n, a in BOUNDS])
def test_an_input_bound_the_c_refuses_is_named_and_changes_nothing(arm, instances, reference, monkeypatch, name, at):
    used = CCycle(arm.params, "lmt", ControllerConfig())
    _same_runs(_cycles(used, instances[:2]), reference[0])
    if name in ("state_bound", "deviation_bound"):
        original = getattr(contract, name)
        monkeypatch.setattr(contract, name, lambda nq: _with(original(nq), at, 0.0 if at % 2 == 0 else -1.0))
    else:
        monkeypatch.setattr(contract, name, at)
    for controller in ("lq", "lm", "lmt"):
        with pytest.raises(ValueError, match=_refused(controller, "input_bounds")):
            CCycle(arm.params, controller, ControllerConfig())
    monkeypatch.undo()
    _same_runs(_cycles(used, instances[2:4]), reference[1])
    CCycle(arm.params, "lmt", ControllerConfig())  # the contract's own bounds: accepted


@pytest.fixture(scope="module")
def bounded_soft(request, arm):
    """Horizon 12, state bounds on both rates, the soft policy (tests/test_cycle_c_equivalence.py's layout)."""
    assert arm.params == ArmParams()
    return bounded_soft_config(), background_job(request, "bounded_soft")


X_BOUNDS = [
    ("x_min", 1, 2.0),  # x_min == x_max
    ("x_min", 3, 3.0),  # x_min > x_max
    ("x_max", 1, -2.5),
    ("x_min", 0, NAN),  # NaN on an unbounded entry
    ("x_max", 2, NAN),
    ("x_max", 3, NAN),
    ("x_min", 0, INF),  # +inf below +inf: not x_min < x_max
    ("x_max", 2, -INF),
]


def test_state_bounds_the_c_refuses_are_named_and_change_nothing(arm, bounded_soft):
    cfg, d = bounded_soft
    rng = np.random.default_rng(3316)
    n = cfg.horizon
    inst = [
        (
            arm.linearize(*random_arm_point(rng)),
            random_dx(rng, rate=0.5),
            random_U(rng, cfg, n=n),
            rng.uniform(-1, 1, (n, 4)),
        )
        for _ in range(6)
    ]

    def run(ctx, part):
        return [(ctx.cycle_model(dx, A, B, U, X), ctx.tail, ctx.warm_p) for (A, B), dx, U, X in part]

    for controller in ("lm", "lmt"):
        used, twin = (CCycle(arm.params, controller, cfg, directory=d) for _ in range(2))
        _same_runs(run(used, inst[:3]), run(twin, inst[:3]))
        for field, i, v in X_BOUNDS:
            bad = _bypassed(cfg, field, _with(getattr(cfg, field), i, v))
            with pytest.raises(ValueError, match=_refused(controller, "x_bounds")):
                CCycle(arm.params, controller, bad, directory=d)
            CCycle(arm.params, "lq", bad)  # LQ's library has no state bounds: nothing to refuse
        _same_runs(run(used, inst[3:]), run(twin, inst[3:]))
    CCycle(arm.params, "lmt", cfg, directory=d)  # the layout's own bounds (some entries +-inf): accepted


# ----------------------------------------------- 2. the first bad element
BOUND_OF = {  # the contract's bound of each element (row-major), as CCycle hands it to the C
    "dx": lambda size: np.resize(contract.DEVIATION_BOUND, size),
    "A": lambda size: np.full(size, contract.MODEL_BOUND),
    "B": lambda size: np.full(size, contract.MODEL_BOUND),
    "u_nominal": lambda size: np.full(size, contract.TORQUE_BOUND),
    "x_nominal": lambda size: np.resize(contract.STATE_BOUND, size),
}


@pytest.mark.parametrize("name", list(BOUND_OF))
def test_a_refused_input_names_its_first_bad_element(arm, instances, reference, name):
    rng = np.random.default_rng(3302 + list(BOUND_OF).index(name))
    used = CCycle(arm.params, "lmt", ControllerConfig())
    _same_runs(_cycles(used, instances[:2]), reference[0])
    (A, B), _, dx, _, U, _ = instances[0]
    good = {"dx": dx, "A": A, "B": B, "u_nominal": U, "x_nominal": np.zeros((N, 4))}
    size = good[name].size
    bound = BOUND_OF[name](size)
    picks = [0, size - 1, 1] + [int(k) for k in rng.integers(0, size, 5)]
    for bad, reason in ((NAN, NOT_FINITE), (-INF, NOT_FINITE), (INF, NOT_FINITE), (None, OUT_OF_BOUNDS)):
        for first in picks:
            args = {k: np.array(v, dtype=float) for k, v in good.items()}
            flat = args[name].reshape(-1)
            later = int(rng.integers(first, size))
            flat[later] = NAN  # a later bad element is not the first (or is the same one)
            sign = 1.0 if rng.random() < 0.5 else -1.0
            flat[first] = bad if bad is not None else sign * 1.5 * bound[first]  # past the contract's bound
            with pytest.raises(InputError, match=name):
                used.cycle_model(args["dx"], args["A"], args["B"], args["u_nominal"], args["x_nominal"])
            last = used.last
            assert (last.bad_argument, last.bad_reason, last.bad_index) == (ARG[name], reason, first)
    _same_runs(_cycles(used, instances[2:4]), reference[1])


# -------------------------------------------- 3. set_tail, set_warm_p
@pytest.mark.parametrize("which", ["set_tail", "set_warm_p"])
def test_set_tail_and_set_warm_p_refuse_nan_and_change_nothing(arm, instances, reference, which):
    used = CCycle(arm.params, "lmt", ControllerConfig())
    _same_runs(_cycles(used, instances[:2]), reference[0])
    tail, warm = used.tail, used.warm_p
    assert tail is not None and warm is not None  # both are there to be kept
    size = 4 if which == "set_tail" else 16
    fn = getattr(used, f"_{which}")
    for i in (0, 1, size // 2, size - 1):
        for v in (NAN, INF, -INF):
            buf = _with(np.ones(size) if which == "set_tail" else np.eye(4).ravel(), i, v)
            assert fn(used._ctx, buf.ctypes.data) == BAD_INPUT
            np.testing.assert_array_equal(used.tail, tail)
            np.testing.assert_array_equal(used.warm_p, warm)
    _same_runs(_cycles(used, instances[2:4]), reference[1])
    # a finite one is taken (the check refuses NaN/inf, not everything)
    good = np.full(size, 0.25) if which == "set_tail" else 2.0 * np.eye(4).ravel()
    assert fn(used._ctx, good.ctypes.data) == 0
    got = used.tail if which == "set_tail" else used.warm_p
    np.testing.assert_array_equal(np.ravel(got), good)
