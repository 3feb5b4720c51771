"""The figures' palette and wording (`robotmpc.experiments.figures`).

Colours for readers with any common colour-vision deficiency: lines take
the Okabe-Ito palette (`OKABE_ITO`, by role in `ROLE` and
`CONTROLLER_COLORS`), each quantity with its own colour and line style
(`LINESTYLE`) so that no two share both in one figure, maps a perceptually uniform colormap
(`HEATMAP_CMAP`), annotation text black or white by its background's
luminance (`contrast_text_color`). Titles name the plant (engine and every
mismatch, `plant_text`) and the verdict as the stability criterion states
it (`verdict_text`, after `robotmpc.sim.outcome.VERDICTS`).
"""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_rgba

# The palette, in one place. Okabe & Ito (2008), "Color Universal Design":
# eight colours told apart with protanopia, deuteranopia and tritanopia.
OKABE_ITO = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky_blue": "#56B4E9",
    "bluish_green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "reddish_purple": "#CC79A7",
}
# A controller keeps its colour and marker in every figure.
CONTROLLER_COLORS = {
    "lq": OKABE_ITO["black"],
    "lm": OKABE_ITO["blue"],
    "lmt": OKABE_ITO["vermillion"],
    "mpc": OKABE_ITO["bluish_green"],
}
CONTROLLER_MARKERS = {"lq": "s", "lm": "o", "lmt": "^", "mpc": "D"}
# Each quantity a line draws has its own colour and line style (`LINESTYLE`): within a
# figure no two quantities share both.
ROLE = {
    "nominal": OKABE_ITO["black"],
    "arm": OKABE_ITO["blue"],
    "torque": OKABE_ITO["bluish_green"],
    "limit": OKABE_ITO["vermillion"],
    "alpha": OKABE_ITO["reddish_purple"],
    "beta": OKABE_ITO["orange"],
    "error": OKABE_ITO["black"],
    "bound": "#555555",
    "scenario": OKABE_ITO["reddish_purple"],  # the scenario's amplitude on a sweep
    "disturbance": "#999999",  # shaded, alpha 0.25
    "window": OKABE_ITO["orange"],  # the paper's windows on a margin map, alpha 0.2
    "more": OKABE_ITO["blue"],
    "less": OKABE_ITO["vermillion"],
}
LINESTYLE = {
    "nominal": ":",
    "arm": "-",
    "torque": "-",
    "limit": "--",
    "alpha": "-",
    "beta": "-.",
    "error": "-",
    "scenario": "--",
    "settle_bound": ":",
    "diverge_bound": "--",
    "abort_bound": "-.",
    "settle_time": "-",  # a vertical line, in the bound's colour
    "zero": "-",  # a reference line at 0, in the bound's colour
}
HEATMAP_CMAP = "viridis"  # perceptually uniform and monotonic in lightness, readable without hue
TEXT_DARK, TEXT_LIGHT = "#000000", "#FFFFFF"


def relative_luminance(color) -> float:
    """WCAG 2 relative luminance of a matplotlib colour.

    Parameters
    ----------
    color : color
        Anything `matplotlib.colors.to_rgba` takes (alpha is ignored).

    Returns
    -------
    float
        In [0, 1]: 0 for black, 1 for white.
    """
    rgb = np.asarray(to_rgba(color)[:3])
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return float(lin @ [0.2126, 0.7152, 0.0722])


def contrast_text_color(background) -> str:
    """Black or white, whichever contrasts more with ``background``.

    Either gives a WCAG contrast ratio of at least 4.58 on any colour.

    Parameters
    ----------
    background : color
        The cell's face colour.

    Returns
    -------
    str
        `TEXT_DARK` or `TEXT_LIGHT`.
    """
    lum = relative_luminance(background)
    return TEXT_DARK if (lum + 0.05) / 0.05 >= 1.05 / (lum + 0.05) else TEXT_LIGHT


def _numbers(values, unit: str) -> str:
    values = [float(v) for v in values]
    if len(set(values)) == 1:
        return f"{values[0]:g} {unit} per joint"
    return ", ".join(f"{v:g}" for v in values) + f" {unit}"


