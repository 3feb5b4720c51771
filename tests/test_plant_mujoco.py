"""The ``mujoco`` plant engine (robotmpc/sim/plants/mujoco.py) against independent oracles.

Each MuJoCo model is written from the plant's parameters; each oracle is the
project's own rigid-body equations for the same plant: the compiled
`Arm` for the nominal arm, the in-process CasADi forward dynamics
(`build_functions`) of `plant_params` / `lumped_payload` for a mismatched one
(the lumped rigid body: an independent description of a payload that MuJoCo
models as its own body), with the friction torque subtracted from u for
friction. MuJoCo's frictionloss is a soft constraint: the tolerances of the
Coulomb tests are the ones measured and explained in the module docstring.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import logging
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from conftest import random_states  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from robotmpc.model.symbolic import build_functions  # noqa: E402
from robotmpc.sim.plants import PlantSpec, lumped_payload, make_plant, plant_params  # noqa: E402
from robotmpc.sim.plants import mujoco as mj_engine  # noqa: E402
from robotmpc.sim.plants.mujoco import DEFAULT_SUBSTEPS, MujocoError, MujocoPlant  # noqa: E402

RNG_SEED = 20260517
PINNED = Path(__file__).parent / "pinned" / "paper.toml"


def _rel_err(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


def _points(seed: int, n: int):
    """States over the working range (any angles, rates up to 3 rad/s) and
    torques inside the paper's limits (|u1| <= 90, |u2| <= 15 N m)."""
    rng = np.random.default_rng(seed)
    return random_states(rng, n), rng.uniform([-90, -15], [90, 15], size=(n, 2))


def _fd(params):
    """The in-process CasADi forward dynamics of ``params``: (x, u) -> xdot."""
    f = build_functions(params, prefix="oracle")["forward_dynamics"]
    return lambda x, u: np.asarray(f(x, u)).ravel()


def _mj(**spec) -> PlantSpec:
    return PlantSpec(engine="mujoco", **spec)


@pytest.fixture(scope="module")
def nominal(params) -> MujocoPlant:
    return MujocoPlant(_mj(), params)


# --- the nominal arm ---------------------------------------------------------------------------


def test_accelerations_equal_forward_dynamics(arm, nominal):
    xs, us = _points(RNG_SEED, 300)
    worst = max(_rel_err(nominal.accelerations(x, u), arm.forward_dynamics(x, u)[[1, 3]]) for x, u in zip(xs, us))
    assert worst < 1e-10  # seen: 3e-15


def test_one_period_equals_plant_step(arm, nominal):
    """MuJoCo's RK4 at the default 16 substeps is the model engine's scheme and
    step (generated RK4, plant_substeps = 16): one period agrees to rounding."""
    assert DEFAULT_SUBSTEPS == arm.params.plant_substeps == nominal.substeps
    assert nominal.timestep == pytest.approx(arm.dt / 16, rel=1e-15)
    xs, us = _points(RNG_SEED + 1, 300)
    worst = max(_rel_err(nominal.step(x, u), arm.plant_step(x, u)) for x, u in zip(xs, us))
    assert worst < 1e-12  # seen: 1e-15


