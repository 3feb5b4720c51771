"""The figures a reader can use (issue 24, item 5): titles that name the plant
and the verdict, readable colours, the user's backend left alone, and a
Figure returned (written too when a path is given)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from robotmpc.experiments import figures

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
STABILITY = {"settle_time": 1.0, "settle_bound": 0.02, "diverge_bound": 1.0, "abort_bound": 3.0}


def _spec(**fields) -> dict:
    spec = {
        "engine": "model",
        "payload_kg": 0.0,
        "payload_offset": 0.0,
        "viscous": [0.0, 0.0],
        "coulomb": [0.0, 0.0],
        "m1_scale": 1.0,
        "m2_scale": 1.0,
        "noise_std": [0.0, 0.0, 0.0, 0.0],
        "noise_seed": 0,
        "delay_periods": 0,
    }
    spec.update(fields)
    return spec


def run_record(verdict="excursion", plant=None, robot="paper", figure="-", nq=2, n=60, seed=0) -> dict:
    """A small ``robotmpc.run/1`` record, as `robotmpc.experiments.runs.run_record` lays it out."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    xn = np.cumsum(rng.normal(0, 0.01, (n, 2 * nq)), axis=0)
    x = xn + rng.normal(0, 0.05, (n, 2 * nq))
    u_max = [90.0, 15.0, 12.0][:nq] + [12.0] * max(0, nq - 3)
    un = rng.uniform(-0.5, 0.5, (n, nq)) * u_max
    spec = plant if plant is not None else _spec()
    return {
        "schema": "robotmpc.run/1",
        "scenario": "lmt-late",
        "figure": figure,
        "robot": robot,
        "joints": [f"q{j + 1}" for j in range(nq)]
        if robot == "paper"
        else [f"{robot}_joint{j + 1}" for j in range(nq)],
        "config": {
            "controller": "lmt",
            "u_max": u_max,
            "plant": {"engine": spec["engine"], "spec": spec},
            "disturbance": {"channel": "state", "t_on": 0.2, "t_off": 0.3},
            "stability": STABILITY,
        },
        "summary": {
            "J": 82551.6,
            "stable": verdict == "stable",
            "saturated_steps": 24,
            "steps": n,
            "verdict": verdict,
            "stop_reason": None,
        },
        "trace": {
            "t": t.tolist(),
            "x": x.tolist(),
            "x_nominal": xn.tolist(),
            "u": np.clip(un + rng.normal(0, 5, (n, nq)), -np.array(u_max), u_max).tolist(),
            "u_nominal": un.tolist(),
            "alpha": rng.uniform(0, 1, n).tolist(),
            "beta": rng.uniform(0, 1, n).tolist(),
        },
    }


def study(seed=1) -> dict:
    """A small robustness study: errors spread over the whole colour scale (1e-4 to 3 rad)."""
    rng = np.random.default_rng(seed)
    cases = {"nominal": {}, "payload-0.5kg": {}, "m2+20%": {}, "delay-1": {}}
    dists = ["none", "late", "early"]
    verdicts = ["stable", "not-settled", "excursion", "diverged"]
    rows = []
    for case in cases:
        for d in dists:
            for c in ("lq", "lm", "lmt", "mpc"):
                for of in (False, True):
                    err = float(10 ** rng.uniform(-4.2, 0.6))
                    rows.append(
                        {
                            "case": case,
                            "disturbance": d,
                            "controller": c,
                            "offset_free": of,
                            "max_tracking_error": err,
                            "verdict": verdicts[rng.integers(4)],
                        }
                    )
    return {"schema": "robotmpc.robustness/1", "engine": "mujoco", "cases": cases, "disturbances": dists, "rows": rows}


