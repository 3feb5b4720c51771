"""`robotmpc reproduce`: every paper scenario, the claims table, the sweep (`robotmpc.experiments.sweep`).

Writes into DIR: ``results.json`` (schema ``robotmpc.reproduce/1``),
``results.md``, ``runs/<scenario>.json`` (``robotmpc.run/1``), one PNG per
run, and the disturbance sweep (``sweep.json``, ``sweep.md``, ``sweep.png``).
When ``DIR/map/map.json`` (``robotmpc map --out DIR/map``) or
``DIR/study/study.json`` (``robotmpc study --out DIR/study``) are there,
``results.md`` cites their headlines ("Beyond one configuration").
"""

from __future__ import annotations

import contextlib
import inspect
import logging
import platform
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._version import __version__
from ..control import CycleLinearAlgebra
from ..native.arm import Arm
from ..runtime import files
from ..runtime.console import progress as progress_bar
from ..runtime.console import reporting
from .beyond import beyond, beyond_markdown
from .figures import plot_robustness, plot_run, plot_sweep
from .runs import each_run, run_record, run_scenario, write_json
from .scenarios import paper_scenarios
from .sweep import sweep, sweep_markdown

_log = logging.getLogger("robotmpc")

REPRODUCE_SCHEMA = "robotmpc.reproduce/1"
PAPER_J = {"lm-late": 36442.0, "lmt-late": 35757.0}


def _claim(cid: str, text: str, holds: bool, evidence: str, numbers: dict) -> dict:
    """One claim: ``holds``, a sentence of ``evidence`` and the evidence's
    ``numbers`` (plain JSON values), so that a reader -- and the pinned
    results -- can check what the verdict rests on."""
    return {"id": cid, "text": text, "holds": bool(holds), "evidence": evidence, "numbers": numbers}


def _run_numbers(s: dict) -> dict:
    return {
        "verdict": s["verdict"],
        "max_tracking_error": s["max_tracking_error"],
        "saturated_steps": s["saturated_steps"],
        "infeasible_steps": s["infeasible_steps"],
    }


def _describe(name: str, s: dict, stability: dict) -> str:
    verdict = {
        "stable": "stable",
        "not-settled": f"unstable: not settled below {stability['settle_bound']:g} rad within "
        f"{stability['settle_time']:g} s",
        "excursion": f"unstable: error exceeded the {stability['diverge_bound']:g} rad bound",
        "diverged": f"diverged (error past {stability['abort_bound']:g} rad at {s['diverged_at'] or 0:.2f} s)",
        "incomplete": "incomplete run",
    }[s["verdict"]]
    return (
        f"{name}: {verdict}, max tracking error {s['max_tracking_error']:.3f} rad, "
        f"final {s['final_tracking_error']:.2g} rad, saturated {s['saturated_steps']} steps, "
        f"infeasible {s['infeasible_steps']} steps, J = {s['J']:.0f}"
    )


def _alpha_evidence(record: dict) -> dict:
    """Where LM's alpha is non-zero relative to the disturbance (fig. 6)."""
    cfg, tr = record["config"], record["trace"]
    dist, dt = cfg["disturbance"], cfg["dt"]
    t, a = np.asarray(tr["t"]), np.asarray(tr["alpha"])
    before = a[t < dist["t_on"] - 1e-9]
    # "rises during it": inside the window, or at the first period after it
    # (the state kick of the last window period is seen one period later).
    during = a[(t >= dist["t_on"] - 1e-9) & (t < dist["t_off"] + dt - 1e-9)]
    settle = dist["t_off"] + cfg["stability"]["settle_time"]
    tail = a[t >= settle - 1e-9]
    nonzero = np.nonzero(a > 0)[0]
    return {
        "zero_before": bool(before.size and np.all(before == 0)),
        "max_in_window": float(during.max()) if during.size else 0.0,
        "last_nonzero_t": float(t[nonzero[-1]]) if nonzero.size else None,
        "zero_from": float(settle),
        "zero_after": bool(tail.size and np.all(tail == 0)),
    }


