"""Property tests (hypothesis, derandomized: the same examples every run, whatever
ran before them: conftest imports the whole package first, see `import_the_package`) of the
input contract and the controllers' invariants, on both backends.

Properties, not point checks: for *every* input inside the contract a
controller returns a finite command and an (alpha, beta) in the simplex, and
an optimal status never comes with a first predicted torque outside the
limits; for every input outside it, one InputError naming the argument.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robotmpc.control import LM, LMT, LQ, ControllerConfig, ControlStatus
from robotmpc.model.contract import InputError

N = 50
SETTINGS = settings(
    derandomize=True,
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
ANGLE, RATE = 3 * math.pi, 50.0


def _floats(bound):
    return st.floats(-bound, bound, allow_nan=False, allow_infinity=False)


states = st.tuples(_floats(ANGLE), _floats(RATE), _floats(ANGLE), _floats(RATE)).map(np.array)
deviations = st.tuples(_floats(0.5), _floats(5.0), _floats(0.5), _floats(5.0)).map(np.array)
torques = st.tuples(_floats(90.0), _floats(15.0)).map(np.array)
# One cycle's inputs inside the contract, and which controller gets them.
CYCLE_INPUTS = {
    "x": states,
    "dx": deviations,
    "u_prev": torques,
    "u_nom": torques,
    "name": st.sampled_from(["lq", "lm", "lmt"]),
    "policy": st.sampled_from(["saturate", "soft"]),
    "backend": st.sampled_from(["c", "python"]),
}


@pytest.fixture(scope="module")
def controllers(arm, la):
    out = {}
    for policy in ("saturate", "soft"):
        cfg = ControllerConfig(policy=policy)
        for cls in (LQ, LM, LMT):
            for be in ("c", "python"):
                out[(cls.name, policy, be)] = cls(cfg, arm=arm, linalg=la, backend=be)
    return out


def _check_command(ctrl, r, u_nom) -> None:
    assert np.isfinite(r.du).all() and r.du.shape == (2,)
    # The clipped total torque it implies, by numpy's clip: finite, inside the limits.
    np.testing.assert_array_equal(r.u, np.clip(u_nom + r.du, -ctrl.config.u_max, ctrl.config.u_max))
    assert r.alpha >= -1e-12 and r.beta >= -1e-12 and r.alpha + r.beta <= 1 + 1e-12
    if ctrl.name != "lq" and r.status in (ControlStatus.OPTIMAL_UNCONSTRAINED, ControlStatus.OPTIMAL_CONSTRAINED):
        u0 = u_nom + r.du
        assert np.all(np.abs(u0) <= ctrl.config.u_max + ctrl.config.osqp.constraint_tol), (r.status, u0)
        assert r.max_violation <= ctrl.config.osqp.constraint_tol


@SETTINGS
@given(**CYCLE_INPUTS)
def test_every_input_inside_the_contract_gives_a_finite_checked_command(
    arm, la, x, dx, u_prev, u_nom, name, policy, backend
):
    """On a fresh controller, cold and then warm from its own first cycle: each example is
    its own history, so a failure replays (a controller shared across examples made the
    outcome depend on which examples ran before: Hypothesis reported it as flaky)."""
    cls = {"lq": LQ, "lm": LM, "lmt": LMT}[name]
    ctrl = cls(ControllerConfig(policy=policy), arm=arm, linalg=la, backend=backend)
    U = np.tile(u_nom, (N, 1))
    for path in ("cold", "warm"):
        r = ctrl.compute(dx, U, x=x, u_prev=u_prev)
        assert r.gains_path == path
        _check_command(ctrl, r, u_nom)


@SETTINGS
@given(**CYCLE_INPUTS)
def test_after_any_history_a_call_gives_a_checked_command_or_a_fresh_controllers_refusal(
    controllers, arm, la, x, dx, u_prev, u_nom, name, policy, backend
):
    """One controller per kind across all examples, so each cycle is warm-started from
    whatever state came before, however far. A checked command, or the refusal of a model
    whose bounded solves do not converge (an InputError naming the model) that a fresh
    controller gives too: a warm start never refuses what a cold one answers. After it
    the controller still answers, from the state it kept."""
    ctrl = controllers[(name, policy, backend)]
    U = np.tile(u_nom, (N, 1))
    try:
        r = ctrl.compute(dx, U, x=x, u_prev=u_prev)
    except InputError as exc:
        assert exc.argument == "model" and "did not converge" in str(exc), exc
        fresh = type(ctrl)(ctrl.config, arm=arm, linalg=la, backend=backend)
        with pytest.raises(InputError, match="did not converge"):
            fresh.compute(dx, U, x=x, u_prev=u_prev)
        rest = np.zeros(4)
        _check_command(ctrl, ctrl.compute(np.zeros(4), np.zeros((N, 2)), x=rest, u_prev=np.zeros(2)), np.zeros(2))
        return
    _check_command(ctrl, r, u_nom)


bad_entries = st.one_of(
    st.just(math.nan), st.just(math.inf), st.just(-math.inf), st.floats(101.0, 1e300), st.floats(-1e300, -101.0)
)


@SETTINGS
@given(
    index=st.integers(0, 3),
    value=bad_entries,
    backend=st.sampled_from(["c", "python"]),
    name=st.sampled_from(["lq", "lmt"]),
)
def test_every_deviation_outside_the_contract_is_one_named_input_error(controllers, index, value, backend, name):
    ctrl = controllers[(name, "saturate", backend)]
    dx = np.zeros(4)
    dx[index] = value
    with pytest.raises(InputError) as info:
        ctrl.compute(dx, np.zeros((N, 2)), x=np.zeros(4), u_prev=np.zeros(2))
    assert info.value.argument == "dx"


@SETTINGS
@given(
    q=st.lists(st.floats(0.0, 1e6), min_size=4, max_size=4),
    r=st.lists(st.floats(1e-3, 1e3), min_size=2, max_size=2),
    ml=st.floats(1.0, 1e6),
)
def test_configs_inside_the_contract_are_accepted_and_kept_exactly(q, r, ml):
    cfg = ControllerConfig(Q=np.diag(q), R=np.diag(r), ml_factor=ml)
    np.testing.assert_array_equal(np.diag(cfg.Q), q)
    np.testing.assert_array_equal(np.diag(cfg.R), r)
    assert cfg.ml_factor == ml and not cfg.Q.flags.writeable


@SETTINGS
@given(
    value=st.one_of(
        st.text(max_size=3),
        st.booleans(),
        st.none(),
        st.complex_numbers(allow_nan=False),
        st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    )
)
def test_no_non_number_is_taken_for_a_number(value):
    with pytest.raises(InputError):
        ControllerConfig(ml_factor=value)
    with pytest.raises(InputError):
        ControllerConfig(u_max=[value, 15.0])


_DRAW = """
import sys
sys.path.insert(0, sys.argv[1])
for name in sys.argv[2:]:
    __import__(name)
