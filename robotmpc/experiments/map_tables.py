"""Margin maps as tables: one map over its onsets, several side by side.

`robotmpc.report` renders ``robotmpc.map/1`` records with these (the
docs' studies and rollout pages; ``benchmarks/policy_table.py``).
"""

from __future__ import annotations

import numpy as np

from .margin_map import lmt_vs_lm


def map_summary(m: dict) -> str:
    """Each controller's margin over a map's onsets, per channel.

    Parameters
    ----------
    m : dict
        A ``robotmpc.map/1`` record.

    Returns
    -------
    str
        One row per channel: the median [min, max] margin of each
        controller and, with LM and LMT both mapped, at how many onsets
        LMT is above, below and within the bisection's resolution of LM.
    """
    ctrls = m["controllers"]
    both = "lm" in ctrls and "lmt" in ctrls
    lines = [
        "| channel | "
        + " | ".join(f"{c.upper()} median [min, max]" for c in ctrls)
        + (" | LMT - LM |" if both else " |"),
        "|---|" + "---|" * (len(ctrls) + both),
    ]
    for ch, e in m["channels"].items():
        cells = []
        for c in ctrls:
            x = np.asarray(e["margins"][c], dtype=float)
            cells.append(f"{float(np.median(x)):.4f} [{x.min():.4f}, {x.max():.4f}]")
        if both:
            widths = [b[1] - b[0] for c in ("lm", "lmt") for b in e["brackets"][c] if b[1] is not None]
            res = max(widths) if widths else 0.0
            d = np.asarray(e["margins"]["lmt"], dtype=float) - np.asarray(e["margins"]["lm"], dtype=float)
            cmp_ = lmt_vs_lm({"lmt_minus_lm": d.tolist()}, res)
            cells.append(
                f"above at {cmp_['above']}, below at {cmp_['below']}, within {res:.4f} at {cmp_['tied']}; "
                f"mean {cmp_['mean']:+.4f}, range {d.min():+.3f}..{d.max():+.3f}"
            )
        lines.append(f"| {ch} [{e['units']}] | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def policy_markdown(maps: list[tuple[str, dict]], reference: float = 0.389) -> str:
    """Several margin maps side by side: each interpolating controller's
    margins, and the onsets where it falls below LQ.

    Parameters
    ----------
    maps : list of (str, dict)
        A label and a ``robotmpc.map/1`` record with LQ among its
        controllers, per row group.
    reference : float
        The state margin the medians are compared with (the paper's LMT
        under ``saturate``, 0.389, by default).

    Returns
    -------
    str
        One row per map, channel and interpolating controller: the median
        [min, max] margin, LQ's median, the onsets where it is below LQ by
        more than the bisection's resolution there (the wider of the two
        brackets), and on the state channel the median against
        ``reference``.

    Raises
    ------
    ValueError
        A map without LQ margins.
    """
    lines = [
        f"| policy | channel | controller | margin, median [min, max] | LQ, median | onsets below LQ | state vs {reference:g} |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, record in maps:
        for channel, data in record["channels"].items():
            margins, brackets = data["margins"], data["brackets"]
            if "lq" not in margins:
                raise ValueError(f"{label}: the map has no LQ margins to compare with")
            lq = np.asarray(margins["lq"], dtype=float)
            lq_width = np.asarray([hi - lo for lo, hi in brackets["lq"]])
            for name in (c for c in margins if c in ("lm", "lmt")):
                x = np.asarray(margins[name], dtype=float)
                width = np.maximum(lq_width, [hi - lo for lo, hi in brackets[name]])
                below = [i for i in range(x.size) if x[i] < lq[i] - width[i] - 1e-12]
                short = [f"{record['onsets'][i]:g} s ({x[i] - lq[i]:+.3f})" for i in below]
                if len(below) > 8:  # a summary: where, and by how much at most
                    on = [record["onsets"][i] for i in below]
                    short = [f"from {min(on):g} to {max(on):g} s, by up to {min(x[i] - lq[i] for i in below):+.3f}"]
                med = float(np.median(x))
                vs = f"{100 * (med / reference - 1):+.1f}%" if channel == "state" else ""
                lines.append(
                    f"| {label} | {channel} | {name.upper()} | {med:.4f} [{x.min():.4f}, {x.max():.4f}] | "
                    f"{float(np.median(lq)):.4f} | {len(below)} of {x.size}"
                    + (f": {', '.join(short)}" if short else "")
                    + f" | {vs} |"
                )
    return "\n".join(lines)
