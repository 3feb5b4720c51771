"""Figures in the paper's arrangement (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..runtime import files  # noqa: E402


def _save(fig, path, **kw) -> None:
    """The figure written whole or not at all (robotmpc.runtime.files)."""
    path = Path(path)
    try:
        with files.atomic_path(path) as tmp:
            fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **kw)
    finally:
        plt.close(fig)  # also when the write fails


def _shade(ax, disturbance: dict) -> None:
    if disturbance.get("channel", "none") != "none":
        ax.axvspan(disturbance["t_on"], disturbance["t_off"], color="tab:red", alpha=0.12, lw=0, label="disturbance")


def plot_run(record: dict, path: str | Path) -> Path:
    """Link angles against the nominal (left), torques against the limits
    (right), alpha and beta below; the disturbance window shaded.

    Parameters
    ----------
    record : dict
        A ``robotmpc.run/1`` record (see `robotmpc.experiments.runs.run_record`).
    path : path
        PNG to write.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        When ``record`` is not a run record that can be drawn (a missing
        key, a wrong type, trace arrays of different lengths).
    """
    from .runs import check_run_record

    check_run_record(record)
    tr, cfg, summ = record["trace"], record["config"], record["summary"]
    t = np.asarray(tr["t"])
    x, xn = np.asarray(tr["x"]), np.asarray(tr["x_nominal"])
    u = np.asarray(tr["u"])
    umax = cfg["u_max"]
    dist = cfg["disturbance"]
    nq = u.shape[1]
    joints = record.get("joints") or [f"q{j + 1}" for j in range(nq)]
    # One row per joint (angle left, torque right), alpha and beta below: readable at seven joints.
    fig = plt.figure(figsize=(11, 8) if nq <= 2 else (11, 1.6 * nq + 1.8))
    gs = fig.add_gridspec(nq + 1, 2, height_ratios=[1] * nq + [0.7])
    for j, (col, name) in enumerate((2 * j, f"q{j + 1}") for j in range(nq)):
        ax = fig.add_subplot(gs[j, 0])
        ax.plot(t, xn[:, col], "k:", lw=1.2, label="nominal")
        ax.plot(t, x[:, col], "tab:blue", lw=1.2, label="arm")
        _shade(ax, dist)
        ax.set_ylabel(f"{name} [rad]")
        ax.set_title(f"link {j + 1} angle" if nq <= 2 else f"{joints[j]} position", fontsize=9 if nq > 2 else None)
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(loc="best", fontsize=8)
        ax = fig.add_subplot(gs[j, 1])
        ax.plot(t, u[:, j], "tab:green", lw=1.0, label="applied torque")
        ax.plot(t, np.asarray(tr["u_nominal"])[:, j], "k:", lw=1.0, label="nominal U_N")
        for s in (-1, 1):
            ax.axhline(s * umax[j], color="tab:red", ls="--", lw=0.8)
        _shade(ax, dist)
        ax.set_ylabel(f"u{j + 1} [N m]")
        ax.set_title(
            f"link {j + 1} torque (limits +-{umax[j]:g} N m)" if nq <= 2 else f"{joints[j]} torque (+-{umax[j]:g} N m)",
            fontsize=9 if nq > 2 else None,
        )
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(loc="best", fontsize=8)
    ax = fig.add_subplot(gs[nq, :])
    ax.plot(t, tr["alpha"], "tab:purple", lw=1.2, label="alpha")
    ax.plot(t, tr["beta"], "tab:orange", lw=1.2, label="beta")
    _shade(ax, dist)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("[-]")
    ctrl = cfg["controller"]
    ax.set_title(
        {
            "lm": "LM: alpha = weight of the ML solution (eq. 10)",
            "lmt": "LMT: alpha = weight of the tail, beta = weight of ML (eq. 15)",
        }.get(ctrl, f"{ctrl.upper()}: no interpolation (alpha = beta = 0)")
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    verdict = "stable" if summ["stable"] else "UNSTABLE"
    fig.suptitle(
        f"{record['scenario']} ({ctrl.upper()}, fig. {record.get('figure', '-')}): {verdict}, "
        f"J = {summ['J']:.0f}, saturated {summ['saturated_steps']} steps, "
        f"disturbance {dist['t_on']:g}-{dist['t_off']:g} s"
    )
    for a in fig.axes[:4]:
        a.set_xlabel("time [s]")
    fig.tight_layout()
    path = Path(path)
    _save(fig, path, dpi=110)
    plt.close(fig)
    return path


def plot_sweep(sweep: dict, path: str | Path) -> Path:
    """Largest tracking error against disturbance amplitude, per window and
    controller, with the bisection limits marked."""
    windows = sweep["windows"]
    fig, axes = plt.subplots(1, len(windows), figsize=(6 * len(windows), 4.2), squeeze=False)
    colors = {"lq": "tab:red", "lm": "tab:blue", "lmt": "tab:green", "mpc": "tab:gray"}
    for ax, (wname, w) in zip(axes[0], windows.items()):
        for ctrl, data in w["grid"].items():
            a = np.asarray(data["amplitude"])
            e = np.asarray(data["max_tracking_error"])
            verdict = np.asarray(data["verdict"])
            ax.plot(a, e, "-", color=colors.get(ctrl), lw=1, label=f"{ctrl.upper()} (limit {w['limits'][ctrl]:.3f})")
            for kind, marker in (("not-settled", "."), ("excursion", "o"), ("diverged", "x")):
                sel = verdict == kind
                ax.plot(a[sel], e[sel], marker, color=colors.get(ctrl), ms=5, mfc="none")
            ax.axvline(w["limits"][ctrl], color=colors.get(ctrl), ls=":", lw=1)
        ax.axvline(sweep["scenario_amplitude"], color="k", ls="--", lw=0.8, label="scenario amplitude")
        ax.set_yscale("log")
        ax.set_xlabel("amplitude a [rad/s per period], d = [0, a, 0, a]")
        ax.set_ylabel("max tracking error [rad]")
        ax.set_title(
            f"{wname} window {w['t_on']:g}-{w['t_off']:g} s\n(. not settled in time, o excursion past the bound, x diverged)"
        )
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    _save(fig, path, dpi=110)
    plt.close(fig)
    return path


_VERDICT_MARK = {"stable": "S", "not-settled": "N", "excursion": "E", "diverged": "D", "incomplete": "?"}


def plot_robustness(study: dict, path: str | Path) -> Path:
    """The robustness study as one map per disturbance: rows are plant
    cases, columns controller x offset-free; colour is the max tracking
    error (log scale), the letter the verdict (S stable, N not settled,
    E excursion, D diverged)."""
    rows = study["rows"]
    cases = list(study["cases"])
    dists = list(study["disturbances"])
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    cols = [(c, on) for c in ctrls for on in (False, True)]
    index = {(r["case"], r["disturbance"], r["controller"], r["offset_free"]): r for r in rows}
    fig, axes = plt.subplots(1, len(dists), figsize=(4.2 * len(dists) + 1.5, 0.45 * len(cases) + 2.2), squeeze=False)
    norm = matplotlib.colors.LogNorm(vmin=1e-4, vmax=3.0)
    im = None
    for ax, d in zip(axes[0], dists):
        grid = np.full((len(cases), len(cols)), np.nan)
        for i, case in enumerate(cases):
            for j, (c, on) in enumerate(cols):
                r = index.get((case, d, c, on))
                if r is None:
                    continue
                grid[i, j] = min(max(r["max_tracking_error"], 1e-4), 3.0)
                ax.text(
                    j,
                    i,
                    _VERDICT_MARK.get(r["verdict"], "?"),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if grid[i, j] > 0.05 else "black",
                )
        im = ax.imshow(grid, norm=norm, cmap="viridis", aspect="auto")
        ax.set_xticks(
            range(len(cols)), [f"{c.upper()}{' +OF' if on else ''}" for c, on in cols], rotation=60, fontsize=7
        )
        ax.set_yticks(range(len(cases)), cases if ax is axes[0][0] else [], fontsize=7)
        ax.set_title(f"disturbance: {d}", fontsize=9)
    fig.colorbar(im, ax=axes[0].tolist(), label="max tracking error [rad]")
    fig.suptitle(
        "Controllers on mismatched plants (OF = offset-free tracking; S stable, N not settled, "
        "E excursion, D diverged)",
        fontsize=9,
    )
    path = Path(path)
    _save(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_margin_map(m: dict, path: str | Path) -> Path:
    """Margin against onset, a curve per controller, one column per channel
    (`robotmpc.experiments.margin_map`); below, LMT - LM shaded green where LMT rejects
    more and red where it rejects less; the paper's windows marked."""
    chans = list(m["channels"])
    fig, axes = plt.subplots(
        2, len(chans), figsize=(6.5 * len(chans), 7), squeeze=False, gridspec_kw={"height_ratios": [2, 1]}, sharex=True
    )
    t = np.asarray(m["onsets"])
    colors = {"lq": "tab:gray", "lm": "tab:blue", "lmt": "tab:green", "mpc": "tab:purple"}
    for j, ch in enumerate(chans):
        e = m["channels"][ch]
        top, bottom = axes[0, j], axes[1, j]
        for c in m["controllers"]:
            top.plot(t, e["margins"][c], "-o", ms=2.5, lw=1.2, color=colors.get(c), label=c.upper())
        for ax in (top, bottom):
            for k, (a, b) in m["paper_windows"].items():
                ax.axvspan(a, b, color="tab:orange", alpha=0.15, lw=0)
                if ax is top:
                    ax.text(a, 1.0, f" {k}", transform=ax.get_xaxis_transform(), va="top", fontsize=8)
            ax.grid(alpha=0.3)
        top.set_title(f"channel {ch}")
        top.set_ylabel(f"largest rejected a\n({e['units'].split(':')[0]})", fontsize=8)
        top.legend(fontsize=8, loc="best")
        if "lmt_minus_lm" in e:
            d = np.asarray(e["lmt_minus_lm"])
            bottom.plot(t, d, "k-", lw=0.8)
            bottom.fill_between(
                t, d, 0, where=d > 0, color="tab:green", alpha=0.4, interpolate=True, label="LMT rejects more"
            )
            bottom.fill_between(
                t, d, 0, where=d < 0, color="tab:red", alpha=0.4, interpolate=True, label="LMT rejects less"
            )
            bottom.axhline(0, color="k", lw=0.5)
            bottom.legend(fontsize=8, loc="best")
        bottom.set_ylabel("LMT - LM")
        bottom.set_xlabel("disturbance onset t_on [s]")
    fig.suptitle(f"Margin map: {m['base_scenario']}, {m['window']:g} s windows", fontsize=11)
    fig.tight_layout()
    _save(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)
