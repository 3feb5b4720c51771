"""The C control cycle of LQ against the Python pipeline, its
C API's input checks, independence of contexts, the guard, and a pure-C
replay compiled here against the header, bit for bit."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import random_arm_point

from robotmpc import GeneratedCodeError
from robotmpc.control import LMT, LQ, ControllerConfig, ControlStatus
from robotmpc.control.cycle_c import CCycle
from robotmpc.experiments.runs import run_scenario
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.native import manifest
from robotmpc.native.cycle_codegen import cycle_prefix

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def c_lq(arm):
    return LQ(arm=arm, backend="c")


def test_random_cycles_equal_the_python_pipeline(arm, la, c_lq):
    """Same generated model and Riccati code, summed in another order:
    du to 1e-12 relative, the cost to 1e-12, status and phases as Python's."""
    py = LQ(arm=arm, linalg=la, backend="python")
    rng = np.random.default_rng(11)
    for _ in range(300):
        x, u = random_arm_point(rng)
        dx = rng.normal(scale=[0.1, 0.5, 0.1, 0.5])
        a = c_lq.compute(dx, x=x, u_prev=u)
        b = py.compute(dx, x=x, u_prev=u)
        np.testing.assert_allclose(a.du, b.du, rtol=1e-12, atol=1e-12)
        assert a.cost == pytest.approx(b.cost, rel=1e-12)
        assert a.status is b.status and (a.alpha, a.beta) == (0.0, 0.0)
        assert np.isnan(a.max_violation) and a.solver_status == "not-run"
        assert a.times.model > 0 and a.times.gains > 0 and a.times.qp == 0


@pytest.mark.parametrize("name", ["lq-late", "lq-early"])
def test_paper_runs_equal_on_both_backends(arm, la, name):
    """The closed loop with the C backend: every cycle's status, du within
    1e-7 N m, J to 1e-8 relative (issue 10's equivalence bounds)."""
    sc = next(s for s in paper_scenarios() if s.name == name)
    py = run_scenario(sc, arm, la)
    from robotmpc.sim.simulation import simulate

    c = simulate(
        arm, LQ(sc.controller_config, arm=arm, backend="c"), sc.trajectory, sc.disturbance, sc.duration, sc.stability
    )
    assert c.trace.status == py.trace.status
    np.testing.assert_allclose(c.trace.u_command, py.trace.u_command, rtol=0, atol=1e-7)
    assert c.summary.J == pytest.approx(py.summary.J, rel=1e-8)
    assert c.summary.verdict == py.summary.verdict


