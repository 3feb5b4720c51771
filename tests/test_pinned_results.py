"""The published results, pinned: a fresh `robotmpc reproduce` against tests/pinned/paper.toml.

An intended change of results is a reviewed edit of that file (``make pin``
regenerates it and prints the diff); an unintended one fails here, with every
number that moved. The docs' reproduction page must quote the same numbers: its tables
are made from the records in docs/measured/paper-*/, which must agree with the pinned file.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from pinned.extract import TOLERANCES, compare, load_pinned, pinned_view

from robotmpc.experiments.scenarios import paper_scenarios

DOCS = Path(__file__).resolve().parents[1] / "docs"
RECORDS = sorted((DOCS / "measured").glob("paper-*"))


@pytest.fixture(scope="module")
def pinned():
    return load_pinned()


@pytest.fixture(scope="module")
def fresh(reproduced):
    """The pinned view of the results as `reproduce` wrote them to disk."""
    out, _ = reproduced
    return pinned_view(json.loads((out / "results.json").read_text()))


def test_fresh_reproduction_matches_the_pinned_results(fresh, pinned):
    differences = compare(fresh, pinned)
    assert not differences, (
        "the published results moved (if intended: `make pin`, review and commit "
        "tests/pinned/paper.toml):\n" + "\n".join(differences)
    )


def test_the_pinned_file_covers_every_paper_scenario_claim_and_window(pinned):
    assert set(pinned["scenarios"]) == {s.name for s in paper_scenarios()}
    assert set(pinned["claims"]) == {
        "lq-unstable-late",
        "lm-stable-late",
        "lmt-stable-late",
        "lmt-cheaper-than-lm-late",
        "alpha-returns-to-zero",
        "lm-fails-early",
        "lmt-stable-early",
    }
    assert set(pinned["sweep"]) == {"late", "early"}
    for w in pinned["sweep"].values():
        assert {"lq", "lm", "lmt"} <= set(w)


# The comparison itself must be able to fail, at its stated tolerances.
@pytest.mark.parametrize(
    "path, value, caught",
    [
        (("scenarios", "lm-late", "J"), 39980.05105119254 * (1 + 2e-6), True),
        (("scenarios", "lm-late", "J"), 39980.05105119254 * (1 + 2e-7), False),
        (("scenarios", "lm-late", "max_tracking_error"), 0.5348160181144397 + 2e-6, True),
        (("scenarios", "lm-late", "max_tracking_error"), 0.5348160181144397 + 2e-7, False),
        (("scenarios", "lm-late", "saturated_steps"), 17, True),
        (("scenarios", "lm-late", "verdict"), "not-settled", True),
        (("claims", "lm-fails-early", "holds"), True, True),
        (("sweep", "late", "lmt", "limit"), 0.34113281250000005 + 2e-5, True),
        (("sweep", "late", "lmt", "grid"), "0.00-0.36 stable; 0.38 excursion; 0.40-0.60 diverged", True),
    ],
)
def test_compare_catches_a_change_beyond_tolerance(pinned, path, value, caught):
    import copy

    fresh = copy.deepcopy(pinned)
    node = fresh
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    assert bool(compare(fresh, pinned)) is caught


def test_compare_reports_missing_and_extra_keys(pinned):
    import copy

    fresh = copy.deepcopy(pinned)
    del fresh["scenarios"]["lq-late"]["J"]
    fresh["scenarios"]["lq-late"]["new"] = 1
    lines = compare(fresh, pinned)
    assert any("lq-late.J" in line and "missing" in line for line in lines)
    assert any("lq-late.new" in line and "not pinned" in line for line in lines)


def test_tolerances_are_the_documented_ones():
    assert TOLERANCES == {"J_rel": 1e-6, "error_abs": 1e-6, "value_abs": 1e-6}


# ------------------------------------------------- the docs quote them


def _first_of_each(grid: str) -> dict[str, str]:
    """First grid amplitude of each verdict, from the pinned run string."""
    first = {}
    for part in grid.split("; "):
        span, verdict = part.split(" ")
        first.setdefault(verdict, span.split("-")[0])
    return first


def test_the_docs_records_quote_the_pinned_numbers(pinned):
    from robotmpc.report import render

    assert RECORDS, "docs/measured/ keeps a paper reproduction's records"
    text = render(RECORDS[-1:])
    figures = {s.name: s.figure for s in paper_scenarios()}
    for name, s in pinned["scenarios"].items():
        row = (
            f"| {name} | {s['controller'].upper()} | {figures[name]} | {s['verdict']} | {s['J']:.0f} | "
            f"{s['max_tracking_error']:.3f} | {s['saturated_steps']} | {s['infeasible_steps']} |"
        )
        assert row in text, f"the docs' run table should have the row {row}"
    for cid, c in pinned["claims"].items():
        m = re.search(rf"^\| `{re.escape(cid)}` \| ([^|]*)\|", text, re.M)
        assert m, f"the docs' claim table has no row for {cid}"
        assert m.group(1).strip().startswith("yes" if c["holds"] else "**no**"), cid
    change = pinned["claims"]["lmt-cheaper-than-lm-late"]["numbers"]["change_percent"]
    assert f"{change:+.2f}%" in text
    for wname, w in pinned["sweep"].items():
        row = re.search(rf"^\| {wname} {w['t_on']:g}-{w['t_off']:g} s \|(.*)\|$", text, re.M)
        assert row, f"the docs' sweep table has no row for {wname}"
        limits = [float(v) for v in re.findall(r"([0-9.]+) \(unstable at", row.group(1))]
        assert limits == [round(w[c]["limit"], 4) for c in ("lq", "lm", "lmt")], wname
        for c in ("lq", "lm", "lmt"):
            first = _first_of_each(w[c]["grid"])
            last = w[c]["grid"].split("; ")[-1].split(" ")[0].split("-")[-1]
            cells = [first.get(v, f"none up to {last}") for v in ("not-settled", "excursion", "diverged")]
            row = f"| {wname} | {c.upper()} | " + " | ".join(cells) + " |"
            assert row in text, f"the docs' failure table should have the row {row}"


def test_the_reproduction_page_includes_the_records_tables():
    page = (DOCS / "reproduction.md").read_text()
    name = RECORDS[-1].name
    for fragment in ("results", "sweep"):
        assert f"_generated/{name}/{fragment}.md" in page