def sweep() -> dict:
    a = np.round(np.linspace(0.0, 0.6, 13), 3)
    grid = {}
    for k, c in enumerate(("lq", "lm", "lmt")):
        e = 4e-4 + 2.0 * a**2 * (1 + 0.3 * k)
        v = ["stable" if x < 0.3 else ("excursion" if x < 0.5 else "diverged") for x in a]
        grid[c] = {"amplitude": a.tolist(), "max_tracking_error": e.tolist(), "verdict": v, "stable": []}
    window = {"t_on": 3.2, "t_off": 3.4, "limits": {"lq": 0.28, "lm": 0.34, "lmt": 0.34}, "grid": grid}
    return {"windows": {"late": window}, "bisection_steps": 4, "scenario_amplitude": 0.32}


def margin_map() -> dict:
    t = np.linspace(0.5, 5.0, 10)
    margins = {"lq": (0.3 + 0.02 * t).tolist(), "lm": (0.35 + 0.01 * t).tolist(), "lmt": (0.36 + 0.005 * t).tolist()}
    chan = {
        "units": "rad/s per period on every joint's velocity: d = a [0, 1, 0, 1]",
        "margins": margins,
        "censored": {c: [i == 0 for i in range(len(t))] for c in margins},
        "lmt_minus_lm": (np.asarray(margins["lmt"]) - margins["lm"]).tolist(),
    }
    return {
        "schema": "robotmpc.map/1",
        "base_scenario": "lmt-late",
        "window": 0.2,
        "onsets": t.tolist(),
        "controllers": ["lq", "lm", "lmt"],
        "paper_windows": {"early": [0.75, 0.95], "late": [3.2, 3.4]},
        "channels": {"state": chan},
    }


def _title(fig: Figure) -> str:
    return fig.get_suptitle()


def test_importing_and_drawing_leave_the_backend_alone_and_never_touch_pyplot(tmp_path):
    rec = tmp_path / "run.json"
    rec.write_text(json.dumps(run_record()))
    code = textwrap.dedent(
        f"""
        import json, sys
        import matplotlib
        import robotmpc.experiments.figures as figures
        assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
        fig = figures.plot_run(json.load(open({str(rec)!r})), {str(tmp_path / "run.png")!r})
        assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
        assert "matplotlib.pyplot" not in sys.modules, "pyplot was imported"
        """
    )
    env = {**os.environ, "MPLBACKEND": "svg"}  # the user's choice, which the module must keep
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "run.png").read_bytes()[:8] == PNG_SIGNATURE


def test_a_run_title_names_the_plant_and_the_verdict_as_the_criterion_states_it():
    spec = _spec(engine="mujoco", payload_kg=0.5)
    fig = figures.plot_run(run_record("excursion", plant=spec))
    assert isinstance(fig, Figure)
    title = _title(fig)
    for word in ("excursion", "MuJoCo", "0.5 kg", "lmt-late", "LMT", "diverge bound"):
        assert word in title, (word, title)
    for word in ("UNSTABLE", "fig. -", "panda"):
        assert word not in title, (word, title)


@pytest.mark.parametrize(
    "verdict, spec, robot, figure, words",
    [
        ("stable", _spec(), "paper", "3", ["stable", "model plant (nominal)", "paper fig. 3"]),
        ("not-settled", _spec(m2_scale=1.2), "paper", "7, 8", ["not-settled", "m2 +20%", "paper figs. 7, 8"]),
        ("diverged", _spec(engine="mujoco", delay_periods=2), "paper", None, ["diverged", "2-period actuation delay"]),
        ("excursion", _spec(engine="mujoco", viscous=[0.5, 0.5]), "panda", "-", ["panda arm", "viscous friction"]),
        ("stable", _spec(noise_std=[1e-3, 1e-2, 1e-3, 1e-2]), "ur5", "", ["ur5 arm", "noise σ 0.001 rad"]),
    ],
)
def test_run_titles_name_robot_mismatch_and_paper_figure_without_placeholders(verdict, spec, robot, figure, words):
    nq = 2 if robot == "paper" else 6
    title = _title(figures.plot_run(run_record(verdict, plant=spec, robot=robot, figure=figure, nq=nq)))
    for word in words:
        assert word in title, (word, title)
    assert "fig. -" not in title and "UNSTABLE" not in title and "None" not in title
    if robot == "paper":
        assert "paper arm" not in title  # the paper arm goes without saying