def plant_text(plant: dict | None) -> str:
    """The plant as a title names it: engine and every way it differs from the model.

    Parameters
    ----------
    plant : dict or None
        A run record's ``config.plant`` (``{"engine": ..., "spec": {...}}``,
        or only ``{"spec": {...}}``), or a bare `robotmpc.sim.plants.PlantSpec`
        dict; None: a record from before plants were recorded (the model).

    Returns
    -------
    str
        E.g. ``"MuJoCo plant, 0.5 kg payload"`` or ``"model plant (nominal)"``.
    """
    plant = plant or {}
    spec = plant.get("spec", plant)
    engine = plant.get("engine", spec.get("engine", "model"))
    name = {"mujoco": "MuJoCo plant", "model": "model plant"}.get(engine, f"{engine} plant")
    parts = []
    if spec.get("payload_kg", 0.0):
        off = spec.get("payload_offset", 0.0)
        parts.append(f"{spec['payload_kg']:g} kg payload" + (f" at {off:+g} m" if off else ""))
    for i in (1, 2):
        s = spec.get(f"m{i}_scale", 1.0)
        if s != 1.0:
            parts.append(f"m{i} {100 * (s - 1):+.3g}%")
    if any(spec.get("viscous", ())):
        parts.append("viscous friction " + _numbers(spec["viscous"], "N m s/rad"))
    if any(spec.get("coulomb", ())):
        parts.append("Coulomb friction " + _numbers(spec["coulomb"], "N m"))
    noise = list(spec.get("noise_std", ()))
    if any(noise):
        parts.append(f"noise σ {max(noise[0::2]):g} rad, {max(noise[1::2]):g} rad/s")
    if spec.get("delay_periods", 0):
        d = spec["delay_periods"]
        parts.append(f"{d}-period actuation delay")
    return f"{name}, " + ", ".join(parts) if parts else f"{name} (nominal)"


def verdict_text(summary: dict, stability: dict | None = None) -> str:
    """The run's verdict as the stability criterion states it.

    Parameters
    ----------
    summary : dict
        A run record's ``summary`` (``verdict``; older records only ``stable``).
    stability : dict, optional
        The record's ``config.stability``: its bounds are quoted when given.

    Returns
    -------
    str
        E.g. ``"excursion: past the 1 rad diverge bound, never the 3 rad abort bound"``.
    """
    v = summary.get("verdict") or ("stable" if summary.get("stable") else "not stable")
    s = stability or {}
    if not {"settle_bound", "settle_time", "diverge_bound", "abort_bound"} <= s.keys():
        return v
    why = {
        "stable": f"below {s['settle_bound']:g} rad from {s['settle_time']:g} s after the disturbance",
        "not-settled": f"still above {s['settle_bound']:g} rad {s['settle_time']:g} s after the disturbance",
        "excursion": f"past the {s['diverge_bound']:g} rad diverge bound, never the {s['abort_bound']:g} rad abort bound",
        "diverged": f"stopped: past the {s['abort_bound']:g} rad abort bound or the loop could not go on",
        "incomplete": "the run has not reached its end",
    }.get(v)
    if v == "diverged" and summary.get("stop_reason"):
        why = f"stopped: {summary['stop_reason']}"
    return f"{v}: {why}" if why else v


def run_title(record: dict) -> str:
    """The two-line title of `plot_run`: what ran on which plant, and how it ended.

    Parameters
    ----------
    record : dict
        A ``robotmpc.run/1`` record.

    Returns
    -------
    str
    """
    cfg, summ = record["config"], record["summary"]
    head = [f"{record['scenario']}: {cfg['controller'].upper()}"]
    robot = record.get("robot", "paper")
    if robot not in (None, "paper"):
        head.append(f"{robot} arm")
    head.append(plant_text(cfg.get("plant")))
    fig_no = str(record.get("figure") or "").strip()
    if fig_no and fig_no != "-":
        head.append(f"paper fig{'s' if ',' in fig_no else ''}. {fig_no}")
    d = cfg["disturbance"]
    dist = "no disturbance" if d["channel"] == "none" else f"{d['channel']} disturbance {d['t_on']:g}–{d['t_off']:g} s"
    steps = f" of {summ['steps']}" if "steps" in summ else ""
    tail = f"J = {summ['J']:.0f}, saturated {summ['saturated_steps']}{steps} periods, {dist}"
    return ", ".join(head) + "\n" + verdict_text(summ, cfg.get("stability")) + "; " + tail
