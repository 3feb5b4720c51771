"""The paper's claims: each asserted with its expected truth value, and the
claim logic checked on hand-built runs where each claim must flip."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from pinned.extract import compare, load_pinned

from robotmpc.experiments.reproduce import evaluate_claims

# What this reproduction finds (docs/reproduction.md). A change of
# any of these is a change of the project's published conclusion.
EXPECTED = {
    "lq-unstable-late": True,
    "lm-stable-late": True,
    "lmt-stable-late": True,
    "lmt-cheaper-than-lm-late": True,
    "alpha-returns-to-zero": True,
    "lm-fails-early": False,  # the refuted claim: LM is stable in the early window
    "lmt-stable-early": True,
}


@pytest.fixture(scope="module")
def claims(reproduced):
    return {c["id"]: c for c in reproduced[1]["claims"]}


@pytest.mark.parametrize("cid", list(EXPECTED))
def test_claim_has_its_expected_truth_value_and_evidence(claims, cid):
    c = claims[cid]
    assert c["holds"] is EXPECTED[cid], c["evidence"]
    pinned = load_pinned()["claims"][cid]["numbers"]
    numbers = {k: v for k, v in c["numbers"].items() if v is not None}
    assert not compare(numbers, pinned, cid)


def test_the_evidence_numbers_read_as_the_docs_say(claims):
    """The headline evidence, literally (docs/reproduction.md's prose)."""
    n = claims["lmt-cheaper-than-lm-late"]["numbers"]
    assert round(n["change_percent"], 2) == -0.79 and n["both_stable"] is True
    a = claims["alpha-returns-to-zero"]["numbers"]
    assert a["zero_before"] and a["zero_after"] and a["max_in_window"] == 1.0
    assert a["last_nonzero_t"] == pytest.approx(3.54, abs=1e-9)
    lq = claims["lq-unstable-late"]["numbers"]
    assert lq["verdict"] == "excursion" and lq["saturated_steps"] == 71
    assert round(lq["max_tracking_error"], 2) == 2.03
    e = claims["lm-fails-early"]["numbers"]
    assert (e["verdict"], e["saturated_steps"], e["infeasible_steps"]) == ("stable", 0, 0)


# ------------------------------------------------- the claim logic, by hand

DT = 0.01
T = np.round(np.arange(600) * DT, 10)


def _record(verdict="stable", J=1000.0, saturated=0, infeasible=0, alpha=None, t_on=3.2, t_off=3.4):
    summary = {
        "J": J,
        "stable": verdict == "stable",
        "verdict": verdict,
        "saturated_steps": saturated,
        "infeasible_steps": infeasible,
        "max_tracking_error": 0.5,
        "final_tracking_error": 1e-7,
        "diverged_at": None,
    }
    alpha = np.zeros(600) if alpha is None else alpha
    return {
        "summary": summary,
        "config": {
            "dt": DT,
            "disturbance": {"t_on": t_on, "t_off": t_off},
            "stability": {"settle_time": 1.0, "settle_bound": 0.02, "diverge_bound": 1.0, "abort_bound": 3.0},
        },
        "trace": {"t": T.tolist(), "alpha": alpha.tolist()},
    }


def _paper_like():
    """Hand-built runs in which every claim holds."""
    alpha = np.zeros(600)
    alpha[325:350] = 0.5  # rises in the window (3.2-3.4 s), back to 0 by 3.5 s
    return {
        "lq-late": _record("excursion", 9000.0, saturated=40),
        "lm-late": _record("stable", 4000.0, saturated=10, infeasible=10, alpha=alpha),
        "lmt-late": _record("stable", 3900.0),
        "lq-early": _record("stable", 2000.0),
        "lm-early": _record("not-settled", 2500.0, saturated=3, infeasible=3, t_on=0.75, t_off=0.95),
        "lmt-early": _record("stable", 2400.0, t_on=0.75, t_off=0.95),
    }


def _holds(records):
    return {c["id"]: c["holds"] for c in evaluate_claims(records)}


def test_every_claim_holds_on_runs_built_to_satisfy_it():
    assert _holds(_paper_like()) == dict.fromkeys(EXPECTED, True)


def _edit(name, **summary):
    recs = _paper_like()
    recs[name]["summary"].update(summary)
    if "verdict" in summary:
        recs[name]["summary"]["stable"] = summary["verdict"] == "stable"
    return recs


LATE_PAIR = {"lm-stable-late", "lmt-cheaper-than-lm-late"}


@pytest.mark.parametrize(
    "records, failing",
    [
        (_edit("lq-late", verdict="stable"), {"lq-unstable-late"}),
        (_edit("lq-late", saturated_steps=0), {"lq-unstable-late"}),  # unstable, but not through saturation
        (_edit("lm-late", verdict="not-settled"), LATE_PAIR),  # the cost comparison is void unless both stable
        (_edit("lmt-late", verdict="excursion"), {"lmt-stable-late", "lmt-cheaper-than-lm-late"}),
        (_edit("lmt-late", J=4000.0), {"lmt-cheaper-than-lm-late"}),  # equal cost is not cheaper
        (_edit("lmt-late", J=4100.0), {"lmt-cheaper-than-lm-late"}),
        (_edit("lm-early", verdict="stable"), {"lm-fails-early"}),
        (_edit("lm-early", infeasible_steps=0), {"lm-fails-early"}),
        (_edit("lm-early", saturated_steps=0), {"lm-fails-early"}),
        (_edit("lmt-early", verdict="not-settled"), {"lmt-stable-early"}),
    ],
)
def test_a_claim_flips_when_its_evidence_does(records, failing):
    h = _holds(records)
    assert {k for k, v in h.items() if not v} == failing


def _alpha_case(alpha):
    recs = _paper_like()
    recs["lm-late"]["trace"]["alpha"] = alpha.tolist()
    return _holds(recs)["alpha-returns-to-zero"]


def test_alpha_claim_boundaries():
    a = np.zeros(600)
    assert _alpha_case(a) is False  # never rises
    a[319] = 0.1
    assert _alpha_case(a) is False  # non-zero before t_on = 3.2 s (k = 320)
    a = np.zeros(600)
    a[340] = 0.1  # the first period after t_off counts as "during"
    assert _alpha_case(a) is True
    a = np.zeros(600)
    a[341] = 0.1  # two periods after: not during the window
    assert _alpha_case(a) is False
    a = np.zeros(600)
    a[330] = 1.0
    a[439] = 0.1  # still non-zero at 4.39 s, zero from 4.4 s: holds
    assert _alpha_case(a) is True
    a[440] = 0.1  # non-zero at t_off + settle_time = 4.4 s
    assert _alpha_case(a) is False


def test_claims_come_in_the_documented_order_with_text_and_evidence():
    out = evaluate_claims(_paper_like())
    assert [c["id"] for c in out] == list(EXPECTED)
    for c in out:
        assert c["text"] and c["evidence"] and isinstance(c["numbers"], dict)
    cheaper = next(c for c in out if c["id"] == "lmt-cheaper-than-lm-late")
    assert cheaper["numbers"]["change_percent"] == pytest.approx(-2.5)
    recs = copy.deepcopy(_paper_like())
    recs["lmt-late"]["summary"]["verdict"] = "excursion"
    void = next(c for c in evaluate_claims(recs) if c["id"] == "lmt-cheaper-than-lm-late")
    assert "void" in void["evidence"]
