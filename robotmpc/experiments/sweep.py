"""The disturbance sweep: the largest amplitude each controller rejects.

For a scenario (one disturbance window), the amplitude ``a`` of
``d = a * shape`` is run on a grid and then bisected between the last stable
and the first unstable grid point. `robotmpc reproduce` sweeps the paper's
two windows; the robustness study (`robotmpc.experiments.robustness`) sweeps mismatched
plants with the same code.
"""

from __future__ import annotations

import numpy as np

from ..runtime.console import progress as progress_bar
from .runs import run_scenario
from .scenarios import Scenario


def _stable_at(scenario: Scenario, controller: str, amp: float, arm, linalg) -> dict:
    base = scenario.disturbance
    d = base.scaled(amp / max(abs(a) for a in base.amplitude))
    res = run_scenario(scenario.with_disturbance(d), arm, linalg, controller)
    return {
        "stable": res.summary.stable,
        "max_tracking_error": res.summary.max_tracking_error,
        "verdict": res.summary.verdict,
    }


def sweep(
    scenarios: dict[str, Scenario],
    arm,
    linalg,
    controllers=("lq", "lm", "lmt"),
    grid=None,
    bisection_steps: int = 10,
    progress: bool = True,
) -> dict:
    """Largest disturbance amplitude each controller rejects, per window.

    For each window (the late and early scenarios), the amplitude ``a`` of
    ``d = a * shape`` (shape = the scenario's amplitude over its largest
    entry) is bisected between a stable and an unstable value for
    ``bisection_steps`` steps; a grid of amplitudes is also run, to show
    the whole curve (and any non-monotonicity the bisection would hide).
    """
    grid = np.round(np.arange(0.0, 0.601, 0.02), 4) if grid is None else np.asarray(grid, float)
    total = len(scenarios) * len(controllers) * (len(grid) + bisection_steps + 2)
    out = {"windows": {}, "bisection_steps": bisection_steps}
    with progress_bar(total, "sweep", progress) as bar:
        for wname, sc in scenarios.items():
            out["scenario_amplitude"] = max(abs(a) for a in sc.disturbance.amplitude)
            w = {"t_on": sc.disturbance.t_on, "t_off": sc.disturbance.t_off, "grid": {}, "limits": {}, "brackets": {}}
            for ctrl in controllers:
                rows = {"amplitude": [], "stable": [], "max_tracking_error": [], "verdict": []}
                for a in grid:
                    r = _stable_at(sc, ctrl, float(a), arm, linalg)
                    rows["amplitude"].append(float(a))
                    rows["stable"].append(r["stable"])
                    rows["max_tracking_error"].append(r["max_tracking_error"])
                    rows["verdict"].append(r["verdict"])
                    bar.advance(note=f"{wname} {ctrl} a={a:.2f}")
                w["grid"][ctrl] = rows
                lo, hi = 0.0, None
                bar.advance(note=f"{wname} {ctrl} bracket")
                # Bracket: the first unstable grid amplitude (else double).
                st = rows["stable"]
                if not all(st):
                    hi = rows["amplitude"][st.index(False)]
                    lo = rows["amplitude"][st.index(False) - 1] if st.index(False) > 0 else 0.0
                else:
                    hi = float(grid[-1]) * 2
                    while _stable_at(sc, ctrl, hi, arm, linalg)["stable"] and hi < 64:
                        lo, hi = hi, hi * 2
                bar.advance()
                for _ in range(bisection_steps):
                    mid = 0.5 * (lo + hi)
                    if _stable_at(sc, ctrl, mid, arm, linalg)["stable"]:
                        lo = mid
                    else:
                        hi = mid
                    bar.advance(note=f"{wname} {ctrl} [{lo:.3f}, {hi:.3f}]")
                w["limits"][ctrl] = lo
                w["brackets"][ctrl] = [lo, hi]
            out["windows"][wname] = w
    return out


def _first(rows: dict, verdicts: tuple[str, ...]) -> str:
    """The first grid amplitude whose verdict is one of ``verdicts``."""
    for a, v in zip(rows["amplitude"], rows["verdict"]):
        if v in verdicts:
            return f"{a:.2f}"
    return f"none up to {rows['amplitude'][-1]:.2f}"


def sweep_markdown(sw: dict) -> str:
    ctrls = list(next(iter(sw["windows"].values()))["limits"])
    lines = [
        "| window | " + " | ".join(f"{c.upper()} rejects up to a =" for c in ctrls) + " |",
        "|---|" + "---|" * len(ctrls),
    ]
    for wname, w in sw["windows"].items():
        cells = []
        for c in ctrls:
            lo, hi = w["brackets"][c]
            mono = _monotone(w["grid"][c]["stable"])
            cells.append(f"{lo:.4f} (unstable at {hi:.4f}){'' if mono else ', non-monotone on the grid'}")
        lines.append(f"| {wname} {w['t_on']:g}-{w['t_off']:g} s | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("How the unstable runs fail, on the grid (first amplitude of each kind):")
    lines.append("")
    lines.append(
        "| window | controller | first not settled in time | first excursion past the bound | first divergence (run stopped) |"
    )
    lines.append("|---|---|---|---|---|")
    for wname, w in sw["windows"].items():
        for c in ctrls:
            g = w["grid"][c]
            lines.append(
                f"| {wname} | {c.upper()} | {_first(g, ('not-settled',))} | {_first(g, ('excursion',))} | "
                f"{_first(g, ('diverged',))} |"
            )
    lines.append("")
    lines.append(
        f"a in rad/s per period on every joint's velocity (d = [0, a, 0, a, ...]); scenario amplitude "
        f"{sw['scenario_amplitude']:g}; {sw['bisection_steps']} bisection steps from the grid's first unstable point."
    )
    return "\n".join(lines)


def _monotone(stable: list) -> bool:
    return all(not (not a and b) for a, b in zip(stable, stable[1:]))