def evaluate_claims(records: dict[str, dict]) -> list[dict]:
    """The paper's claims against the runs (keyed by scenario name).

    Each claim says what it needs of the runs' verdicts (`VERDICTS`): a
    claim of stability needs the verdict ``stable``; "unstable" is any other
    verdict.
    """
    S = {k: r["summary"] for k, r in records.items()}

    def desc(name: str) -> str:
        return _describe(name, S[name], records[name]["config"]["stability"])

    claims = []
    lq = S["lq-late"]
    claims.append(
        _claim(
            "lq-unstable-late",
            "LQ goes unstable under the late disturbance, through saturation (fig. 3)",
            lq["verdict"] != "stable" and lq["saturated_steps"] > 0,
            desc("lq-late"),
            _run_numbers(lq),
        )
    )
    for cid, text, name in (
        ("lm-stable-late", "LM stays stable under the late disturbance (fig. 4)", "lm-late"),
        ("lmt-stable-late", "LMT stays stable under the late disturbance", "lmt-late"),
    ):
        claims.append(_claim(cid, text, S[name]["verdict"] == "stable", desc(name), _run_numbers(S[name])))
    j_lm, j_lmt = S["lm-late"]["J"], S["lmt-late"]["J"]
    change = 100.0 * (j_lmt - j_lm) / j_lm
    both = S["lm-late"]["verdict"] == "stable" and S["lmt-late"]["verdict"] == "stable"
    claims.append(
        _claim(
            "lmt-cheaper-than-lm-late",
            "LMT's measured cost is below LM's under the late disturbance (paper: -1.9%)",
            both and j_lmt < j_lm,
            f"J_LM = {j_lm:.0f}, J_LMT = {j_lmt:.0f}: {change:+.2f}% (paper: 36442 -> 35757, -1.88%)"
            + ("" if both else "; not both stable, so the comparison is void"),
            {"J_lm": j_lm, "J_lmt": j_lmt, "change_percent": change, "both_stable": both},
        )
    )
    ev = _alpha_evidence(records["lm-late"])
    t_on = records["lm-late"]["config"]["disturbance"]["t_on"]
    last = float("nan") if ev["last_nonzero_t"] is None else ev["last_nonzero_t"]
    claims.append(
        _claim(
            "alpha-returns-to-zero",
            "LM's alpha is 0 before the late disturbance, rises during it and returns to 0 (fig. 6)",
            ev["zero_before"] and ev["max_in_window"] > 0 and ev["zero_after"],
            f"alpha = 0 before {t_on} s: {ev['zero_before']}; max alpha in the window {ev['max_in_window']:.3f}; "
            f"last nonzero alpha at {last:.2f} s; alpha = 0 from {ev['zero_from']:.2f} s to the end: {ev['zero_after']}",
            ev,
        )
    )
    e = S["lm-early"]
    claims.append(
        _claim(
            "lm-fails-early",
            "LM becomes infeasible, saturates and goes unstable under the early disturbance (fig. 5)",
            e["verdict"] != "stable" and e["infeasible_steps"] > 0 and e["saturated_steps"] > 0,
            desc("lm-early"),
            _run_numbers(e),
        )
    )
    claims.append(
        _claim(
            "lmt-stable-early",
            "LMT stays stable under the early disturbance (figs. 7, 8)",
            S["lmt-early"]["verdict"] == "stable",
            desc("lmt-early"),
            _run_numbers(S["lmt-early"]),
        )
    )
    return claims


