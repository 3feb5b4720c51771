"""Figures in the paper's arrangement (matplotlib's object-oriented API).

Every plot function builds a `matplotlib.figure.Figure` directly, without
`matplotlib.pyplot`: importing this module leaves the user's backend alone,
and drawing needs no display. Each returns its Figure and, given a path,
also writes it whole or not at all (`robotmpc.runtime.files`).

Colours and wording come from `robotmpc.experiments.figure_style`: an
Okabe-Ito palette for lines, a perceptually uniform colormap for maps with
annotations black or white by their cell's luminance, and titles naming the
plant, the robot when it is not the paper arm, and the verdict as the
stability criterion states it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..runtime import files
from .figure_style import (
    CONTROLLER_COLORS,
    CONTROLLER_MARKERS,
    HEATMAP_CMAP,
    LINESTYLE,
    ROLE,
    contrast_text_color,
    plant_text,
    run_title,
)

DPI = 110
ERROR_FLOOR = 1e-4  # [rad]: tracking errors drawn below it sit on it (log axis)


def _finish(fig: Figure, path, **kw) -> Figure:
    """``fig``, written to ``path`` first when one is given, whole or not at all."""
    if path is not None:
        path = Path(path)
        with files.atomic_path(path) as tmp:
            fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **kw)
    return fig


def _shade(ax, disturbance: dict) -> None:
    if disturbance.get("channel", "none") != "none":
        ax.axvspan(
            disturbance["t_on"], disturbance["t_off"], color=ROLE["disturbance"], alpha=0.25, lw=0, label="disturbance"
        )


def _joint_units(record: dict, nq: int) -> list[tuple[str, str]]:
    """(position, effort) units per joint: rad and N m, m and N for a prismatic joint."""
    kinds = {j.get("name"): j.get("kind") for j in record["config"].get("arm", {}).get("joints", ()) or ()}
    names = record.get("joints") or [f"q{j + 1}" for j in range(nq)]
    return [("m", "N") if kinds.get(n) == "prismatic" else ("rad", "N m") for n in names[:nq]]


def weights_span(t, alpha, beta, tol: float = 1e-9) -> tuple[float, float] | None:
    """The time span `plot_run` zooms the weights' panel to: from the first
    to the last period where α or β leaves its resting value 0 (the LQ plan:
    the constrained cycles), widened by a margin of a quarter of that span
    or 10 periods, whichever is more, inside the run.

    Parameters
    ----------
    t, alpha, beta : array_like (K,)
        The trace's times [s] and weights.
    tol : float
        Largest |weight| taken as 0.

    Returns
    -------
    (float, float) or None
        The span [s]; None when both stay at 0 (or the run has one period).
    """
    t = np.asarray(t, dtype=float)
    moved = (np.abs(np.nan_to_num(alpha)) > tol) | (np.abs(np.nan_to_num(beta)) > tol)
    if t.size < 2 or not moved.any():
        return None
    first, last = t[moved][0], t[moved][-1]
    margin = max(0.25 * (last - first), 10 * (t[1] - t[0]))
    return max(t[0], first - margin), min(t[-1], last + margin)


def plot_run(record: dict, path: str | Path | None = None) -> Figure:
    """One run: joint positions against the nominal (left), torques against
    their limits (right), one row per joint; below, the tracking error
    against the stability bounds and LM/LMT's interpolation weights, the
    latter zoomed to the constrained cycles (`weights_span`; the run's
    time axis where no cycle was). The disturbance window is shaded. Each
    quantity has its own colour and line style
    (`robotmpc.experiments.figure_style.LINESTYLE`).

    Parameters
    ----------
    record : dict
        A ``robotmpc.run/1`` record (see `robotmpc.experiments.runs.run_record`).
    path : str or path, optional
        Where to write the figure too (the format from its suffix, PNG by
        default); None: only return it.

    Returns
    -------
    Figure
        The figure (written to ``path`` first, when given).

    Raises
    ------
    ValueError
        When ``record`` is not a run record that can be drawn (a missing
        key, a wrong type, trace arrays of different lengths).
    """
    from .runs import check_run_record

    check_run_record(record)
    tr, cfg = record["trace"], record["config"]
    t = np.asarray(tr["t"])
    x, xn = np.asarray(tr["x"]), np.asarray(tr["x_nominal"])
    u, un = np.asarray(tr["u"]), np.asarray(tr["u_nominal"])
    umax, dist, ctrl = cfg["u_max"], cfg["disturbance"], cfg["controller"]
    nq = u.shape[1]
    joints = record.get("joints") or [f"q{j + 1}" for j in range(nq)]
    units = _joint_units(record, nq)
    small = nq > 2
    paper = record.get("robot", "paper") in (None, "paper")
    fig = Figure(figsize=(11, 9) if not small else (11, 1.5 * nq + 4), layout="constrained")
    axes = fig.subplots(nq + 1, 2, gridspec_kw={"height_ratios": [1] * nq + [1.1 if nq <= 2 else 2]})
    weights = axes[nq, 1]  # its own time axis, zoomed to where the weights move (below)
    for a in axes.flat:
        if a is not axes[0, 0] and a is not weights:
            a.sharex(axes[0, 0])
    for a in axes[:nq].flat:
        a.tick_params(labelbottom=False)
    fs = 9 if small else None
    for j in range(nq):
        pu, eu = units[j]
        name = f"link {j + 1}" if paper else joints[j]
        ax = axes[j, 0]
        ax.plot(t, xn[:, 2 * j], LINESTYLE["nominal"], color=ROLE["nominal"], lw=1.2, label="nominal (q_N, U_N)")
        ax.plot(t, x[:, 2 * j], LINESTYLE["arm"], color=ROLE["arm"], lw=1.2, label="arm")
        _shade(ax, dist)
        ax.set_ylabel(f"q{j + 1} [{pu}]")
        ax.set_title(f"{name} {'angle' if paper else 'position'}", fontsize=fs)
        ax = axes[j, 1]
        ax.plot(t, un[:, j], LINESTYLE["nominal"], color=ROLE["nominal"], lw=1.0, label="nominal (q_N, U_N)")
        ax.plot(t, u[:, j], LINESTYLE["torque"], color=ROLE["torque"], lw=1.0, label="applied torque")
        # Both limits one line (one quantity): +u_max, a break, -u_max, over the run.
        ends = [t[0], t[-1], np.nan, t[0], t[-1]]
        level = [umax[j], umax[j], np.nan, -umax[j], -umax[j]]
        ax.plot(ends, level, LINESTYLE["limit"], color=ROLE["limit"], lw=0.9, label="torque limit")
        ax.set_ylim(-1.15 * umax[j], 1.15 * umax[j])
        _shade(ax, dist)
        ax.set_ylabel(f"u{j + 1} [{eu}]")
        ax.set_title(f"{name} torque (limits ±{umax[j]:g} {eu})", fontsize=fs)
    # The stability criterion's error, max_j |q_j - q_N,j|, against its bounds.
    ax = axes[nq, 0]
    err = np.max(np.abs(x[:, 0::2] - xn[:, 0::2]), axis=1)
    ax.semilogy(
        t, np.maximum(err, ERROR_FLOOR), LINESTYLE["error"], color=ROLE["error"], lw=1.1, label="tracking error"
    )
    st = cfg.get("stability") or {}
    for key in ("settle_bound", "diverge_bound", "abort_bound"):
        if key in st:  # the bounds named on the line, at the right end: no legend over the data
            ax.axhline(st[key], color=ROLE["bound"], ls=LINESTYLE[key], lw=0.9, label=key.replace("_", " "))
            label = f"{key.split('_')[0]} {st[key]:g} rad "
            ax.text(1.0, st[key], label, transform=ax.get_yaxis_transform(), ha="right", va="bottom", fontsize=7)
    if "settle_time" in st and dist.get("channel", "none") != "none":
        settle_by = dist["t_off"] + st["settle_time"]
        ax.axvline(settle_by, color=ROLE["bound"], ls=LINESTYLE["settle_time"], lw=0.8, label="settle by")
        ax.text(settle_by, ERROR_FLOOR, " settle by", rotation=90, va="bottom", fontsize=7)
    _shade(ax, dist)
    ax.set_ylim(ERROR_FLOOR, max(3 * st.get("abort_bound", 0.0), 2 * err.max(), 10 * ERROR_FLOOR))
    ax.set_ylabel("max |q − q_N| [rad]")
    ax.set_title("tracking error against the stability bounds", fontsize=fs)
    ax = weights
    alpha, beta = np.asarray(tr["alpha"], dtype=float), np.asarray(tr["beta"], dtype=float)
    ax.plot(t, alpha, LINESTYLE["alpha"], color=ROLE["alpha"], lw=1.1, label="α")
    ax.plot(t, beta, LINESTYLE["beta"], color=ROLE["beta"], lw=1.1, label="β")
    _shade(ax, dist)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("weight [-]")
    span = weights_span(t, alpha, beta)
    if span is None:  # the whole run, as the other panels
        zoom = "\nα = β = 0 throughout: no cycle's LQ plan broke a limit" if ctrl in ("lm", "lmt") else ""
        xlabel = "time [s]"
    else:
        ax.set_xlim(*span)
        zoom = f"\nzoomed to {span[0]:.2f}–{span[1]:.2f} s (α or β ≠ 0, with a margin)"
        xlabel = "time [s] (zoomed to the constrained cycles)"
    ax.set_title(
        {
            "lm": "LM: α = weight of the ML solution (eq. 10)",
            "lmt": "LMT: α = weight of the tail, β = weight of ML (eq. 15)",
        }.get(ctrl, f"{ctrl.upper()}: no interpolation (α = β = 0)")
        + zoom,
        fontsize=fs,
    )
    for a in axes.flat:
        a.grid(alpha=0.3)
    axes[nq, 0].set_xlabel("time [s]")
    weights.set_xlabel(xlabel)
    keep = {}  # one legend for the figure, below it: none covers a curve
    for a in (axes[0, 0], axes[0, 1], axes[nq, 1]):
        for h, lab in zip(*a.get_legend_handles_labels()):
            keep.setdefault(lab, h)
    fig.legend(keep.values(), keep.keys(), loc="outside lower center", ncols=len(keep), fontsize=8)
    fig.suptitle(run_title(record), fontsize=10)
    return _finish(fig, path, dpi=DPI)


def plot_sweep(sweep: dict, path: str | Path | None = None, stability: dict | None = None) -> Figure:
    """Largest tracking error against disturbance amplitude, per window and
    controller, the verdict of each grid point marked and the bisection's
    limits drawn.

    Parameters
    ----------
    sweep : dict
        `robotmpc.experiments.sweep.sweep`'s result.
    path : str or path, optional
        Where to write the figure too; None: only return it.
    stability : dict, optional
        The scenarios' ``stability`` (`StabilityCriterion.to_dict`): its
        diverge and abort bounds are drawn.

    Returns
    -------
    Figure
    """
    windows = sweep["windows"]
    fig = Figure(figsize=(6.2 * len(windows), 4.8), layout="constrained")
    axes = fig.subplots(1, len(windows), squeeze=False, sharey=True)[0]
    kinds = (("not-settled", "."), ("excursion", "o"), ("diverged", "x"))
    for ax, (wname, w) in zip(axes, windows.items()):
        for ctrl, data in w["grid"].items():
            a, e = np.asarray(data["amplitude"]), np.asarray(data["max_tracking_error"])
            verdict = np.asarray(data["verdict"])
            color = CONTROLLER_COLORS.get(ctrl)
            lim = w["limits"][ctrl]
            ax.plot(a, e, "-", color=color, lw=1.2, label=f"{ctrl.upper()}: rejects a ≤ {lim:.3f}")
            for kind, marker in kinds:
                sel = verdict == kind
                ax.plot(a[sel], e[sel], marker, color=color, ms=6, mfc="none")
            ax.axvline(lim, color=color, ls=":", lw=1.2)
        ax.axvline(
            sweep["scenario_amplitude"],
            color=ROLE["scenario"],
            ls=LINESTYLE["scenario"],
            lw=0.9,
            label="scenario amplitude",
        )
        for key in ("diverge_bound", "abort_bound"):
            if stability and key in stability:
                ax.axhline(stability[key], color=ROLE["bound"], ls=LINESTYLE[key], lw=0.8)
                ax.text(ax.get_xlim()[0], stability[key], f" {key.split('_')[0]} bound", va="bottom", fontsize=7)
        ax.set_yscale("log")
        ax.set_xlabel("amplitude a [rad/s per period on every joint velocity]")
        ax.set_title(f"{wname} window: disturbance {w['t_on']:g}–{w['t_off']:g} s", fontsize=10)
        ax.grid(alpha=0.3, which="both")
        h, lab = ax.get_legend_handles_labels()
        marks = [Line2D([], [], ls="none", marker=m, color="k", mfc="none") for _, m in kinds]
        ax.legend(h + marks, lab + [k for k, _ in kinds], fontsize=7, loc="lower right")
    axes[0].set_ylabel("max tracking error [rad]")
    where = ", ".join(p for p in (sweep.get("robot"), plant_text(sweep["plant"]) if "plant" in sweep else None) if p)
    fig.suptitle(
        "Disturbance sweep: the largest tracking error against the amplitude"
        + (f" ({where})" if where else "")
        + "\ndotted: the largest amplitude each controller rejects (stable verdict), by bisection",
        fontsize=10,
    )
    return _finish(fig, path, dpi=DPI)


_VERDICT_MARK = {"stable": "S", "not-settled": "N", "excursion": "E", "diverged": "D", "incomplete": "?"}
ROBUSTNESS_RANGE = (1e-4, 3.0)  # [rad]: the colour scale (errors clipped into it)


def plot_robustness(study: dict, path: str | Path | None = None) -> Figure:
    """The robustness study as one map per disturbance: rows are plant
    cases, columns controller x offset-free; colour is the max tracking
    error (log scale), the letter the verdict (S stable, N not settled,
    E excursion, D diverged), black or white by the cell's luminance.

    Parameters
    ----------
    study : dict
        `robotmpc.experiments.robustness.study`'s result.
    path : str or path, optional
        Where to write the figure too; None: only return it.

    Returns
    -------
    Figure
    """
    rows = study["rows"]
    cases = list(study["cases"])
    dists = list(study["disturbances"])
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    cols = [(c, on) for c in ctrls for on in (False, True)]
    index = {(r["case"], r["disturbance"], r["controller"], r["offset_free"]): r for r in rows}
    fig = Figure(figsize=(3.6 * len(dists) + 2.6, 0.42 * len(cases) + 2.6), layout="constrained")
    axes = fig.subplots(1, len(dists), squeeze=False, sharey=True)[0]
    norm = LogNorm(*ROBUSTNESS_RANGE)
    im = None
    for ax, d in zip(axes, dists):
        grid = np.full((len(cases), len(cols)), np.nan)
        for i, case in enumerate(cases):
            for j, (c, on) in enumerate(cols):
                r = index.get((case, d, c, on))
                if r is not None:
                    grid[i, j] = np.clip(r["max_tracking_error"], *ROBUSTNESS_RANGE)
        im = ax.imshow(grid, norm=norm, cmap=HEATMAP_CMAP, aspect="auto")
        for i, j in zip(*np.nonzero(np.isfinite(grid))):
            r = index[(cases[i], d, *cols[j])]
            mark = _VERDICT_MARK.get(r["verdict"], "?")
            color = contrast_text_color(im.cmap(norm(grid[i, j])))
            ax.text(j, i, mark, ha="center", va="center", fontsize=8, fontweight="bold", color=color)
        ax.set_xticks(range(len(cols)), [f"{c.upper()}{' +OF' if on else ''}" for c, on in cols], rotation=45)
        ax.tick_params(labelsize=8)
        ax.set_title("no disturbance" if d == "none" else f"{d} disturbance", fontsize=9)
    axes[0].set_yticks(range(len(cases)), cases)
    axes[0].set_ylabel("plant case")
    fig.colorbar(im, ax=axes.tolist(), label="max tracking error [rad] (log, clipped to 1e-4…3)", shrink=0.9)
    engine = {"mujoco": "MuJoCo", "model": "model"}.get(study.get("engine"), study.get("engine"))
    fig.suptitle(
        f"Controllers on mismatched {engine + ' ' if engine else ''}plants: colour max tracking error, "
        "letter the verdict\nS stable, N not settled, E excursion, D diverged; +OF with offset-free tracking",
        fontsize=9,
    )
    return _finish(fig, path, dpi=DPI, bbox_inches="tight")


def plot_margin_map(m: dict, path: str | Path | None = None) -> Figure:
    """Margin against onset, a curve per controller, one column per channel
    (`robotmpc.experiments.margin_map`); below, LMT - LM shaded blue where
    LMT rejects more and vermillion where it rejects less; the paper's
    windows marked, and margins the bisection capped drawn as open markers.

    Parameters
    ----------
    m : dict
        A ``robotmpc.map/1`` record.
    path : str or path, optional
        Where to write the figure too; None: only return it.

    Returns
    -------
    Figure
    """
    chans = list(m["channels"])
    fig = Figure(figsize=(6.5 * len(chans), 7.4), layout="constrained")
    axes = fig.subplots(2, len(chans), squeeze=False, gridspec_kw={"height_ratios": [2, 1]}, sharex=True)
    t = np.asarray(m["onsets"])
    handles = {}
    for j, ch in enumerate(chans):
        e = m["channels"][ch]
        top, bottom = axes[0, j], axes[1, j]
        for c in m["controllers"]:
            y = np.asarray(e["margins"][c], dtype=float)
            color, mk = CONTROLLER_COLORS.get(c), CONTROLLER_MARKERS.get(c, "o")
            (line,) = top.plot(t, y, "-", marker=mk, ms=3.5, lw=1.2, color=color, label=c.upper())
            handles.setdefault(c.upper(), line)
            cens = np.asarray(e.get("censored", {}).get(c, [False] * len(t)), dtype=bool)
            if cens.any():  # the bisection reached its cap: the margin is at least this
                top.plot(t[cens], y[cens], ls="none", marker=mk, ms=8, mfc="none", color=color)
                handles.setdefault(
                    "capped: at least", Line2D([], [], ls="none", marker="o", ms=8, mfc="none", color="k")
                )
        for ax in (top, bottom):
            for k, (a, b) in m["paper_windows"].items():
                span = ax.axvspan(a, b, color=ROLE["window"], alpha=0.2, lw=0)
                handles.setdefault("paper's windows", span)
                if ax is top:
                    ax.text(
                        (a + b) / 2, 1.0, k, transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=8
                    )
            ax.grid(alpha=0.3)
        unit = e["units"].split(":")[0]
        top.set_title(f"{ch} disturbance, {m['window']:g} s window\n", fontsize=10)
        top.set_ylabel(f"largest rejected a\n[{unit}]", fontsize=8)
        if "lmt_minus_lm" in e:
            d = np.asarray(e["lmt_minus_lm"], dtype=float)
            bottom.plot(t, d, "-", color=ROLE["nominal"], lw=0.8)
            more = bottom.fill_between(t, d, 0, where=d > 0, color=ROLE["more"], alpha=0.45, interpolate=True, lw=0)
            less = bottom.fill_between(t, d, 0, where=d < 0, color=ROLE["less"], alpha=0.45, interpolate=True, lw=0)
            handles.setdefault("LMT rejects more than LM", more)
            handles.setdefault("LMT rejects less than LM", less)
            bottom.axhline(0, color=ROLE["bound"], ls=LINESTYLE["zero"], lw=0.5)
        bottom.set_ylabel("LMT − LM margin\n[same units]", fontsize=8)
        bottom.set_xlabel("disturbance onset t_on [s]")
    fig.legend(handles.values(), handles.keys(), loc="outside lower center", ncols=len(handles), fontsize=8)
    fig.suptitle(f"Margin map of {m['base_scenario']}: the largest disturbance rejected, by onset", fontsize=11)
    return _finish(fig, path, dpi=DPI)