@pytest.mark.parametrize("arg", ["dx", "x", "u_prev"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_refused_in_c_naming_it_and_the_context_stays_usable(c_lq, arg, bad):
    """The refused call changes nothing: the cycle after it is bit for bit
    the second cycle of a fresh context (warm from the first's P)."""
    x, u, dx = np.array([0.3, 0.1, -0.4, 0.2]), np.array([30.0, 5.0]), np.array([0.01, 0.2, -0.02, 0.1])
    c_lq.reset()
    c_lq.compute(dx, x=x, u_prev=u)
    second = c_lq.compute(dx, x=x, u_prev=u)
    c_lq.reset()
    c_lq.compute(dx, x=x, u_prev=u)
    args = {"dx": dx.copy(), "x": x.copy(), "u_prev": u.copy()}
    args[arg][1] = bad
    with pytest.raises(ValueError, match=f"^{arg} contains NaN or inf"):
        c_lq.compute(args["dx"], x=args["x"], u_prev=args["u_prev"])
    after = c_lq.compute(dx, x=x, u_prev=u)
    np.testing.assert_array_equal(after.du, second.du)
    assert (after.gains_path, after.newton_steps) == (second.gains_path, second.newton_steps) == ("warm", 1)


def test_wrong_shapes_and_complex_input_are_refused(c_lq):
    with pytest.raises(ValueError, match="dx must have shape"):
        c_lq.compute(np.zeros(3), x=np.zeros(4), u_prev=np.zeros(2))
    with pytest.raises(ValueError, match="real"):
        c_lq.compute(np.zeros(4, complex), x=np.zeros(4), u_prev=np.zeros(2))


def test_an_absurd_state_is_refused_in_c_naming_the_bound(c_lq):
    from robotmpc.model.contract import InputError

    with pytest.raises(InputError, match=r"^x is outside its bound: \|x\[1\]\| = 1e\+200 > 50") as info:
        c_lq.compute(np.zeros(4), x=np.array([0.0, 1e200, 0.0, 1e200]), u_prev=np.zeros(2))
    assert info.value.argument == "x" and info.value.bound == 50.0
    assert c_lq.compute(np.zeros(4), x=np.zeros(4), u_prev=np.zeros(2)).status.value == "optimal-unconstrained"


def test_an_overflowing_model_is_an_error_not_a_command(arm, monkeypatch):
    """With bounds widened past the contract (a C user may set any), the
    linearisation overflows and the C says so instead of giving a command."""
    from robotmpc.model import contract

    monkeypatch.setattr(contract, "STATE_BOUND", np.full(4, 1e300))
    wide = LQ(arm=arm, backend="c")
    with pytest.raises(FloatingPointError, match="linearisation is not finite"):
        wide.compute(np.zeros(4), x=np.array([0.0, 1e200, 0.0, 1e200]), u_prev=np.zeros(2))


@pytest.mark.parametrize(
    "change, message",
    [
        ({"R": np.array([[0.1, 0.0], [0.0, -0.1]])}, "R must be finite, symmetric and positive definite"),
        ({"R": np.array([[0.1, 0.05], [0.0, 0.1]])}, "R must be finite, symmetric"),
        ({"Q": np.diag([1.0, 2.0, 3.0, 4.0]) + np.triu(np.ones((4, 4)), 1)}, "Q must be finite and symmetric"),
    ],
)
def test_the_c_side_refuses_bad_settings(arm, change, message):
    """Settings the Python config would catch too are refused again in C
    (a C user has no Python config): built past the config's own checks."""
    cfg = ControllerConfig()
    for k, v in change.items():
        object.__setattr__(cfg, k, v)
    with pytest.raises(ValueError, match=message):
        CCycle(arm.params, "lq", cfg)


def test_backend_arguments_are_checked(arm):
    with pytest.raises(ValueError, match="backend must be one of"):
        LQ(arm=arm, backend="fortran")
    # Without an arm the C cycle runs on a given model only, as the Python pipeline does.
    lmt = LMT(backend="c")
    assert lmt.backend == "c"
    with pytest.raises(ValueError, match="construct the controller with an arm"):
        lmt.compute(np.zeros(4), np.zeros((50, 2)), x=np.zeros(4), u_prev=np.zeros(2))


def test_two_contexts_are_independent(arm, la):
    """Two LQ contexts with other weights in one process: each gives what the
    Python pipeline gives with its own weights."""
    heavy = ControllerConfig(Q=np.diag([3000.0, 40.0, 1000.0, 10.0]), R=np.diag([0.2, 0.05]))
    a, b = LQ(arm=arm, backend="c"), LQ(heavy, arm=arm, backend="c")
    pa, pb = LQ(arm=arm, linalg=la, backend="python"), LQ(heavy, arm=arm, linalg=la, backend="python")
    rng = np.random.default_rng(4)
    for _ in range(20):
        x, u = random_arm_point(rng)
        dx = rng.normal(scale=0.1, size=4)
        ra, rb = a.compute(dx, x=x, u_prev=u), b.compute(dx, x=x, u_prev=u)
        np.testing.assert_allclose(ra.du, pa.compute(dx, x=x, u_prev=u).du, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rb.du, pb.compute(dx, x=x, u_prev=u).du, rtol=1e-12, atol=1e-12)
        assert not np.allclose(ra.du, rb.du)


def _cycle_copy(arm, tmp_path):
    src = manifest.default_directory()
    prefix = cycle_prefix(arm.params)
    built = manifest.read_manifest(src)
    entry = built["libraries"][prefix]
    d = tmp_path / "cycle"
    d.mkdir()
    for name in [*entry["sources"], entry["library"]]:
        (d / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src / name, d / name)
    manifest.write_manifest(d, {"schema": built["schema"], "libraries": {prefix: entry}})
    return d, prefix


def test_the_cycle_library_is_guarded_like_the_arm(arm, tmp_path):
    d, prefix = _cycle_copy(arm, tmp_path)
    CCycle(arm.params, "lq", ControllerConfig(), directory=d)  # an untouched copy loads
    src = d / f"{prefix}_cycle.c"
    src.write_text(src.read_text() + "\n/* edit */\n")
    with pytest.raises(GeneratedCodeError, match=rf"{prefix}_cycle\.c is missing or edited"):
        CCycle(arm.params, "lq", ControllerConfig(), directory=d, build="never")


def test_a_pure_c_replay_gives_the_python_calls_outputs_bit_for_bit(arm, tmp_path):
    """benchmarks/cycle_floor.py records the six paper runs (LQ, LM, LMT),
    compiles benchmarks/cycle_bench.c against the generated header and .so
    with gcc, replays them in C (resetting where each run started) and
    compares du, alpha, beta, status and every tail with the Python calls of
    the same C cycle."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "cycle_floor.py"), "--passes", "2", "--out-dir", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr + proc.stdout
    out = json.loads(proc.stdout)
    assert out["schema"] == "robotmpc.bench.latency-c/2" and out["failures"] == 0
    assert out["bit_identical_to_python_call"] is True and out["tail_mismatches"] == 0
    assert out["cycles"] == 3600 and out["passes"] == 2
    assert set(out["controllers"]) == {"lq", "lm", "lmt"}
    for stats in out["controllers"].values():
        assert stats["calls"] == 2 * 1200
        assert 0 < stats["min_us"] <= stats["p50_us"] <= stats["p99_us"] <= stats["max_us"]


def test_the_fast_result_is_the_dataclass_it_stands_for():
    """The C backend's shortcut constructor gives an object the dataclass
    constructor would: same class, same fields, frozen, replaceable."""
    import dataclasses

    from robotmpc.control.result import ControlResult, PhaseTimes, fast_result, fast_times

    du = np.array([1.5, -2.0])
    args = (du, 0.25, 0.5, ControlStatus.OPTIMAL_CONSTRAINED, 12.0, 0.0, "solved", 7)
    a = fast_result(*args, fast_times(1, 2, 3, 4, 5))
    b = ControlResult(*args, PhaseTimes(1, 2, 3, 4, 5))
    assert type(a) is ControlResult and type(a.times) is PhaseTimes
    for f in dataclasses.fields(ControlResult):
        if f.name != "du":
            assert getattr(a, f.name) == getattr(b, f.name), f.name
    assert a.du is du and a.times == b.times and a.times.total == 15
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.alpha = 1.0
    assert dataclasses.replace(a, alpha=1.0).alpha == 1.0


def test_the_default_backend_is_c_unless_the_arm_or_linalg_is_the_users(arm, la):
    """Omitted, the backend is C for a compiled Arm (or none); a model of the
    user's own, or a linear algebra of another kind, is only called by the
    Python pipeline, which then runs; asking for C with such a model is an error."""
    from robotmpc.control.naive import CasadiModel, NaiveLinearAlgebra

    assert LMT(arm=arm).backend == "c" and LMT().backend == "c" and LQ(arm=arm, linalg=la).backend == "c"
    assert LMT(arm=CasadiModel(arm)).backend == "python"
    assert LMT(arm=arm, linalg=NaiveLinearAlgebra()).backend == "python"
    with pytest.raises(ValueError, match="give a robotmpc.Arm, not a CasadiModel"):
        LMT(arm=CasadiModel(arm), backend="c")
