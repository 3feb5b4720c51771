"""The robustness study on mismatched plants (MuJoCo), on a reduced set:
the issue's targets for offset-free tracking, the study's table and the
bisections' logic."""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")

from robotmpc.experiments import robustness as rb  # noqa: E402
from robotmpc.experiments.scenarios import paper_scenarios  # noqa: E402


@pytest.fixture(scope="module")
def scenarios():
    return {s.name: s for s in paper_scenarios()}


@pytest.fixture(scope="module")
def payload_study(arm, la, scenarios):
    return rb.study(
        {"late": scenarios["lmt-late"], "early": scenarios["lmt-early"]},
        arm,
        la,
        controllers=("lmt",),
        cases=["payload-1kg", "m2+20%"],
        progress=False,
    )


def _row(study, case, dist, ctrl, on):
    rows = [
        r
        for r in study["rows"]
        if (r["case"], r["disturbance"], r["controller"], r["offset_free"]) == (case, dist, ctrl, on)
    ]
    assert len(rows) == 1
    return rows[0]


def test_the_study_runs_every_combination(payload_study):
    assert len(payload_study["rows"]) == 2 * 3 * 1 * 2
    assert set(payload_study["disturbances"]) == {"none", "late", "early"}
    assert payload_study["cases"]["payload-1kg"]["plant"]["payload_kg"] == 1.0
    assert payload_study["cases"]["payload-1kg"]["plant"]["engine"] == "mujoco"


def test_a_1kg_payload_leaves_an_offset_that_offset_free_tracking_removes(payload_study):
    """Issue 9's targets: steady error ~0.094 rad without, <= 0.002 rad with."""
    off = _row(payload_study, "payload-1kg", "none", "lmt", False)
    on = _row(payload_study, "payload-1kg", "none", "lmt", True)
    assert 0.09 < off["steady_error"] < 0.1 and off["verdict"] == "not-settled"
    assert on["steady_error"] <= 0.002 and on["verdict"] == "stable"


def test_m2_plus_20_percent_settles_with_offset_free_tracking(payload_study):
    off = _row(payload_study, "m2+20%", "none", "lmt", False)
    on = _row(payload_study, "m2+20%", "none", "lmt", True)
    assert off["verdict"] == "not-settled" and off["steady_error"] > 0.02
    assert on["verdict"] == "stable" and on["max_tracking_error"] < 0.02


def test_the_markdown_has_a_row_per_case_and_disturbance(payload_study):
    md = rb.robustness_markdown({"study": payload_study})
    for case in ("payload-1kg", "m2+20%"):
        for d in ("none", "late", "early"):
            assert f"| {case} | {d} |" in md


def test_largest_tracked_payload_brackets_by_bisection(arm, la, scenarios):
    """LQ tracks within 0.02 rad up to ~0.19 kg without offset-free (measured:
    bracket [0.1875, 0.2031] kg); bisecting [0, 0.5] twice by hand: 0.5 no,
    0.25 no, 0.125 yes -> [0.125, 0.25]."""
    out = rb.largest_tracked_payload(scenarios["lmt-late"], arm, la, controllers=("lq",), hi=0.5, steps=2)
    assert out["limits"]["lq"]["off"] == [0.125, 0.25]
    assert out["limits"]["lq"]["on"][0] >= 0.25  # offset-free tracks more


def test_payload_rejection_against_the_ideal(arm, la, scenarios, payload_arm_dir):
    """1 kg payload, late window, a = 0.15: stable when the payload is known
    exactly (the ideal), not with the estimator (a finding, README)."""
    out = rb.payload_rejection(
        scenarios["lmt-late"],
        arm,
        la,
        controllers=("lmt",),
        grid=[0.0, 0.15],
        bisection_steps=0,
        progress=False,
        directory=payload_arm_dir,  # the ideal arm and its cycle: built there by ideal_arm (tests/conftest.py)
    )
    grid = {m: dict(zip(v["grid"]["lmt"]["amplitude"], v["grid"]["lmt"]["verdict"])) for m, v in out["modes"].items()}
    assert grid["ideal"][0.15] == "stable"
    assert grid["with"][0.0] == "stable" and grid["with"][0.15] != "stable"
    assert grid["without"][0.0] == "not-settled"


def test_unknown_case_is_refused():
    with pytest.raises(ValueError, match="unknown robustness case"):
        rb.case_spec("payload-9kg")


def test_a_controller_of_an_arm_built_elsewhere_finds_its_cycle_there_and_the_linear_algebra_as_usual(params, tmp_path):
    """The C cycle is looked up in the arm's build directory; the linear
    algebra (which that directory need not hold) in the default one."""
    import numpy as np

    from robotmpc import Arm
    from robotmpc.control import LMT
    from robotmpc.native.model_codegen import build_arm
    from robotmpc.sim.plants import lumped_payload

    lumped = lumped_payload(params, 0.5)
    build_arm(lumped, directory=tmp_path)  # the arm only: no cycle, no linear algebra there
    arm = Arm(lumped, directory=tmp_path, build="never")  # never: no first-use build of its cycle either
    with pytest.warns(RuntimeWarning, match="no C cycle is built"):
        ctrl = LMT(arm=arm)
    assert ctrl.backend == "python"
    assert np.isfinite(ctrl.compute(np.zeros(4), np.zeros((50, 2)), x=np.zeros(4), u_prev=np.zeros(2)).du).all()
