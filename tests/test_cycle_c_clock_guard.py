"""The deadline's clock pays for every phase (issue 35, item 3; the C's clock
guard: issue 33, item 3).

With ``deadline_clock`` the cycle starts no phase that would end past the
deadline at the cost it took when it last ran, halves that cost so the phase
is tried again, and hands back the fallback for where it stands
(`robotmpc.control.deadline`). The C cycle reads CLOCK_MONOTONIC itself: a
child process runs with an LD_PRELOAD shim (compiled here) whose
``clock_gettime`` advances a fixed step S per reading while the test asks it
to; the Python pipeline runs under a clock of the same step (monkeypatched).

``test_each_phase_is_paid_from_the_clock``: six families (LMT and LM
saturate, LMT soft, LMT rollout of every constrained cycle, LQ, and the MPC
peer, which the clock never pays), 20 seeded two-cycle instances each, one
controller per family and step, reset every four cycles (the measured costs
outlive a reset). The steps 1100, 600, 400, 300, 220 and 180 us per reading
make each check the first late one. The oracle is the rule worked out on
the readings (phase j starts at j S, its cost is S once it ran, halved when
held back) and scipy's DARE: the phase named, the phases' times, the command
(the last good gain, the LQ command, du = 0 before any good cycle), what
`gains` and `prediction` then read, LMT's tail continued from it, the LQ
plan's violation. C and Python agree on every field and on the tail. With
the flag off the clock changes nothing; at 50 us per reading every phase is
paid, and only a QP solve whose iterations the rest of the deadline does not
pay for is cut (and the solver's warm start for the rest of that run),
alike in both backends.

Items 1, 2, 13 and 14 of issue 33: tests/test_cycle_c_branches.py, tests/test_cycle_c_contexts.py.
"""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from test_controllers_qp import random_instance
from test_cycle_c_branches import OPT_U, ROOT, TESTS, D

from robotmpc import ArmParams
from robotmpc.control import ControllerConfig

# ------------------------------------------------- 3. the C's clock guard
SHIM = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdint.h>
#include <time.h>
/* clock_gettime for the tests: the real clock while rmpc_test_clock_step is 0,
   else a clock that advances by that many ns at every reading. */
