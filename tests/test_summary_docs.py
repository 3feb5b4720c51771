"""A run summary says what its counts count (issue 32, item 7): `Summary`'s docstring lists
every field, and "saturated" is defined there as the loop counts it (tests/test_loop_wiring.py
checks the count itself: a command on the limit is not counted, one 2e-9 N m past it is)."""

from __future__ import annotations

import dataclasses
import re

from robotmpc.sim.outcome import Summary
from robotmpc.sim.simulation import SATURATION_TOL


def _parameters(doc: str) -> dict[str, str]:
    """numpydoc ``Parameters``: each name (``a, b : type`` gives both) and its description."""
    section = doc.split("Parameters\n    ----------\n", 1)[1]
    out, names = {}, []
    for line in section.splitlines():
        head = re.match(r"    (\w[\w, ]*) : ", line)
        if head:
            names = [n.strip() for n in head.group(1).split(",")]
            for n in names:
                out[n] = ""
        elif line.startswith("        "):
            for n in names:
                out[n] += " " + line.strip()
    return out


def test_the_summary_documents_every_field():
    documented = _parameters(Summary.__doc__)
    assert set(documented) == {f.name for f in dataclasses.fields(Summary)}
    assert all(text.strip() for text in documented.values())


def test_saturated_is_defined_as_clipping_past_the_limit_not_a_command_on_it():
    text = " ".join(_parameters(Summary.__doc__)["saturated_steps"].split())
    assert "command before clipping" in text and "exceeded its limit" in text
    assert SATURATION_TOL == 1e-9 and "1e-9 N m" in text and "SATURATION_TOL" in text
    assert "A command at its limit exactly is not clipped and not counted" in text
    assert "max_abs_u" in text  # why a run at its limit can show 0 here
