"""A small Monte-Carlo study on a Dask cluster: how often LMT holds where LM or LQ fails.

Needs dask.distributed (``pip install '.[dask]'``). Without a scheduler address the
executor starts a LocalCluster of two worker processes here and stops it at the end;
``DaskExecutor(scheduler="tcp://host:8786")`` runs the same study on a running cluster.
"""

from pathlib import Path

from robotmpc.experiments.study import run_study
from robotmpc.experiments.study_file import load_study
from robotmpc.runtime.executors import DaskExecutor


def main() -> None:
    study = load_study(Path(__file__).with_name("study_small.toml"))
    out = Path("study-small")  # in the current directory: study.json, study.md, samples/*.json

    with DaskExecutor(workers=2) as executor:  # the same file and seed give the same report on any executor
        report = run_study(study, out, executor, resume=True, show_progress=False)  # resume: keep stored samples

    info = report["run_info"]  # the only part of the report that depends on the executor and the machine
    print(f"{report['samples']} samples, {report['runs']} closed-loop runs", end="")
    print(f" ({info['samples_run_now']} samples run now, in {info['seconds']} s)")
    for claim in ("lq-fails-lmt-holds", "lm-fails-lmt-holds", "lmt-cheaper-than-lm"):
        c = report["claims"][claim]  # a fraction with its 95% Wilson interval
        print(f"{claim:20s} {c['k']} of {c['n']}, 95% [{c['ci_low']:.2f}, {c['ci_high']:.2f}]: {c['text']}")
    print(f"report: {out / 'study.md'}")
    assert report["valid_samples"] + report["void_samples"] == study.samples


if __name__ == "__main__":  # the workers are new processes that import this file: start the cluster once
    main()
