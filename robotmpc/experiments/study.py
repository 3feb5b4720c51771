"""The Monte-Carlo study of the paper's claims over its free choices.

Each sample of a study file (`robotmpc.experiments.study_file`) is one configuration:
a plan, a disturbance channel and window, controller settings and, where
declared, a plant mismatch. Its task (`robotmpc.experiments.tasks`) bisects LQ's margin
for that configuration, then runs every controller at ``amplitude_factor``
times it and records the verdicts and J. The claims are fractions over the
samples, each with a 95% Wilson interval, and `dependence` shows how the
headline claims vary with each free choice.

``robotmpc study [FILE] --out DIR`` writes ``DIR/study.json`` (schema
``robotmpc.study/1``), ``DIR/study.md`` and one record per sample in
``DIR/samples/`` as it finishes (``--resume`` continues an interrupted
study). The same file and seed give the same samples and the same
``study.json`` (apart from ``run_info``) on any executor.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..runtime import files
from ..runtime.console import progress
from ..runtime.taskstore import TaskStore
from .runs import write_json
from .study_file import Study, draw_sample
from .tasks import CHANNEL_UNITS, channel_shape, check_result, run_task

STUDY_SCHEMA = "robotmpc.study/1"
Z95 = 1.959963984540054  # the standard normal's 97.5% quantile


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial fraction ``k / n`` (``(0, 1)`` for n = 0)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _stable(r: dict, c: str) -> bool:
    return r["runs"][c]["stable"]


def _both_stable(r: dict) -> bool:
    return (
        _stable(r, "lm")
        and _stable(r, "lmt")
        and r["runs"]["lm"]["J"] is not None
        and r["runs"]["lmt"]["J"] is not None
    )


def claim_table(controllers) -> dict:
    """Claim id -> (text, holds(sample), counts(sample)); a sample counts in
    a claim's ``n`` when ``counts`` is true."""
    every = lambda r: True  # noqa: E731
    claims = {
        "lm-fails-lmt-holds": (
            "LM is not stable and LMT is",
            lambda r: not _stable(r, "lm") and _stable(r, "lmt"),
            every,
        ),
        "lmt-fails-lm-holds": (
            "LMT is not stable and LM is",
            lambda r: not _stable(r, "lmt") and _stable(r, "lm"),
            every,
        ),
        "lmt-cheaper-than-lm": (
            "J_LMT < J_LM, among samples where both are stable",
            lambda r: r["runs"]["lmt"]["J"] < r["runs"]["lm"]["J"],
            _both_stable,
        ),
        "lq-fails-lmt-holds": (
            "LQ is not stable and LMT is",
            lambda r: not _stable(r, "lq") and _stable(r, "lmt"),
            every,
        ),
        "lq-fails-lm-holds": ("LQ is not stable and LM is", lambda r: not _stable(r, "lq") and _stable(r, "lm"), every),
        "lmt-fails-lq-holds": (
            "LMT is not stable and LQ is",
            lambda r: not _stable(r, "lmt") and _stable(r, "lq"),
            every,
        ),
        "lm-fails-lq-holds": ("LM is not stable and LQ is", lambda r: not _stable(r, "lm") and _stable(r, "lq"), every),
    }
    if "mpc" in controllers:
        claims["mpc-fails-lmt-holds"] = (
            "the full MPC is not stable and LMT is",
            lambda r: not _stable(r, "mpc") and _stable(r, "lmt"),
            every,
        )
        claims["lmt-fails-mpc-holds"] = (
            "LMT is not stable and the full MPC is",
            lambda r: not _stable(r, "lmt") and _stable(r, "mpc"),
            every,
        )
    return claims


def _fractions(samples: list[dict], claims: dict) -> dict:
    out = {}
    for cid, (text, holds, counts) in claims.items():
        among = [s for s in samples if counts(s["result"])]
        k = sum(bool(holds(s["result"])) for s in among)
        lo, hi = wilson(k, len(among))
        out[cid] = {
            "text": text,
            "holds": k / len(among) if among else None,
            "k": k,
            "n": len(among),
            "ci_low": lo,
            "ci_high": hi,
        }
    return out


def _quantiles(v: list[float]) -> dict:
    if not v:
        return {"n": 0}
    a = np.asarray(v)
    q = np.quantile(a, [0.05, 0.25, 0.5, 0.75, 0.95])
    return {
        "n": int(a.size),
        "mean": float(a.mean()),
        "min": float(a.min()),
        "p5": float(q[0]),
        "p25": float(q[1]),
        "median": float(q[2]),
        "p75": float(q[3]),
        "p95": float(q[4]),
        "max": float(a.max()),
        "negative": int((a < 0).sum()),
    }