volatile int64_t rmpc_test_clock_step = 0;
static int64_t fake_ns = 1000000000LL;
int clock_gettime(clockid_t id, struct timespec* ts) {
    static int (*real)(clockid_t, struct timespec*) = 0;
    if (!rmpc_test_clock_step) {
        if (!real) real = (int (*)(clockid_t, struct timespec*))dlsym(RTLD_NEXT, "clock_gettime");
        return real(id, ts);
    }
    fake_ns += rmpc_test_clock_step;
    ts->tv_sec = (time_t)(fake_ns / 1000000000LL);
    ts->tv_nsec = (long)(fake_ns % 1000000000LL);
    return 0;
}
"""
STEPS_US = (1100, 600, 400, 300, 220, 180)  # per clock reading; the deadline is 1 ms
ON_TIME_NS = 50_000
DEADLINE_NS = 1_000_000
CLOCK_FAMILIES = {
    "lmt-saturate": ("lmt", {}),
    "lm-saturate": ("lm", {}),
    "lmt-soft": ("lmt", {"policy": "soft"}),
    "lmt-rollout-constrained": ("lmt", {"policy": "rollout", "rollout_scope": "constrained"}),
    "lq": ("lq", {}),
    "mpc": ("mpc", {}),  # not paid from the clock: never a fallback
}
N_INSTANCES = 20


def _clock_child(shim: str, out: str) -> None:
    """Run in a child process preloaded with `SHIM`: every family's seeded
    two-cycle instances under each clock (see the module), written to ``out``."""
    import robotmpc.control.answer as answer
    import robotmpc.control.base as base
    import robotmpc.control.interpolation as interp
    from robotmpc import Arm
    from robotmpc.control import CONTROLLERS, CycleLinearAlgebra
    from robotmpc.control.mpc import MPC

    kinds = {**CONTROLLERS, "mpc": MPC}

    step = ctypes.c_int64.in_dll(ctypes.CDLL(shim), "rmpc_test_clock_step")
    arm, la = Arm(ArmParams()), CycleLinearAlgebra()

    def run(kind, cfg, backend, inst, per_reading):
        ctrl = kinds[kind](cfg, arm=arm, linalg=la, backend=backend)
        assert ctrl.backend == backend
        fake = [0]

        def fake_clock():  # the Python pipeline's clock, per_reading ns per reading
            fake[0] += per_reading
            return fake[0]

        clocks = [(m, m._clock) for m in (answer, base, interp)]
        rows = []
        try:
            if backend == "python" and per_reading:
                for m, _ in clocks:
                    m._clock = fake_clock
            for i, ((A1, B1), (A2, B2), dx1, dx2, U1, U2) in enumerate(inst):
                if i % 2 == 0:  # four cycles, then a reset
                    ctrl.reset()
                for dx, U, model in ((dx1, U1, (A1, B1)), (dx2, U2, (A2, B2))):
                    step.value = per_reading if backend == "c" else 0
                    r = ctrl.compute(dx, U, model=model)
                    step.value = 0
                    tail = ctrl._cycle.tail if backend == "c" else ctrl._tail
                    try:  # what the last good cycle kept (after a kept gain: that gain, this model)
                        kept = [ctrl.gains().K_lq.tolist(), ctrl.prediction().du[:3].tolist()]
                    except RuntimeError:  # no good cycle since the reset
                        kept = None
                    t = r.times
                    rows.append(
                        [
                            r.status.value,
                            r.solver_status,
                            r.qp_iterations,
                            r.du.tolist(),
                            r.alpha,
                            r.beta,
                            r.cost,
                            r.deadline_phase,
                            r.gains_path,
                            r.max_violation,
                            None if tail is None else np.asarray(tail).tolist(),
                            kept,
                            [t.model, t.gains, t.cost_matrix, t.constraints, t.qp],
                        ]
                    )
        finally:
            step.value = 0
            for m, f in clocks:
                m._clock = f
        return rows

    results = {}
    for name, (kind, extra) in CLOCK_FAMILIES.items():
        on, off = ControllerConfig(deadline_clock=True, **extra), ControllerConfig(**extra)
        rng = np.random.default_rng(331)
        inst = [random_instance(rng, arm, on) for _ in range(N_INSTANCES)]
        runs = {
            "late_clock_off": run(kind, off, "c", inst, STEPS_US[0] * 1000),
            "on_time_c": run(kind, on, "c", inst, ON_TIME_NS),
            "on_time_python": run(kind, on, "python", inst, ON_TIME_NS),
            "plain_c": run(kind, off, "c", inst, 0),
            "plain_python": run(kind, off, "python", inst, 0),
        }
        for s in STEPS_US:
            runs[f"c_{s}"] = run(kind, on, "c", inst, s * 1000)
            runs[f"python_{s}"] = run(kind, on, "python", inst, s * 1000)
        results[name] = runs
    Path(out).write_text(json.dumps(results))


def _lq_gain(A, B, Q, R):
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def _lq_plan_violation(A, B, K, dx, U, u_max):
    """The LQ plan's largest violation of |U_i + du_i| <= u_max, i < N (numpy)."""
    Phi, w, v = A - B @ K, dx.copy(), 0.0
    for Ui in U:
        du = -K @ w
        v = max(v, float(np.max(np.abs(Ui + du) - u_max)))
        w = Phi @ w
    return max(v, 0.0)


def _expected(kind, S, costs, lq_breaks):
    """The rule on the readings: phase j (1: K_LQ, 2: the LQ plan's check, 3:
    K_ML, 4: the cost matrix, 5: the rows) starts at j S; its cost is S once
    it ran, halved when it is not started. The phase not paid for (and which
    check), or "" when the cycle reaches its QP (or ends before it)."""
    names = ("gains", "constraints", "gains", "cost_matrix", "constraints")
    for j in range(1, 6):
        if j * S + costs[j - 1] > DEADLINE_NS:
            costs[j - 1] //= 2
            return names[j - 1], j
        costs[j - 1] = S
        if kind == "lq" or (j == 2 and not lq_breaks):
            return "", j
    return "", 6