def test_the_other_figures_return_figures_whose_titles_say_what_was_drawn():
    rob = figures.plot_robustness(study())
    assert isinstance(rob, Figure) and "MuJoCo" in _title(rob)
    sw = figures.plot_sweep(sweep(), stability=STABILITY)
    assert isinstance(sw, Figure) and "sweep" in _title(sw).lower()
    assert any("diverge bound" in t.get_text() for t in sw.axes[0].texts)  # the criterion's bounds drawn
    mm = figures.plot_margin_map(margin_map())
    assert isinstance(mm, Figure) and "lmt-late" in _title(mm)
    labels = [t.get_text() for leg in mm.legends for t in leg.get_texts()]
    assert "capped: at least" in labels  # margins the bisection capped are marked


def _luminance(rgba) -> float:
    """WCAG 2.x relative luminance, computed here independently of the module."""

    def lin(c):
        return c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4

    r, g, b = (lin(c) for c in rgba[:3])
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def _contrast(a, b) -> float:
    la, lb = sorted((_luminance(a), _luminance(b)), reverse=True)
    return (la + 0.05) / (lb + 0.05)


def test_every_robustness_annotation_is_readable_on_its_cell():
    fig = figures.plot_robustness(study())
    checked = 0
    for ax in fig.axes:
        if not ax.images:
            continue  # the colorbar
        (im,) = ax.images
        data = np.ma.getdata(im.get_array())
        for text in ax.texts:
            j, i = (int(round(v)) for v in text.get_position())
            cell = im.cmap(im.norm(data[i, j]))
            ratio = _contrast(to_rgba(text.get_color()), cell)
            assert ratio >= 4.5, (text.get_text(), text.get_color(), cell, ratio)
            checked += 1
    assert checked == len(study()["rows"])  # one letter per cell, every one checked


@pytest.mark.parametrize(
    "draw",
    [
        lambda p: figures.plot_run(run_record(), p),
        lambda p: figures.plot_robustness(study(), p),
    ],
    ids=["run", "robustness"],
)
def test_a_path_writes_a_png_and_none_writes_nothing(tmp_path, monkeypatch, draw):
    monkeypatch.chdir(tmp_path)
    assert isinstance(draw(None), Figure)
    assert list(tmp_path.iterdir()) == []
    target = tmp_path / "sub" / "fig.png"
    assert isinstance(draw(target), Figure)
    assert target.read_bytes()[:8] == PNG_SIGNATURE
    assert sorted(p.name for p in target.parent.iterdir()) == ["fig.png"]  # no temporary left behind


# ------------------------------------------------------------------ one style per quantity, the weights zoomed
def _drawn_lines(ax):
    """The axes' lines drawn as lines (marker-only ones left out), with their (colour, style)."""
    return [
        (ln, (to_rgba(ln.get_color()), ln.get_linestyle())) for ln in ax.get_lines() if ln.get_linestyle() != "None"
    ]


def _weights_record(n=600, first=330, last=355, seed=3) -> dict:
    """A 6 s LMT run whose α and β leave 0 only on periods ``first`` to ``last`` (3.30 to 3.55 s)."""
    rec = run_record(n=n, seed=seed)
    rng = np.random.default_rng(seed)
    alpha, beta = np.zeros(n), np.zeros(n)
    alpha[first : last + 1] = rng.uniform(0.1, 1.0, last + 1 - first)
    beta[first : last + 1 : 2] = rng.uniform(0.1, 1.0, len(range(first, last + 1, 2)))
    rec["trace"]["alpha"], rec["trace"]["beta"] = alpha.tolist(), beta.tolist()
    rec["config"]["disturbance"] = {"channel": "state", "t_on": 3.2, "t_off": 3.4}
    return rec


