"""The plant interface: what every engine shares (delay, noise, external
torque), the mismatched plant's description, and its scenario section."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robotmpc import ArmParams
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.scenario_schema import ScenarioError
from robotmpc.experiments.scenarios import load_scenario
from robotmpc.model.symbolic import build_functions
from robotmpc.sim.plants import ModelPlant, Plant, PlantSpec, lumped_payload, plant_params


class Echo(Plant):
    """An engine that records what reaches the joints and returns x + 1."""

    def __init__(self, spec):
        self.seen = []
        super().__init__(spec, 0.01)

    def _advance(self, x, u):
        self.seen.append(u.copy())
        return x + 1.0

    def to_dict(self):
        return {"engine": "echo"}


def test_the_actuation_delay_shifts_the_torque_by_whole_periods():
    p = Echo(PlantSpec(delay_periods=2))
    p.reset(u_initial=[7.0, -7.0])
    x = np.zeros(4)
    for k in range(5):
        p.step(x, np.array([k, 10.0 * k]), external=np.array([0.5, 0.5]) if k == 3 else None)
    # Periods 0 and 1 get u_initial; then u_0, u_1, ...; the external torque is not delayed.
    np.testing.assert_array_equal(np.array(p.seen), [[7, -7], [7, -7], [0, 0], [1.5, 10.5], [2, 20]])
    p.reset(u_initial=[1.0, 1.0])
    p.step(x, np.array([5.0, 5.0]))
    np.testing.assert_array_equal(p.seen[-1], [1.0, 1.0])  # reset refills the line


def test_without_delay_the_torque_goes_straight_through():
    p = Echo(PlantSpec())
    p.step(np.zeros(4), np.array([3.0, 4.0]), external=np.array([1.0, -1.0]))
    np.testing.assert_array_equal(p.seen[0], [4.0, 3.0])


def test_measurement_noise_is_seeded_gaussian_and_absent_by_default():
    x = np.array([0.1, 0.2, 0.3, 0.4])
    quiet = Echo(PlantSpec())
    assert quiet.measure(x) is x
    std = (0.0, 0.01, 0.0, 0.02)
    p = Echo(PlantSpec(noise_std=std, noise_seed=5))
    a = np.array([p.measure(x) for _ in range(20000)]) - x
    p.reset()
    b = np.array([p.measure(x) for _ in range(20000)]) - x
    np.testing.assert_array_equal(a, b)  # reset restarts the same sequence
    np.testing.assert_array_equal(a[:, [0, 2]], 0.0)  # only the noisy states move
    np.testing.assert_allclose(a.std(axis=0)[[1, 3]], [0.01, 0.02], rtol=0.03)
    np.testing.assert_allclose(a.mean(axis=0)[[1, 3]], 0.0, atol=5e-4)
    other = Echo(PlantSpec(noise_std=std, noise_seed=6))
    assert not np.array_equal(other.measure(x), a[0] + x)


def test_the_nominal_model_plant_is_the_arms_own_plant_step(arm):
    plant = ModelPlant(PlantSpec(), arm.params, arm=arm)
    assert plant.arm is arm
    rng = np.random.default_rng(2)
    for _ in range(5):
        x, u = rng.uniform(-1, 1, 4), rng.uniform(-10, 10, 2)
        np.testing.assert_array_equal(plant.step(x, u), arm.plant_step(x, u))


def test_a_payload_lumped_into_link_2_matches_statics_and_the_rod_inertia():
    """Independent of the lumping formula: the gravity torque at joint 2 with
    the arm horizontal is g (m2 lc2 + mp r), and the inertia about joint 2 is
    the rod's m2 l2^2 / 3 plus mp r^2."""
    p = ArmParams()
    for mp, offset in ((1.0, 0.0), (2.0, -0.1), (0.5, -0.43)):
        lumped = lumped_payload(p, mp, offset)
        r = p.l2 + offset
        f = build_functions(lumped, prefix="lump")["inverse_dynamics"]
        zero = np.zeros(2)
        tau = np.array(f(zero, zero, zero)).ravel()
        assert tau[1] == pytest.approx(p.g * (p.m2 * p.l2 / 2 + mp * r), rel=1e-12)
        # a unit acceleration of joint 2 alone, at rest: tau2 - gravity = D22, the inertia about joint 2
        tau_acc = np.array(f(zero, zero, np.array([0.0, 1.0]))).ravel() - tau
        assert tau_acc[1] == pytest.approx(p.m2 * p.l2**2 / 3 + mp * r**2, rel=1e-12)
    assert lumped_payload(p, 0.0) is p


