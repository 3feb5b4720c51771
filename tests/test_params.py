import dataclasses

import pytest

from robotmpc import ArmParams


def test_defaults_are_the_papers_uniform_rods():
    p = ArmParams()
    assert (p.m1, p.m2, p.l1, p.l2, p.g, p.dt) == (5.0, 4.5, 0.43, 0.43, 9.81, 0.01)
    assert p.lc1 == pytest.approx(0.215) and p.lc2 == pytest.approx(0.215)
    assert p.I1 == pytest.approx(5.0 * 0.43**2 / 12) and p.I2 == pytest.approx(4.5 * 0.43**2 / 12)


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        ArmParams().m1 = 1.0


@pytest.mark.parametrize(
    "field, value",
    [
        ("m1", 0.0),
        ("m2", -1.0),
        ("l1", 0.0),
        ("l2", -0.1),
        ("I1", 0.0),
        ("I2", -1e-3),
        ("lc1", -0.1),
        ("dt", 0.0),
        ("g", -9.81),
        ("m1", float("nan")),
        ("dt", float("inf")),
        ("substeps", 0),
        ("plant_substeps", 2.5),
        ("m1", "5"),
    ],
)
def test_invalid_field_is_named(field, value):
    with pytest.raises(ValueError, match=field):
        ArmParams(**{field: value})


def test_centre_of_mass_beyond_link_rejected():
    with pytest.raises(ValueError, match="lc2"):
        ArmParams(lc2=0.5)


def test_digest_depends_on_every_parameter():
    base = ArmParams().digest()
    assert ArmParams(m2=4.6).digest() != base
    assert ArmParams(dt=0.005).digest() != base
    assert ArmParams().digest() == base