@pytest.mark.parametrize("robot, nq", [("paper", 2), ("ur5", 6)])
def test_each_quantity_of_a_run_has_its_own_colour_and_line_style(robot, nq):
    """The arm's trace and α were both solid blue, the torque limit and β both dashed vermillion:
    across the whole figure, two lines share colour and style only when they draw one quantity
    (their label), and within one axes no two lines share both (the ± limits are one line)."""
    fig = figures.plot_run(run_record(robot=robot, nq=nq))
    styles: dict = {}
    for ax in fig.axes:
        drawn = _drawn_lines(ax)
        within = [style for _, style in drawn]
        assert len(within) == len(set(within)), (ax.get_title(), [ln.get_label() for ln, _ in drawn])
        for ln, style in drawn:
            assert not ln.get_label().startswith("_"), (ax.get_title(), "a line that says not what it draws")
            styles.setdefault(style, set()).add(ln.get_label())
    shared = {style: labels for style, labels in styles.items() if len(labels) > 1}
    assert shared == {}, shared
    labels = [label for group in styles.values() for label in group]
    assert len(labels) == len(set(labels))  # and one style per quantity
    assert {"arm", "α", "β", "torque limit", "nominal (q_N, U_N)", "applied torque"} <= set(labels)


def test_the_other_figures_draw_no_two_lines_of_one_axes_alike():
    """A sweep's scenario amplitude and diverge bound were both dashed grey, a margin map's
    LMT - LM curve and its zero line both solid black."""
    for fig in (figures.plot_sweep(sweep(), stability=STABILITY), figures.plot_margin_map(margin_map())):
        for ax in fig.axes:
            within = [style for _, style in _drawn_lines(ax)]
            assert len(within) == len(set(within)), (_title(fig), ax.get_title())


def test_the_weights_panel_is_zoomed_to_the_constrained_cycles_and_says_so():
    """α and β leave 0 on 3.30-3.55 s of a 6 s run: their panel shows those cycles with a margin,
    not the whole run (where they were one spike), and its title and axis say it is zoomed; the
    other panels keep the run's time axis."""
    rec = _weights_record()
    fig = figures.plot_run(rec)
    nq = 2
    weights, error = fig.axes[2 * nq + 1], fig.axes[2 * nq]
    lo, hi = weights.get_xlim()
    assert lo <= 3.30 and hi >= 3.55  # every cycle where a weight moved is shown
    assert lo >= 3.30 - 0.15 and hi <= 3.55 + 0.15  # with a margin, and no more
    assert (hi - lo) < 0.2 * (rec["trace"]["t"][-1] - rec["trace"]["t"][0])
    assert "zoomed" in weights.get_title() and "zoomed" in weights.get_xlabel()
    assert f"{lo:.2f}–{hi:.2f} s" in weights.get_title()
    e_lo, e_hi = error.get_xlim()
    assert e_lo <= 0.0 and e_hi >= 5.99 and "zoomed" not in error.get_xlabel()
    # Weights that never leave 0: the whole run, and the title says why it is flat.
    rec["trace"]["alpha"] = rec["trace"]["beta"] = [0.0] * len(rec["trace"]["t"])
    flat = figures.plot_run(rec).axes[2 * nq + 1]
    assert flat.get_xlim()[0] <= 0.0 and flat.get_xlim()[1] >= 5.99
    assert "α = β = 0 throughout" in flat.get_title() and "zoomed" not in flat.get_title()


def test_weights_span_is_the_moving_cycles_and_a_margin_inside_the_run():
    t = np.arange(600) * 0.01
    a = np.zeros(600)
    assert figures.weights_span(t, a, a) is None
    a[100:141] = 0.5  # 1.00 to 1.40 s: a margin of a quarter of 0.4 s
    assert figures.weights_span(t, a, np.zeros(600)) == pytest.approx((0.9, 1.5))
    b = np.zeros(600)
    b[598] = 1e-3  # to the run's last period: 10 periods' margin before, none past the end
    assert figures.weights_span(t, np.zeros(600), b) == pytest.approx((5.88, 5.99))