def test_one_period_accuracy_against_adaptive_solution(params, sym, nominal):
    """The module docstring's accuracy at 16 substeps (worst 6.7e-9 over 1000
    points): 30 of those points here, bound 1e-8."""
    f = lambda t, s, u: np.asarray(sym["forward_dynamics"](s, u)).ravel()
    xs, us = _points(RNG_SEED + 2, 30)
    for x, u in zip(xs, us):
        ref = solve_ivp(f, (0.0, params.dt), x, args=(u,), method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        np.testing.assert_allclose(nominal.step(x, u), ref, rtol=0, atol=1e-8)


@pytest.mark.parametrize("spec", [dict(), dict(coulomb=(2.0, 1.0))], ids=["nominal", "friction"])
def test_step_is_a_function_of_x_and_u_alone(params, spec):
    """One MjData is reused: time is reset each period and nothing carries
    over (with friction: not the constraint solver's warm start either)."""
    plant = MujocoPlant(_mj(**spec), params)
    xs, us = _points(RNG_SEED + 3, 3)
    xs[0, [1, 3]] = 0.05  # slow: the friction constraint is active, not saturated
    first = plant.step(xs[0], us[0])
    for _ in range(50):
        plant.step(xs[1], us[1])
    assert plant.data.time == pytest.approx(plant.dt, rel=1e-12)
    np.testing.assert_array_equal(plant.step(xs[0], us[0]), first)
    out = plant.step(xs[2], us[2])
    assert out.shape == (4,) and out is not plant.step(xs[2], us[2])


def test_make_plant_builds_the_mujoco_engine(params):
    plant = make_plant(_mj(), params)
    assert isinstance(plant, MujocoPlant) and plant.substeps == DEFAULT_SUBSTEPS


# --- a mismatched plant ------------------------------------------------------------------------


@pytest.mark.parametrize("mp", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("offset", [0.0, -0.1, 0.03])
def test_payload_equals_lumped_rigid_body(params, mp, offset):
    plant = MujocoPlant(_mj(payload_kg=mp, payload_offset=offset), params)
    oracle = _fd(lumped_payload(params, mp, offset))
    xs, us = _points(RNG_SEED + 10, 60)
    worst = max(_rel_err(plant.accelerations(x, u), oracle(x, u)[[1, 3]]) for x, u in zip(xs, us))
    assert worst < 1e-10  # seen: 8e-12, from the payload body's 1e-12 kg m^2 inertia


def test_payload_beyond_what_the_model_engine_can_lump(params):
    """A payload so far out that the lumped centre of mass lies past the tip:
    `lumped_payload` refuses it (ArmParams needs lc2 <= l2), MuJoCo takes it.
    Oracle: the same lumped rigid body written by hand, with link 2 made long
    enough to hold lc2 (l2 itself does not enter the dynamics)."""
    mp, offset = 2.0, 0.5
    with pytest.raises(ValueError):
        lumped_payload(params, mp, offset)
    r = params.l2 + offset
    m2 = params.m2 + mp
    lc2 = (params.m2 * params.lc2 + mp * r) / m2
    I2 = params.I2 + params.m2 * (params.lc2 - lc2) ** 2 + mp * (r - lc2) ** 2
    oracle = _fd(dataclasses.replace(params, l2=r, m2=m2, lc2=lc2, I2=I2))
    plant = MujocoPlant(_mj(payload_kg=mp, payload_offset=offset), params)
    xs, us = _points(RNG_SEED + 14, 60)
    assert max(_rel_err(plant.accelerations(x, u), oracle(x, u)[[1, 3]]) for x, u in zip(xs, us)) < 1e-10


@pytest.mark.parametrize("scales", [dict(m1_scale=1.3), dict(m2_scale=0.8), dict(m1_scale=0.7, m2_scale=1.25)])
def test_mass_scales_equal_scaled_rigid_body(params, scales):
    spec = _mj(**scales)
    plant = MujocoPlant(spec, params)
    assert plant.params == plant_params(spec, params) != params
    oracle = _fd(plant_params(spec, params))
    xs, us = _points(RNG_SEED + 11, 60)
    worst = max(_rel_err(plant.accelerations(x, u), oracle(x, u)[[1, 3]]) for x, u in zip(xs, us))
    assert worst < 1e-10


def test_payload_and_scales_together(params):
    spec = _mj(payload_kg=1.5, payload_offset=-0.05, m1_scale=1.1, m2_scale=0.9)
    plant = MujocoPlant(spec, params)
    oracle = _fd(lumped_payload(plant_params(spec, params), 1.5, -0.05))
    xs, us = _points(RNG_SEED + 12, 60)
    assert max(_rel_err(plant.accelerations(x, u), oracle(x, u)[[1, 3]]) for x, u in zip(xs, us)) < 1e-10


def test_viscous_damping_is_torque_minus_b_dq(params, sym):
    b = np.array([0.7, 0.3])
    plant = MujocoPlant(_mj(viscous=tuple(b)), params)
    xs, us = _points(RNG_SEED + 13, 100)
    f = lambda x, u: np.asarray(sym["forward_dynamics"](x, u)).ravel()
    worst = max(_rel_err(plant.accelerations(x, u), f(x, u - b * x[[1, 3]])[[1, 3]]) for x, u in zip(xs, us))
    assert worst < 1e-10
    # and over a period (explicit in MuJoCo's RK4): the adaptive solution of the damped arm
    for x, u in zip(xs[:5], us[:5]):
        ref = solve_ivp(
            lambda t, s: f(s, u - b * s[[1, 3]]), (0.0, params.dt), x, method="DOP853", rtol=1e-12, atol=1e-12
        ).y[:, -1]
        np.testing.assert_allclose(plant.step(x, u), ref, rtol=0, atol=1e-8)


# --- Coulomb friction (MuJoCo's frictionloss: a soft constraint, see the module docstring) -----

C = np.array([2.0, 1.0])  # N m


@pytest.fixture(scope="module")
def coulomb(params) -> MujocoPlant:
    return MujocoPlant(_mj(coulomb=tuple(C)), params)


@pytest.mark.parametrize("fraction", [0.5, 0.9])
def test_coulomb_holds_a_joint_at_rest_below_the_breakaway(arm, nominal, coulomb, fraction):
    """At rest with gravity balanced and a torque imbalance of ``fraction * c``
    on each joint, ideal Coulomb friction holds both joints. MuJoCo's soft
    constraint lets them creep: measured up to 1.1 % of the frictionless
    motion over one period (module docstring); allowed 2 %."""
    rng = np.random.default_rng(RNG_SEED + 20)
    for _ in range(40):
        x = np.array([rng.uniform(-np.pi, np.pi), 0.0, rng.uniform(-np.pi, np.pi), 0.0])
        u = arm.lagrange(x[[0, 2]], x[[1, 3]])[2] + fraction * C * rng.choice([-1.0, 1.0], 2)
        moved, free = coulomb.step(x, u) - x, nominal.step(x, u) - x
        assert np.max(np.abs(moved[[0, 2]])) < 0.02 * np.max(np.abs(free[[0, 2]]))
        assert np.max(np.abs(moved[[1, 3]])) < 0.02 * np.max(np.abs(free[[1, 3]]))


def test_coulomb_above_the_breakaway_is_ideal(arm, sym, coulomb, params):
    """From rest with an imbalance of 3 c on each joint (both the same sign
    as the joint's frictionless acceleration), the friction saturates:
    exactly ``-c sign(imbalance)`` over the whole period."""
    f = lambda x, u: np.asarray(sym["forward_dynamics"](x, u)).ravel()
    rng = np.random.default_rng(RNG_SEED + 21)
    checked = 0
    while checked < 8:
        x = np.array([rng.uniform(-np.pi, np.pi), 0.0, rng.uniform(-np.pi, np.pi), 0.0])
        s = rng.choice([-1.0, 1.0], 2)
        u = arm.lagrange(x[[0, 2]], x[[1, 3]])[2] + 3.0 * C * s
        if np.any(np.sign(f(x, u)[[1, 3]]) != s):
            continue  # the inertial coupling moves a joint against its imbalance: not this case
        ref = solve_ivp(lambda t, z: f(z, u - C * s), (0.0, params.dt), x, method="DOP853", rtol=1e-12, atol=1e-12).y[
            :, -1
        ]
        np.testing.assert_allclose(coulomb.step(x, u), ref, rtol=0, atol=1e-8)
        checked += 1


def test_coulomb_decelerates_a_moving_joint_by_c(arm, sym, nominal, coulomb, params):
    """Moving (|dq| >= 0.5 rad/s, gravity and Coriolis balanced so that no
    joint nears reversal): MuJoCo's friction is ideal Coulomb friction,
    ``u - c sign(dq)``: accelerations to 1e-10, one period to 1e-8 (seen:
    4e-15 and 5e-10), and the period's rate change differs from the
    frictionless one by ``-T D(q)^-1 c sign(dq)`` to 5 % of its largest
    entry (first order in T: D changes over the period; seen: 3.2 %)."""
    f = lambda x, u: np.asarray(sym["forward_dynamics"](x, u)).ravel()
    rng = np.random.default_rng(RNG_SEED + 22)
    worst = 0.0
    for _ in range(20):
        x = np.array(
            [
                rng.uniform(-np.pi, np.pi),
                rng.choice([-1, 1]) * rng.uniform(0.5, 3.0),
                rng.uniform(-np.pi, np.pi),
                rng.choice([-1, 1]) * rng.uniform(0.5, 3.0),
            ]
        )
        D, h, c = arm.lagrange(x[[0, 2]], x[[1, 3]])
        u = c + h + rng.uniform(-1.0, 1.0, 2)
        s = np.sign(x[[1, 3]])
        assert _rel_err(coulomb.accelerations(x, u), f(x, u - C * s)[[1, 3]]) < 1e-10
        ref = solve_ivp(lambda t, z: f(z, u - C * s), (0.0, params.dt), x, method="DOP853", rtol=1e-12, atol=1e-12).y[
            :, -1
        ]
        after = coulomb.step(x, u)
        np.testing.assert_allclose(after, ref, rtol=0, atol=1e-8)
        slowed = (after - nominal.step(x, u))[[1, 3]]
        expected = -params.dt * np.linalg.solve(D, C * s)
        worst = max(worst, np.max(np.abs(slowed - expected)) / np.max(np.abs(expected)))
    assert worst < 0.05


# --- the model written ------------------------------------------------------------------------


def test_mjcf_has_no_limits_contacts_or_clipping(params):
    plant = MujocoPlant(_mj(payload_kg=1.0, coulomb=(1.0, 0.5), viscous=(0.2, 0.1)), params)
    m = plant.model
    assert m.nq == m.nv == m.nu == 2
    assert not m.jnt_limited.any() and not m.actuator_ctrllimited.any() and not m.actuator_forcelimited.any()
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_array_equal(m.opt.gravity, [0.0, -params.g, 0.0])
    np.testing.assert_array_equal(m.actuator_gear[:, 0], [1.0, 1.0])
    np.testing.assert_array_equal(m.dof_damping, [0.2, 0.1])
    np.testing.assert_array_equal(m.dof_frictionloss, [1.0, 0.5])
    np.testing.assert_array_equal(m.jnt_axis, [[0, 0, 1], [0, 0, 1]])
    plant.data.ctrl[:] = [1e4, -1e4]  # far beyond any limit: applied as given
    mujoco.mj_forward(m, plant.data)
    np.testing.assert_array_equal(plant.data.actuator_force, [1e4, -1e4])


def test_to_dict(params):
    plant = MujocoPlant(_mj(payload_kg=1.0, m2_scale=1.1), params, substeps=32)
    d = json.loads(json.dumps(plant.to_dict()))
    assert d["engine"] == "mujoco" and d["substeps"] == 32 and d["timestep"] == params.dt / 32
    assert d["mujoco"] == mujoco.__version__ and "RK4" in d["integrator"]
    assert d["spec"] == _mj(payload_kg=1.0, m2_scale=1.1).to_dict()
    assert d["arm"] == plant_params(_mj(m2_scale=1.1), params).to_dict()
    assert d["friction"]["solreffriction"] == list(mj_engine.FRICTION_SOLREF)


def test_bad_spec_names_the_key(params):
    with pytest.raises(ValueError, match="payload_offset"):
        MujocoPlant(_mj(payload_kg=1.0, payload_offset=-(params.l2 + 0.01)), params)
    with pytest.raises(ValueError, match="plant.engine"):
        MujocoPlant(PlantSpec(), params)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="substeps"):
            MujocoPlant(_mj(), params, substeps=bad)


# --- what MuJoCo refuses or reports: one line, nothing printed, no MUJOCO_LOG.TXT (issue 19) ----


def test_a_model_mujoco_cannot_compile_is_a_one_line_error(params):
    with pytest.raises(MujocoError) as e:  # link 1's inertia below the rod's tiny axial one
        MujocoPlant(_mj(m1_scale=1e-20), params)
    msg = str(e.value)
    assert "\n" not in msg and "inertia must satisfy" in msg and "link1" in msg and "m1_scale = 1e-20" in msg


def test_an_unstable_step_is_a_one_line_error_not_a_reset_state(params, nominal, capfd):
    plant = MujocoPlant(_mj(), params)
    x_bad, x, u = np.array([0.3, 1e11, -0.2, 0.0]), np.array([0.3, 0.5, -0.2, 0.1]), np.array([20.0, 3.0])
    for _ in range(2):  # each time, not only the first (MuJoCo warns once per counter)
        with pytest.raises(MujocoError) as e:
            plant.step(x_bad, u)
        assert "\n" not in str(e.value) and "unstable" in str(e.value) and "QVEL" in str(e.value)
        np.testing.assert_array_equal(plant.step(x, u), nominal.step(x, u))  # the plant goes on from any state
    assert capfd.readouterr().out == ""  # MuJoCo printed nothing


def test_an_unstable_run_stops_in_one_line_and_leaves_no_log_file(arm, tmp_path, monkeypatch, caplog, capfd):
    from robotmpc.experiments.runs import run_scenario
    from robotmpc.experiments.scenarios import paper_scenarios

    monkeypatch.chdir(tmp_path)
    # Link 2 at 1e-9 of its mass: the nominal torque accelerates it past MuJoCo's bound in the first period.
    sc = next(s for s in paper_scenarios() if s.name == "lmt-late").with_plant(_mj(m2_scale=1e-9))
    with caplog.at_level(logging.WARNING, logger="robotmpc"):
        s = run_scenario(sc, arm).summary
    assert s.verdict == "diverged" and s.steps == 1
    assert "\n" not in s.stop_reason and "MuJoCo found the plant unstable" in s.stop_reason, s.stop_reason
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT
    logged = [r.getMessage() for r in caplog.records if r.name == "robotmpc"]
    assert logged == ["MuJoCo: Nan, Inf or huge value in QACC at DOF 1. The simulation is unstable. Time = 0.0000."]
    assert capfd.readouterr().out == ""


def test_a_programs_own_mujoco_warning_handler_is_kept(params):
    ours = mujoco.get_mju_user_warning()
    seen = []
    mujoco.set_mju_user_warning(seen.append)
    try:
        mj_engine.route_messages()
        model = mujoco.MjModel.from_xml_string(mj_engine.mjcf(_mj(), params, 0.001))
        data = mujoco.MjData(model)
        data.qvel[0] = 1e11
        mujoco.mj_step(model, data)
        assert len(seen) == 1 and "QVEL" in seen[0]
    finally:
        mujoco.set_mju_user_warning(ours)


def test_delay_and_noise_come_from_the_base_class(params, nominal):
    plant = MujocoPlant(_mj(delay_periods=1), params)
    x, u0, u1 = np.array([0.2, 0.0, 0.1, 0.0]), np.array([1.0, 0.5]), np.array([30.0, -5.0])
    plant.reset(u_initial=u0)
    np.testing.assert_array_equal(plant.step(x, u1), nominal.step(x, u0))
    np.testing.assert_array_equal(plant.step(x, u0), nominal.step(x, u1))


def test_missing_mujoco_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` now raises ImportError
    spec = importlib.util.spec_from_file_location("robotmpc.sim.plants._mujoco_unavailable", mj_engine.__file__)
    module = importlib.util.module_from_spec(spec)
    with pytest.raises(ImportError, match=r"pip install robotmpc\[mujoco\]"):
        spec.loader.exec_module(module)


# --- the closed loop ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["lq-late", "lm-late", "lmt-late", "lq-early", "lm-early", "lmt-early"])
def test_closed_loop_reproduces_the_model_plant(arm, name):
    """Every paper scenario, its [plant] engine set to MuJoCo through the
    scenario itself: the pinned model-plant result (J to 1e-6 relative)."""
    from robotmpc.experiments.runs import run_scenario
    from robotmpc.experiments.scenarios import paper_scenarios

    sc = next(s for s in paper_scenarios() if s.name == name).with_plant(PlantSpec(engine="mujoco"))
    pinned = tomllib.loads(PINNED.read_text())["scenarios"][name]
    result = run_scenario(sc, arm)
    assert result.plant["engine"] == "mujoco"
    s = result.summary
    assert s.J == pytest.approx(pinned["J"], rel=1e-6)  # seen: 6e-15 relative on lmt-late
    assert (s.verdict, s.saturated_steps, s.infeasible_steps) == (
        pinned["verdict"],
        pinned["saturated_steps"],
        pinned["infeasible_steps"],
    )
    assert s.max_tracking_error == pytest.approx(pinned["max_tracking_error"], abs=1e-6)