def _bins(name: str, values: list) -> list[tuple[str, object]]:
    """(label, predicate) bins of one free choice: its values when few, else terciles."""
    distinct = sorted(set(values), key=str)
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if not numeric or len(distinct) <= 6:
        return [(str(v), (lambda x, v=v: x == v)) for v in distinct]
    lo, hi = np.quantile(np.asarray(values, float), [1 / 3, 2 / 3])
    return [
        (f"<= {lo:.3g}", lambda x: x <= lo),
        (f"({lo:.3g}, {hi:.3g}]", lambda x: lo < x <= hi),
        (f"> {hi:.3g}", lambda x: x > hi),
    ]


DEPENDENCE_CLAIMS = ("lm-fails-lmt-holds", "lmt-fails-lm-holds", "lmt-cheaper-than-lm")


def dependence(samples: list[dict], claims: dict) -> dict:
    """Per free choice, per bin of its values: the headline claims' fractions."""
    if not samples:
        return {}
    out = {}
    names = list(samples[0]["free"])
    sub = {c: claims[c] for c in DEPENDENCE_CLAIMS}
    for name in names:
        values = [s["free"][name] for s in samples]
        if len(set(map(str, values))) < 2:
            continue  # a constant: nothing depends on it here
        rows = []
        for label, pred in _bins(name, values):
            inside = [s for s in samples if pred(s["free"][name])]
            rows.append({"bin": label, "samples": len(inside), "claims": _fractions(inside, sub)})
        out[name] = rows
    return out


def study_tasks(study: Study, arm) -> list[dict]:
    """The study's tasks (one per sample), drawn here so they are known before any runs."""
    u_max = list(study.u_max)
    tasks = []
    for i in range(study.samples):
        s = draw_sample(study, i, arm)
        ch = s["free"]["channel"]
        tasks.append(
            {
                "id": f"sample-{i:05d}",
                "kind": "sample",
                "index": i,
                "free": s["free"],
                "tries": s["tries"],
                "scenario": s["scenario"],
                "shape": list(channel_shape(ch, u_max)),
                "amplitude_factor": s["free"]["amplitude_factor"],
                "controllers": list(study.controllers),
                "margin": dict(study.margin),
            }
        )
    return tasks


def summarise(study: Study, tasks: list[dict], results: list[dict]) -> dict:
    """The study's report (plain data; no timing, so it is the same on every executor)."""
    samples = [{"free": t["free"], "result": r} for t, r in zip(tasks, results)]
    valid = [s for s in samples if s["result"]["runs"]]
    claims = claim_table(study.controllers)
    early = [s for s in valid if s["free"]["onset"] < study.early_onset_fraction]
    ratio = [
        s["result"]["runs"]["lmt"]["J"] / s["result"]["runs"]["lm"]["J"] - 1.0
        for s in valid
        if _both_stable(s["result"]) and s["result"]["runs"]["lm"]["J"] > 0
    ]
    frac = _fractions(valid, claims)
    early_frac = _fractions(early, {c: claims[c] for c in DEPENDENCE_CLAIMS})
    for cid, v in early_frac.items():
        frac[f"{cid}-early"] = dict(
            v,
            text=v["text"] + f", in windows starting in the first "
            f"{100 * study.early_onset_fraction:g}% of the motion"
            + (" (the paper's early-window claim)" if cid == "lm-fails-lmt-holds" else ""),
        )
    return {
        "schema": STUDY_SCHEMA,
        "study": study.name,
        "file": _file_label(study.source),
        "file_sha256": _sha256(study.source),
        "description": study.description,
        "samples": study.samples,
        "seed": study.seed,
        "controllers": list(study.controllers),
        "valid_samples": len(valid),
        "void_samples": len(samples) - len(valid),
        "void_reason": "LQ does not keep the sample's plan stable undisturbed (LQ margin 0)",
        "units": CHANNEL_UNITS,
        "early_onset_fraction": study.early_onset_fraction,
        "claims": frac,
        "j_lmt_over_lm_minus_1": _quantiles(ratio),
        "dependence": dependence(valid, claims),
        "runs": sum(r["lq_margin"]["runs"] + len(r["runs"]) for r in results),
    }


def run_study(
    study: Study, out_dir: str | Path, executor, arm=None, resume: bool = False, show_progress: bool = True
) -> dict:
    """Draw, run (or resume) and summarise ``study``; writes its files.

    Parameters
    ----------
    study : robotmpc.experiments.study_file.Study
    out_dir : path
        Gets ``study.json``, ``study.md`` and ``samples/``.
    executor : robotmpc.runtime.executors.Executor
    arm : robotmpc.Arm, optional
        The base scenario's arm (for the plans' nominal torques); loaded if omitted.
    resume : bool
        Keep the samples already recorded in ``out_dir/samples``.
    show_progress : bool
        Draw a progress bar on a terminal.
    """
    from ..native.arm import Arm
    from .scenarios import scenario_from_dict

    arm = arm if arm is not None else Arm(scenario_from_dict(study.base_data, study.source).arm)
    tasks = study_tasks(study, arm)
    out_dir = Path(out_dir)
    store = TaskStore(out_dir / "samples", resume=resume, check=check_result)
    todo = store.pending(tasks)
    t0 = time.perf_counter()
    with progress(len(tasks), f"study {study.name}", show_progress) as advance:
        advance(len(tasks) - len(todo))
        for task, result in executor.run(run_task, todo):
            store.put(task, result)
            advance()
    report = summarise(study, tasks, store.results(tasks))
    seconds = time.perf_counter() - t0
    report["run_info"] = {
        **executor.describe(),
        "samples_run_now": len(todo),
        "seconds": round(seconds, 1),
        "samples_per_second": round(len(todo) / seconds, 3) if todo and seconds > 0 else None,
    }
    write_json(out_dir / "study.json", report)
    files.write_text(out_dir / "study.md", study_markdown(report) + "\n")
    return report


