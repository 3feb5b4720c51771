"""What `robotmpc reproduce` cites of the margin map and the study ("Beyond one configuration").

When ``robotmpc map --out DIR/map`` and ``robotmpc study --out DIR/study``
have been run into the reproduction's directory, ``results.md`` quotes their
headlines, so the verdict on each claim rests on more than one
configuration; files of another schema are named and ignored.
"""

from __future__ import annotations

from pathlib import Path

BEYOND = {"map": ("map/map.json", "robotmpc.map/1"), "study": ("study/study.json", "robotmpc.study/1")}
HEADLINE_CLAIMS = (
    "lm-fails-lmt-holds-early",
    "lm-fails-lmt-holds",
    "lmt-fails-lm-holds",
    "lmt-cheaper-than-lm",
    "lq-fails-lmt-holds",
)


def beyond(out: Path) -> dict:
    """The margin map's and the study's headlines, when ``robotmpc map --out
    OUT/map`` and ``robotmpc study --out OUT/study`` have been run (files of
    another schema are ignored and said so)."""
    import json

    found = {}
    for key, (rel, schema) in BEYOND.items():
        path = out / rel
        if not path.is_file():
            continue
        try:
            data = json.loads(path.read_text())
        except ValueError:
            found[key] = {"file": rel, "error": "not valid JSON"}
            continue
        if data.get("schema") != schema:
            found[key] = {"file": rel, "error": f"schema {data.get('schema')!r}, expected {schema!r}"}
            continue
        if key == "map":
            from .margin_map import lmt_vs_lm

            found[key] = {
                "file": rel,
                "onsets": len(data["onsets"]),
                "paper_windows": data["paper_windows"],
                "channels": {
                    ch: {
                        "lmt_vs_lm": lmt_vs_lm(e, 1e-12),
                        "at_paper_windows": {
                            w: {c: e["margins"][c][data["onsets"].index(a)] for c in data["controllers"]}
                            for w, (a, _) in data["paper_windows"].items()
                            if a in data["onsets"]
                        },
                    }
                    for ch, e in data["channels"].items()
                    if "lmt_minus_lm" in e
                },
            }
        else:
            found[key] = {
                "file": rel,
                "study": data["study"],
                "samples": data["samples"],
                "seed": data["seed"],
                "valid_samples": data["valid_samples"],
                "claims": {c: data["claims"][c] for c in HEADLINE_CLAIMS if c in data["claims"]},
            }
    return found


def beyond_markdown(b: dict) -> list[str]:
    lines = []
    m = b.get("map")
    if m is None:
        lines.append(
            "No margin map here: `robotmpc map --out DIR/map` (then `robotmpc reproduce` again) adds "
            "each controller's margin against the disturbance onset."
        )
    elif "error" in m:
        lines.append(f"`{m['file']}` was not read: {m['error']}.")
    else:
        lines.append(f"**Margin map** ([map.md](map/map.md), {m['onsets']} onsets):")
        for ch, e in m["channels"].items():
            d = e["lmt_vs_lm"]
            at = "; ".join(
                f"{w}: " + ", ".join(f"{c.upper()} {v:.4f}" for c, v in vals.items())
                for w, vals in e["at_paper_windows"].items()
            )
            lines.append(
                f"- `{ch}`: LMT's margin above LM's at {d['above']} onsets, below at {d['below']}, "
                f"equal at {d['tied']} (mean LMT - LM {d['mean']:+.4f})"
                + (f"; at the paper's windows {at}" if at else "")
            )
    lines.append("")
    s = b.get("study")
    if s is None:
        lines.append(
            "No study here: `robotmpc study --out DIR/study` (then `robotmpc reproduce` again) adds the "
            "fraction of sampled configurations in which each claim holds."
        )
    elif "error" in s:
        lines.append(f"`{s['file']}` was not read: {s['error']}.")
    else:
        lines.append(
            f"**Study** `{s['study']}` ([study.md](study/study.md), {s['samples']} samples, seed {s['seed']}, "
            f"{s['valid_samples']} valid): the claims hold in this fraction of the sampled configurations "
            f"[95% Wilson interval]:"
        )
        for cid, c in s["claims"].items():
            frac = (
                "-"
                if c["holds"] is None
                else (f"{100 * c['holds']:.1f}% [{100 * c['ci_low']:.1f}, {100 * c['ci_high']:.1f}]")
            )
            lines.append(f"- `{cid}`: {frac} of {c['n']} ({c['text']})")
    return lines