def results_markdown(results: dict) -> str:
    lines = [
        "# robotmpc: reproduction of the paper",
        "",
        f"Generated by `robotmpc reproduce` (robotmpc {results['robotmpc_version']}, "
        f"{results['machine']['python']}, {results['machine']['platform']}).",
        "",
        "## Runs",
        "",
        "| scenario | controller | paper fig. | stable | J | max tracking error [rad] | saturated steps | infeasible steps | max abs u [N m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["runs"]:
        s = r["summary"]
        lines.append(
            f"| {r['scenario']} | {r['controller'].upper()} | {r['figure']} | {'yes' if s['stable'] else '**no**'} | "
            f"{s['J']:.0f} | {s['max_tracking_error']:.3f} | {s['saturated_steps']} | {s['infeasible_steps']} | "
            f"{s['max_abs_u'][0]:.1f}, {s['max_abs_u'][1]:.1f} |"
        )
    lines += ["", "## Claims", "", "| id | claim | holds | evidence |", "|---|---|---|---|"]
    for c in results["claims"]:
        lines.append(f"| `{c['id']}` | {c['text']} | {'yes' if c['holds'] else '**no**'} | {c['evidence']} |")
    if "sweep" in results:
        lines += ["", "## Disturbance sweep", "", sweep_markdown(results["sweep"]), "", "![sweep](sweep.png)"]
    if "robustness_skipped" in results:
        lines += ["", "## Robustness: mismatched plants", "", f"Not run: {results['robustness_skipped']}."]
    if "robustness" in results:
        lines += [
            "",
            "## Robustness: mismatched plants",
            "",
            results["robustness"]["markdown"],
            "![robustness](robustness.png)",
        ]
    lines += ["", "## Beyond one configuration", "", *beyond_markdown(results.get("beyond", {}))]
    lines += ["", "## Figures", ""]
    for r in results["runs"]:
        lines.append(f"![{r['scenario']}]({r['figure_file']})")
    return "\n".join(lines) + "\n"


def machine_info() -> dict:
    import casadi
    import osqp

    return {
        "platform": platform.platform(),
        "python": f"Python {platform.python_version()}",
        "casadi": casadi.__version__,
        "osqp": osqp.__version__,
        "numpy": np.__version__,
    }


# The stages of `reproduce`, in order, as its ``progress`` callback names them (a stage
# of several bars adds each one's name: "robustness: payload rejection (sweep 2)").
STAGES = ("runs", "claims", "sweep", "robustness", "robustness: payload limits", "robustness: payload rejection")


@contextlib.contextmanager
def _stage(progress, name: str):
    """Inside: whether to draw progress bars (`robotmpc.runtime.console.progress`),
    routed to ``progress`` as stage ``name`` when it is a callback."""
    if callable(progress):
        with reporting(progress, name):
            yield True
    else:
        yield bool(progress)


def reproduce(
    out: str | Path,
    with_sweep: bool = True,
    progress: bool | Callable[..., None] = True,
    with_robustness: bool = True,
) -> dict:
    """Run every paper scenario and write the results into ``out``.

    Parameters
    ----------
    out : path
        Output directory (created).
    with_sweep : bool
        Also sweep the disturbance amplitude (``sweep.*``).
    progress : bool or callable
        A callable ``progress(stage, done, total, note)`` is told of each
        stage's advance (`STAGES`: ``"runs"``, ``"claims"``, ``"sweep"``, then
        ``"robustness"`` and its parts, ``"robustness: payload limits"``,
        ``"robustness: payload rejection (sweep)"``, ``"... (sweep 2)"``,
        ...; `robotmpc.runtime.console.StageLines`
        draws them, as ``robotmpc reproduce`` does); this function prints
        nothing itself. True: the bars of `robotmpc.runtime.console.progress`
        on a terminal; False: no progress at all.
    with_robustness : bool
        Also run the robustness study on mismatched plants (``robustness.*``,
        `robotmpc.experiments.robustness`, on MuJoCo; where MuJoCo is missing it is
        skipped with one logged warning and ``robustness_skipped`` says why).
    """
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    scenarios = paper_scenarios()
    arm = Arm(scenarios[0].arm)
    linalg = CycleLinearAlgebra(tol=scenarios[0].controller_config.riccati_tol)
    records, runs = {}, []
    with _stage(progress, "runs") as shown, progress_bar(len(scenarios), "runs", shown) as bar:
        for sc in scenarios:
            res = run_scenario(sc, arm, linalg)
            rec = run_record(sc, res)
            records[sc.name] = rec
            run_file = write_json(out / "runs" / f"{sc.name}.json", rec)
            fig = out / f"{sc.name}.png"
            plot_run(rec, fig)
            runs.append(
                {
                    "scenario": sc.name,
                    "controller": sc.controller,
                    "figure": sc.figure,
                    "run_file": str(run_file.relative_to(out)),
                    "figure_file": fig.name,
                    "summary": rec["summary"],
                }
            )
            bar.advance(note=sc.name)
    with _stage(progress, "claims") as shown, progress_bar(1, "claims", shown) as bar:
        claims = evaluate_claims(records)
        bar.advance(note=f"{sum(c['holds'] for c in claims)} of {len(claims)} hold")
    results = {
        "schema": REPRODUCE_SCHEMA,
        "robotmpc_version": __version__,
        "machine": machine_info(),
        "runs": runs,
        "claims": claims,
    }
    if with_sweep:
        windows = {
            "late": next(s for s in scenarios if s.name == "lm-late"),
            "early": next(s for s in scenarios if s.name == "lm-early"),
        }
        with _stage(progress, "sweep") as shown:
            sw = sweep(windows, arm, linalg, progress=shown)
        write_json(out / "sweep.json", sw)
        files.write_text(out / "sweep.md", sweep_markdown(sw) + "\n")
        plot_sweep(sw, out / "sweep.png", stability=windows["late"].stability.to_dict())
        results["sweep"] = sw
    if with_robustness and not _have_mujoco():
        # A dependency, but a platform without its wheel (or --no-deps) may lack it.
        why = "the robustness study needs MuJoCo, which is not installed (pip install mujoco)"
        _log.warning("reproduce: skipped %s", why)
        results["robustness_skipped"] = why
    elif with_robustness:
        results["robustness"] = _robustness(out, scenarios, arm, linalg, progress)
    found = beyond(out)
    if found:
        results["beyond"] = found
    write_json(out / "results.json", results)
    files.write_text(out / "results.md", results_markdown(results))
    return results


def _have_mujoco() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def _robustness(out: Path, scenarios, arm, linalg, progress) -> dict:
    """The robustness study, its payload limits and payload rejection;
    writes ``robustness.json``, ``robustness.md`` and ``robustness.png``."""
    from . import robustness as rb

    windows = {
        "late": next(s for s in scenarios if s.name == "lmt-late"),
        "early": next(s for s in scenarios if s.name == "lmt-early"),
    }
    with _stage(progress, "robustness") as shown:
        study = rb.study(windows, arm, linalg, progress=shown)
    # The payload limits draw no bar: count their runs, at most 1 + steps per controller and
    # offset-free setting (fewer when the largest payload is tracked: the bar then ends early).
    defaults = inspect.signature(rb.largest_tracked_payload).parameters
    n = len(defaults["controllers"].default) * 2 * (1 + defaults["steps"].default)
    with _stage(progress, "robustness: payload limits") as shown:
        with progress_bar(n, "robustness: payload limits", shown) as bar, each_run(lambda _: bar.advance()):
            limits = rb.largest_tracked_payload(windows["late"], arm, linalg)
    with _stage(progress, "robustness: payload rejection") as shown:  # a sweep per mode
        rejection = rb.payload_rejection(windows["late"], arm, linalg, progress=shown)
    result = {"schema": rb.SCHEMA, "study": study, "payload_limits": limits, "payload_rejection": rejection}
    write_json(out / "robustness.json", result)
    files.write_text(out / "robustness.md", rb.robustness_markdown(result) + "\n")
    plot_robustness(result["study"], out / "robustness.png")
    return {"file": "robustness.json", "markdown": rb.robustness_markdown(result)}
