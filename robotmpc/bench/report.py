"""The benchmark's printed report (`robotmpc.bench.latency` measures, this prints)."""

from __future__ import annotations

from ..control import PHASES


def table(result: dict) -> str:
    """The printed report of ``result``, a ``robotmpc.bench/1`` record (`run`).

    Parameters
    ----------
    result : dict
    """
    lines = [
        f"robotmpc bench: {result['machine']['cpu']}, {result['machine']['cores']} cores, "
        f"Python {result['machine']['python']}"
    ]
    lines += [f"  ({n})" for n in result["notes"]]
    head = (
        f"{'controller':<10} {'cycles':>7} {'min':>8} {'p50':>8} {'p99':>8} {'p99.9':>8} {'max':>9} "
        f"{'>10ms':>6} {'>1ms':>6} {'J':>10}   [us]"
    )
    lines += ["", head, "-" * len(head)]
    for c, d in result["controllers"].items():
        t = d["total_us"]
        lines.append(
            f"{c:<10} {result['cycles'][c]:>7} {t['min']:>8.1f} {t['p50']:>8.1f} {t['p99']:>8.1f} "
            f"{t['p999']:>8.1f} {t['max']:>9.1f} {d['misses_10ms']:>6} {d['misses_1ms']:>6} "
            + ("         -" if d["J"] is None else f"{d['J']:>10.0f}")
        )
    reasons = {}
    for c, d in result["controllers"].items():
        if d["J"] is None:
            reasons.setdefault(d.get("J_not_measured") or "no whole runs", []).append(c)
    for why, names in reasons.items():
        every = len(names) == len(result["controllers"])
        lines.append(f"J: not measured{'' if every else ' for ' + ', '.join(names)} ({why})")
    lines += ["", "phases p50 / p99 [us]:", f"{'controller':<10} " + " ".join(f"{p:>17}" for p in PHASES)]
    for c, d in result["controllers"].items():
        lines.append(
            f"{c:<10} " + " ".join(f"{d['phases_us'][p]['p50']:>8.1f}/{d['phases_us'][p]['p99']:<8.1f}" for p in PHASES)
        )
    if result["ratios"]:
        lines.append("")
        for k, v in result["ratios"].items():
            if isinstance(v, dict):
                lines.append(f"{k}: " + ", ".join(f"{s} {r:.3f}" for s, r in v.items()))
            else:
                lines.append(f"{k}: {v:.2f}")
    fl = result.get("c_floor")
    if fl:
        lines += [
            "",
            f"pure C floor ({'the six runs' if result.get('robot', 'paper') == 'paper' else 'the runs'} replayed in C, {fl['passes']} passes, no Python; "
            f"bit-identical to the Python calls: {fl['bit_identical_to_python_call']}) [us]:",
        ]
        for c, d in fl["controllers"].items():
            lines.append(
                f"{c + ' (C)':<10} {d['calls']:>7} {d['min_us']:>8.1f} {d['p50_us']:>8.1f} {d['p99_us']:>8.1f} "
                f"{d['p99.9_us']:>8.1f} {d['max_us']:>9.1f}"
            )
    lines.append("budget: the paper's T = 10 ms; a 1 kHz loop leaves 1 ms")
    return "\n".join(lines)