def test_each_phase_is_paid_from_the_clock(arm, tmp_path):
    """deadline_clock on both backends (see the module docstring): each
    check, the first late one at its step, hands back its fallback, as the
    rule and scipy say; off or on time, the clock changes nothing."""
    from robotmpc.control import CONTROLLERS
    from robotmpc.control.mpc import MPC

    for kind, extra in CLOCK_FAMILIES.values():  # libraries built (if stale) here, not under the shim
        assert {**CONTROLLERS, "mpc": MPC}[kind](ControllerConfig(**extra), arm=arm, backend="c").backend == "c"
    src, shim = tmp_path / "clock_shim.c", tmp_path / "clock_shim.so"
    src.write_text(SHIM)
    subprocess.run(
        [os.environ.get("CC", "gcc"), "-O2", "-fPIC", "-shared", str(src), "-o", str(shim), "-ldl"], check=True
    )
    out = tmp_path / "clock.json"
    code = f"import sys; sys.path.insert(0, {str(TESTS)!r}); import {__name__} as m; m._clock_child(sys.argv[1], sys.argv[2])"
    env = dict(os.environ, LD_PRELOAD=" ".join(filter(None, [str(shim), os.environ.get("LD_PRELOAD")])))
    proc = subprocess.run(
        [sys.executable, "-c", code, str(shim), str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-5000:]
    results = json.loads(out.read_text())
    cfg = ControllerConfig()
    rng = np.random.default_rng(331)
    inst = [random_instance(rng, arm, cfg) for _ in range(N_INSTANCES)]
    seen = set()
    for name, runs in results.items():
        kind = CLOCK_FAMILIES[name][0]
        for S_us in STEPS_US:
            S = S_us * 1000
            c_rows, py_rows = runs[f"c_{S_us}"], runs[f"python_{S_us}"]
            assert len(c_rows) == len(py_rows) == 2 * N_INSTANCES
            costs = [0] * 5
            for i, ((A1, B1), (A2, B2), dx1, dx2, U1, U2) in enumerate(inst):
                if i % 2 == 0:
                    K_good = None  # the last good cycle's gain since the reset
                for k, (A, B, dx, U) in enumerate(((A1, B1, dx1, U1), (A2, B2, dx2, U2))):
                    c, py = c_rows[2 * i + k], py_rows[2 * i + k]
                    where = (name, S_us, i, k)
                    if kind == "mpc":  # not paid from the clock
                        assert c[0] == py[0] != D.value and c[7] == py[7] == "", (where, c, py)
                        continue
                    # the two backends agree: status, solver status, iterations, phase, gains path; the
                    # command, its cost and violation, alpha and beta, the phases' times (the same readings)
                    assert c[:3] == py[:3] and c[7:9] == py[7:9] and c[12] == py[12], (where, c, py)
                    np.testing.assert_allclose(c[3], py[3], rtol=0, atol=1e-9, err_msg=str(where))
                    np.testing.assert_allclose(c[4:7] + [c[9]], py[4:7] + [py[9]], rtol=1e-9, atol=1e-9)
                    assert (c[11] is None) == (py[11] is None), (where, c[11], py[11])  # gains(), prediction()
                    if c[11] is not None:
                        np.testing.assert_allclose(c[11][0], py[11][0], rtol=1e-9, atol=1e-12, err_msg=str(where))
                        np.testing.assert_allclose(c[11][1], py[11][1], rtol=1e-9, atol=1e-9, err_msg=str(where))
                    assert (c[10] is None) == (py[10] is None), (where, c[10], py[10])  # LMT's tail, continued alike
                    if c[10] is not None:
                        np.testing.assert_allclose(c[10], py[10], rtol=1e-9, atol=1e-12, err_msg=str(where))
                    K = _lq_gain(A, B, cfg.Q, cfg.R)
                    breaks = _lq_plan_violation(A, B, K, dx, U, cfg.u_max)
                    phase, j = _expected(kind, S, costs, breaks > 0)
                    du = np.array(c[3])
                    if phase:
                        seen.add((phase, j))
                        assert c[0] == D.value and c[7] == phase, (where, phase, j, c)
                        assert c[2] == 0 and "no time for" in c[1], (where, c)
                        # each phase that ran took one step of the clock (K_LQ and K_ML are both "gains")
                        ran = {1: [S, 0, 0, 0, 0], 2: [S, S, 0, 0, 0], 3: [S, S, 0, S, 0], 4: [S, 2 * S, 0, S, 0]}
                        assert c[12] == ran.get(j, [S, 2 * S, S, S, 0]), (where, c[12])
                    if j == 1 and phase:  # no time for K_LQ: the last good gain, or nothing
                        assert c[8] == ("kept" if K_good is not None else "none"), (where, c)
                        want = np.zeros(2) if K_good is None else -K_good @ dx
                        np.testing.assert_allclose(du, want, rtol=1e-6, atol=1e-9, err_msg=str(where))
                        assert np.isnan(c[6]) and np.isnan(c[9]), (where, c)
                        if K_good is not None:  # what gains() reads: the kept gain; LMT's tail its plan
                            np.testing.assert_allclose(c[11][0], K_good, rtol=1e-6, atol=1e-9, err_msg=str(where))
                            np.testing.assert_allclose(c[11][1][0], -K_good @ dx, rtol=1e-6, atol=1e-9)
                            if kind == "lmt":
                                want = (A - B @ K_good) @ dx
                                np.testing.assert_allclose(c[10], want, rtol=1e-6, atol=1e-9, err_msg=str(where))
                        else:
                            assert c[11] is None, (where, c[11])  # nothing kept since the reset
                        continue  # nothing kept: K_good stays
                    K_good = K
                    if phase:  # K_LQ is this cycle's: the LQ command, and LMT's tail its plan
                        np.testing.assert_allclose(du, -K @ dx, rtol=1e-6, atol=1e-9, err_msg=str(where))
                        if kind == "lmt":
                            np.testing.assert_allclose(
                                c[10], (A - B @ K) @ dx, rtol=1e-6, atol=1e-9, err_msg=str(where)
                            )
                        if j == 2:
                            assert np.isnan(c[9]), (where, c)  # the rows not checked
                        else:
                            assert c[9] == pytest.approx(breaks, rel=1e-6, abs=1e-9), (where, c[9], breaks)
                    elif j == 6:  # the QP's turn: its reading is 7 S, late for every step here
                        if c[0] == D.value:
                            seen.add(("qp", 7))
                            assert c[7] == "qp" and c[2] == 0, (where, c)
                        else:  # no solve was started: a row no simplex point meets (saturate)
                            assert c[0] == "infeasible-recovered" and c[2] == 0, (where, c)
                    else:  # ended before the QP: LQ, or the LQ plan meets every row
                        assert c[0] == OPT_U.value and c[7] == "", (where, c)
    # every check was the first late one somewhere, the QP's too
    assert seen >= {("gains", 1), ("constraints", 2), ("gains", 3), ("cost_matrix", 4), ("constraints", 5), ("qp", 7)}
    for name, runs in results.items():
        # the flag off, or a clock that is not late: nothing changes (but the phases' times)
        def untimed(rows):
            return [r[:12] for r in rows]

        assert untimed(runs["late_clock_off"]) == untimed(runs["plain_c"]), name
        assert all(r[7] in ("", "qp") for r in runs["plain_c"]), name
        # on time, every phase is paid; the QP's iterations are capped at what is left of the deadline
        # when it starts (1 ms less 5 readings of 50 us), so a long solve may be cut, alike in both
        # (and the solver's warm start then differs for the rest of that run of four cycles)
        cut = set()
        rows = zip(runs["on_time_c"], runs["on_time_python"], runs["plain_c"], runs["plain_python"])
        for i, (c, py, plain_c, plain_py) in enumerate(rows):
            assert c[7] in ("", "qp") and c[:3] == py[:3] and c[7] == py[7], (name, c, py)
            if (c[:12] != plain_c[:12] or py[:12] != plain_py[:12]) and i // 4 not in cut:
                assert c[7] == "qp" and c[2] <= plain_c[2], (name, c, plain_c)  # a solve cut, no later
                cut.add(i // 4)
        assert len(cut) <= 3, (name, cut)  # a rare solve needs that many iterations