def test_mass_scales_scale_mass_and_inertia_of_each_link():
    p = ArmParams()
    q = plant_params(PlantSpec(m1_scale=0.5, m2_scale=1.2), p)
    assert (q.m1, q.I1, q.m2, q.I2) == pytest.approx((2.5, p.I1 * 0.5, 5.4, p.I2 * 1.2))
    assert (q.lc1, q.lc2, q.l1, q.l2) == (p.lc1, p.lc2, p.l1, p.l2)
    assert plant_params(PlantSpec(), p) is p


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"engine": "bullet"}, "plant.engine must be one of"),
        ({"payload_kg": -1.0}, "plant.payload_kg"),
        ({"payload_kg": float("nan")}, "plant.payload_kg"),
        ({"m2_scale": 0.0}, "plant.m2_scale"),
        ({"viscous": (0.1,)}, "plant.viscous must be a list of 2"),
        ({"coulomb": (0.1, -0.1), "engine": "mujoco"}, "plant.coulomb entries"),
        ({"noise_std": (0, 0, 0)}, "plant.noise_std must be a list of 4"),
        ({"noise_seed": 1.5}, "plant.noise_seed"),
        ({"delay_periods": -1}, "plant.delay_periods"),
        ({"delay_periods": True}, "plant.delay_periods"),
        ({"friction": "file"}, "plant.friction must be one of"),
        ({"friction": "urdf", "viscous": (0.5, 0.5)}, 'plant.friction = "urdf" takes'),
        ({"payload_offset": "far"}, "plant.payload_offset"),
    ],
)
def test_bad_plant_specs_fail_naming_the_key(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PlantSpec(**kwargs)


def test_a_payload_behind_the_joint_is_refused():
    with pytest.raises(ValueError, match="behind the joint"):
        lumped_payload(ArmParams(), 1.0, -0.5)


def test_nominal_means_no_change_whatever_the_engine():
    assert PlantSpec().nominal and PlantSpec(engine="mujoco").nominal
    assert not PlantSpec(payload_kg=1.0).nominal and not PlantSpec(delay_periods=1).nominal


# ------------------------------------------------------------ scenario files

BASE = (PAPER_SCENARIO_DIR / "lmt-late.toml").read_text()


def _with_plant(tmp_path, section: str):
    p = tmp_path / "s.toml"
    p.write_text(BASE + "\n[plant]\n" + section + "\n")
    return p


def test_a_plant_section_is_read_key_by_key(tmp_path):
    sc = load_scenario(
        _with_plant(
            tmp_path,
            'engine = "mujoco"\npayload_kg = 1\npayload_offset = -0.05\n'
            "viscous = [0.5, 0.25]\ncoulomb = [0.1, 0.0]\nm1_scale = 1.1\nm2_scale = 0.8\n"
            "noise_std = [0.0, 0.01, 0.0, 0.01]\nnoise_seed = 3\ndelay_periods = 1",
        )
    )
    assert sc.plant == PlantSpec("mujoco", 1.0, -0.05, (0.5, 0.25), (0.1, 0.0), 1.1, 0.8, (0.0, 0.01, 0.0, 0.01), 3, 1)
    # The controller's model and the nominal torques keep the [arm] model.
    assert sc.arm == ArmParams()
    assert load_scenario(PAPER_SCENARIO_DIR / "lmt-late.toml").plant == PlantSpec()


@pytest.mark.parametrize(
    "section, message",
    [
        ("payload = 1.0", "unknown key 'payload' in \\[plant\\]"),
        ('payload_kg = "1"', "\\[plant\\] payload_kg must be float"),
        ("delay_periods = 0.5", "\\[plant\\] delay_periods must be int"),
        ("coulomb = [0.5, -0.5]", "\\[plant\\] plant.coulomb entries"),
        ('engine = "mujoco"\nnoise_std = [0.1, 0.1]', "\\[plant\\] plant.noise_std must be a list of 4"),
        ("m2_scale = -0.2", "\\[plant\\] plant.m2_scale"),
    ],
)
def test_bad_plant_sections_fail_naming_the_file_section_and_key(tmp_path, section, message):
    path = _with_plant(tmp_path, section)
    with pytest.raises(ScenarioError, match=message) as exc:
        load_scenario(path)
    assert str(path) in str(exc.value)


def test_a_run_record_holds_both_models(arm, tmp_path):
    from robotmpc.experiments.runs import run_record, run_scenario

    sc = load_scenario(_with_plant(tmp_path, "delay_periods = 1\nnoise_std = [0.0, 0.001, 0.0, 0.001]"))
    sc = dataclasses.replace(
        sc, duration=2.0, disturbance=dataclasses.replace(sc.disturbance, channel="none", amplitude=())
    )
    rec = run_record(sc, run_scenario(sc, arm))
    assert rec["config"]["arm"] == ArmParams().to_dict()
    plant = rec["config"]["plant"]
    assert plant["engine"] == "model" and plant["arm"] == ArmParams().to_dict()
    assert plant["spec"]["delay_periods"] == 1 and plant["spec"]["noise_std"] == [0.0, 0.001, 0.0, 0.001]
    # Delay and noise really acted: the run differs from the nominal plant's.
    plain = run_scenario(dataclasses.replace(sc, plant=PlantSpec()), arm)
    assert rec["summary"]["J"] != plain.summary.J