def _pct(v: dict) -> str:
    if v["holds"] is None:
        return "- (n = 0)"
    return f"{100 * v['holds']:.1f}% [{100 * v['ci_low']:.1f}, {100 * v['ci_high']:.1f}] (n = {v['n']})"


BUNDLED = "(bundled)"


def _file_label(source: str) -> str:
    """The study file as the report names it: a bundled file by its name
    (the same on every machine), another by the path it was given as."""
    from .study_file import STUDY_DIR

    path = Path(source)
    return f"{path.name} {BUNDLED}" if path.parent == STUDY_DIR else source


def _sha256(source: str) -> str | None:
    import hashlib

    path = Path(source)
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def _file_arg(label: str) -> str:
    """The command-line argument that names the study file (none for the default)."""
    from .study_file import DEFAULT_STUDY

    if label == f"{DEFAULT_STUDY.name} {BUNDLED}":
        return ""
    return f"{label.removesuffix(' ' + BUNDLED)} "


def study_markdown(r: dict) -> str:
    lines = [
        f"# Study `{r['study']}`: {r['samples']} samples, seed {r['seed']}",
        "",
        r["description"],
        "",
        f"{r['valid_samples']} valid samples ({r['void_samples']} void: {r['void_reason']}).",
        "",
        "| claim | holds in [95% Wilson interval] | what it says |",
        "|---|---|---|",
    ]
    for cid, v in r["claims"].items():
        lines.append(f"| `{cid}` | {_pct(v)} | {v['text']} |")
    q = r["j_lmt_over_lm_minus_1"]
    lines.append("")
    if q["n"]:
        lines.append(
            f"J_LMT / J_LM - 1 where both are stable (n = {q['n']}): median {q['median']:+.2e}, "
            f"p5 {q['p5']:+.2e}, p95 {q['p95']:+.2e}, min {q['min']:+.2e}, max {q['max']:+.2e}; "
            f"LMT cheaper in {q['negative']} of {q['n']}."
        )
    lines += ["", "## How the headline claims depend on the free choices", ""]
    lines.append("| choice | bin | samples | " + " | ".join(f"`{c}`" for c in DEPENDENCE_CLAIMS) + " |")
    lines.append("|---|---|---|" + "---|" * len(DEPENDENCE_CLAIMS))
    for name, rows in r["dependence"].items():
        for row in rows:
            lines.append(
                f"| {name} | {row['bin']} | {row['samples']} | "
                + " | ".join(_pct(row["claims"][c]) for c in DEPENDENCE_CLAIMS)
                + " |"
            )
    lines += [
        "",
        f"onset is the window's start as a fraction of the motion; amplitude_factor the amplitude in "
        f"units of the sample's LQ margin. Command: `robotmpc study {_file_arg(r['file'])}--samples {r['samples']} "
        f"--seed {r['seed']} --out DIR`.",
    ]
    return "\n".join(lines)


def studies_markdown(studies: list[tuple[str, dict]], claims: list[str] | None = None) -> str:
    """Several studies' claims side by side (the same study file on other
    bases, e.g. another infeasibility policy).

    Parameters
    ----------
    studies : list of (str, dict)
        A label and a ``robotmpc.study/1`` record, per column.
    claims : list of str, optional
        The claims' ids, in row order (default: the first study's, all).

    Returns
    -------
    str
        One row per claim: its text, then each study's fraction with its
        95% Wilson interval and n.

    Raises
    ------
    ValueError
        A claim that a study does not report.
    """
    ids = list(studies[0][1]["claims"]) if claims is None else list(claims)
    lines = ["| claim | " + " | ".join(label for label, _ in studies) + " |", "|---|" + "---|" * len(studies)]
    for cid in ids:
        missing = [label for label, r in studies if cid not in r["claims"]]
        if missing:
            raise ValueError(f"claim {cid!r} is not in the studies {missing}")
        text = studies[0][1]["claims"][cid]["text"]
        lines.append(f"| `{cid}`: {text} | " + " | ".join(_pct(r["claims"][cid]) for _, r in studies) + " |")
    return "\n".join(lines)