import conftest  # noqa: F401  (imports the whole package: conftest.import_the_package)
from hypothesis import given, settings
from test_properties import CYCLE_INPUTS

drawn = []


@settings(derandomize=True, max_examples=80, database=None, deadline=None)
@given(**CYCLE_INPUTS)
def draw(**kw):
    drawn.append(repr(sorted((k, v.tolist() if hasattr(v, "tolist") else v) for k, v in kw.items())))


draw()
print("\\n".join(drawn))
"""


def test_the_examples_do_not_depend_on_what_was_imported_before_them(tmp_path):
    """Two interpreters draw the controller properties' examples, one with nothing
    imported first, one after modules a test earlier in the suite might have imported:
    the same examples (without conftest's `import_the_package`, Hypothesis's pool of
    the package's literals differs between them, and so do the examples)."""
    import subprocess
    import sys
    from pathlib import Path

    tests = str(Path(__file__).resolve().parent)
    before = ["robotmpc.experiments.figures", "robotmpc.runtime.executors", "robotmpc.bench.stress"]
    runs = [
        subprocess.run([sys.executable, "-c", _DRAW, tests, *mods], capture_output=True, text=True, check=True).stdout
        for mods in ([], before)
    ]
    assert runs[0].count("\n") >= 79 and runs[0] == runs[1]
