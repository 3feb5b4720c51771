"""The LMT (alpha, beta) QPs of the paper's scenarios, recorded as the controller hands them to OSQP.

`record` flies LMT scenarios (saturate policy) on the Python pipeline
(``backend="python"``) and keeps, in order, every first solve's
(H, f, G, lo, hi), iteration cap and answer, the refinements, the rebuilds
and cold starts of one instance, and the controller's resets, so that the
warm starts can be replayed. benchmarks/qp_exact.py times the recorded
solves in C (its harness replays the events), benchmarks/osqp_settings.py
replays them through other OSQP settings.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robotmpc.control.qp_embedded import QPLibrary
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.runs import make_controller
from robotmpc.experiments.scenarios import load_scenario
from robotmpc.native.arm import Arm
from robotmpc.problem.qp import DATA_REJECTED
from robotmpc.problem.settings import InfeasibilityPolicy
from robotmpc.sim.plants import make_plant
from robotmpc.sim.simulation import simulate

DEFAULT_SCENARIOS = tuple(sorted(p.stem for p in PAPER_SCENARIO_DIR.glob("lmt-*.toml")))
N = 2  # LMT: theta = (alpha, beta)
# Event kinds (those of benchmarks/qp_exact.py's instance file, its harness's KIND_*).
FRESH, SOLVE, REFINE, RESET = 0, 1, 2, 3


def _scenario(name: str):
    path = Path(name)
    if not path.suffix:
        path = PAPER_SCENARIO_DIR / f"{name}.toml"
    return load_scenario(path)


def record(names) -> tuple[list[dict], QPLibrary]:
    """Fly each scenario on the Python pipeline and record its LMT controller's QP events.

    Returns the runs (name, events) and the QP library of their (common) layout.
    An event is ``(RESET, 0)`` (the controller reset: every instance set up
    anew), ``(FRESH, role)`` (one instance rebuilt or cold-started on its
    own), ``(SOLVE, role, cap, (H, f, G, lo, hi), QPSolution)`` or ``(REFINE,
    role, cap, eps)``.
    """
    runs, library = [], None
    for name in names:
        sc = _scenario(name)
        cfg = sc.controller_config
        if sc.controller != "lmt":
            raise SystemExit(f"{sc.name}: controller {sc.controller!r}, not lmt")
        if cfg.policy is not InfeasibilityPolicy.SATURATE:
            raise SystemExit(f"{sc.name}: policy {cfg.policy.value}; only the saturate policy's hard QP is compared")
        lib = QPLibrary(cfg, N)  # the layout's embedded OSQP (NotBuiltError if `make codegen` has not built it)
        if library is None:
            library = lib
        elif lib.path != library.path:
            raise SystemExit(f"{sc.name}: its QP layout is {lib.path}, the others' {library.path}: run them apart")
        arm = Arm(sc.arm, build="never")
        plant = make_plant(sc.plant, sc.arm, arm=arm, urdf=sc.urdf)
        ctrl = make_controller(sc.controller, sc, arm, backend="python")
        ctrl = getattr(ctrl, "inner", ctrl)  # OffsetFree wraps the LMT controller
        if ctrl.backend != "python":
            raise SystemExit(f"{sc.name}: the controller runs the {ctrl.backend} backend")
        events: list[tuple] = []
        resetting = [False]
        for role, qp in (("compact", ctrl._qp_small), ("full", ctrl._qp)):
            _wrap(qp, library.roles.index(role), events, resetting)
        _wrap_reset(ctrl, events, resetting)
        result = simulate(arm, ctrl, sc.trajectory, sc.disturbance, sc.duration, sc.stability, plant, sc.supervisor)
        if result.backend not in (None, "python"):
            raise SystemExit(f"{sc.name}: ran on the {result.backend} backend")
        runs.append({"name": sc.name, "events": events})
    return runs, library


def _wrap_reset(ctrl, events: list, resetting: list) -> None:
    """Record ``ctrl.reset`` (`simulate` calls it first) as one RESET event."""
    reset = ctrl.reset

    def reset_():
        events.append((RESET, 0))
        resetting[0] = True
        try:
            reset()
        finally:
            resetting[0] = False

    ctrl.reset = reset_


def _wrap(qp, role: int, events: list, resetting: list) -> None:
    """Record ``qp``'s solves (the arguments, copied, and the answer), refinements and rebuilds."""
    solve, refine, rebuild, cold_start = qp.solve, qp.refine, qp.rebuild, qp.cold_start

    def cap_of(max_iter):
        return qp.max_iter if max_iter is None else min(int(max_iter), qp.max_iter)

    def solve_(H, f, G, lo, hi, max_iter=None):
        data = tuple(np.array(a, dtype=float) for a in (H, f, G, lo, hi))
        at = len(events)
        events.append(None)  # its place: a broken solve's rebuild comes after it
        sol = solve(H, f, G, lo, hi, max_iter=max_iter)
        if sol.status is DATA_REJECTED:  # answered without calling OSQP: not an instance
            del events[at]
        else:
            events[at] = (SOLVE, role, cap_of(max_iter), data, sol)
        return sol

    def refine_(eps=1e-10, max_iter=None):
        events.append((REFINE, role, cap_of(max_iter), float(eps)))
        return refine(eps, max_iter=max_iter)

    def rebuild_():
        if not resetting[0]:
            events.append((FRESH, role))
        rebuild()

    def cold_start_():
        if not resetting[0]:
            events.append((FRESH, role))
        cold_start()

    qp.solve, qp.refine, qp.rebuild, qp.cold_start = solve_, refine_, rebuild_, cold_start_
