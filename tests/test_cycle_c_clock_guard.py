"""The C cycle's clock guard, a branch no other test pins (issue 33, item 3).

Each test drives the generated C cycle (robotmpc/native/csrc/) into one
branch and checks it against an oracle that is not the code under test. All
inputs are seeded; the numbers below were measured with these seeds.

3. ``test_the_c_clock_guard_skips_every_solve_once_the_cycle_is_late``:
   ``deadline_clock`` on the C backend, whose cycle reads CLOCK_MONOTONIC
   itself: a child process runs with an LD_PRELOAD shim (compiled here)
   whose ``clock_gettime`` advances a fixed step per reading while the test
   asks it to. Four families (LMT and LM saturate, LMT soft, LMT rollout of
   every constrained cycle), 25 seeded two-cycle instances each. At 2 ms per
   reading the C starts no main QP solve, no soft solve and ranks no rollout
   candidate (deadline-fallback with no iteration: 22, 21, 32 and 32 of the
   50 cycles), exactly as the Python pipeline under the same late clock
   (monkeypatched): same status, solver status, iterations, command. With
   deadline_clock off that clock changes nothing, and a clock of 50 us per
   reading (at most 9 readings before the C's last check: 0.45 ms, under
   the 1 ms deadline) changes nothing either: both bit for bit as the plain
   clock with the flag off.

Items 1, 2, 13 and 14: tests/test_cycle_c_branches.py, tests/test_cycle_c_contexts.py.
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
from test_controllers_qp import random_instance
from test_cycle_c_branches import OPT_U, ROOT, TESTS, D

from robotmpc import ArmParams
from robotmpc.control import ControllerConfig, ControlStatus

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
LATE_NS, ON_TIME_NS = 2_000_000, 50_000  # per clock reading; the deadline is 1 ms
CLOCK_FAMILIES = {
    "lmt-saturate": ("lmt", {}),
    "lm-saturate": ("lm", {}),
    "lmt-soft": ("lmt", {"policy": "soft"}),
    "lmt-rollout-constrained": ("lmt", {"policy": "rollout", "rollout_scope": "constrained"}),
}


def _clock_child(shim: str, out: str) -> None:
    """Run in a child process preloaded with `SHIM`: every family's seeded
    two-cycle instances through five runs (see the test), written to ``out``."""
    import robotmpc.control.answer as answer
    import robotmpc.control.base as base
    import robotmpc.control.interpolation as interp
    from robotmpc import Arm
    from robotmpc.control import CONTROLLERS, CycleLinearAlgebra

    step = ctypes.c_int64.in_dll(ctypes.CDLL(shim), "rmpc_test_clock_step")
    arm, la = Arm(ArmParams()), CycleLinearAlgebra()
    fake = [0]

    def late_clock():  # the Python pipeline's clock, LATE_NS per reading
        fake[0] += LATE_NS
        return fake[0]

    def run(kind, cfg, backend, inst, per_reading):
        ctrl = CONTROLLERS[kind](cfg, arm=arm, linalg=la, backend=backend)
        assert ctrl.backend == backend
        clocks = [(m, m._clock) for m in (answer, base, interp)]
        rows = []
        try:
            if backend == "python" and per_reading:
                for m, _ in clocks:
                    m._clock = late_clock
            for (A1, B1), (A2, B2), dx1, dx2, U1, U2 in inst:
                ctrl.reset()
                for dx, U, model in ((dx1, U1, (A1, B1)), (dx2, U2, (A2, B2))):
                    step.value = per_reading if backend == "c" else 0
                    r = ctrl.compute(dx, U, model=model)
                    step.value = 0
                    rows.append(
                        [r.status.value, r.solver_status, r.qp_iterations, r.du.tolist(), r.alpha, r.beta, r.cost]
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
        inst = [random_instance(rng, arm, on) for _ in range(25)]
        results[name] = {
            "late_c": run(kind, on, "c", inst, LATE_NS),
            "late_python": run(kind, on, "python", inst, LATE_NS),
            "late_c_clock_off": run(kind, off, "c", inst, LATE_NS),
            "on_time_c": run(kind, on, "c", inst, ON_TIME_NS),
            "plain_c": run(kind, off, "c", inst, 0),
        }
    Path(out).write_text(json.dumps(results))


def test_the_c_clock_guard_skips_every_solve_once_the_cycle_is_late(arm, tmp_path):
    """deadline_clock on the C backend (see the module docstring): late, the
    C skips what the Python pipeline skips under its late clock; off or on
    time, the clock changes nothing."""
    from robotmpc.control import CONTROLLERS

    for kind, extra in CLOCK_FAMILIES.values():  # libraries built (if stale) here, not under the shim
        assert CONTROLLERS[kind](ControllerConfig(**extra), arm=arm, backend="c").backend == "c"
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
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-5000:]
    results = json.loads(out.read_text())
    for name, runs in results.items():
        late, py = runs["late_c"], runs["late_python"]
        assert len(late) == len(py) == 50
        skipped = 0
        for a, b in zip(py, late):
            assert b[:3] == a[:3], (name, a[:3], b[:3])  # status, solver status, iterations
            np.testing.assert_allclose(b[3], a[3], rtol=0, atol=1e-9)
            assert b[4:6] == pytest.approx(a[4:6], abs=1e-12)
            if b[0] == D.value:
                skipped += 1
                assert b[2] == 0, (name, b)
                assert "OSQP_TIME_LIMIT_REACHED" in b[1] or "rollout: no budget" in b[1], (name, b[1])
            else:  # no solve was started: the LQ plan, or a row no simplex point meets (saturate)
                assert b[0] in (OPT_U.value, ControlStatus.INFEASIBLE_RECOVERED.value) and b[2] == 0, (name, b)
        assert skipped >= 10, (name, skipped)
        # the flag off, or a clock that is not late: nothing changes
        assert runs["late_c_clock_off"] == runs["plain_c"], name
        assert runs["on_time_c"] == runs["plain_c"], name
        assert sum(r[0] == D.value for r in runs["plain_c"]) < skipped, name
        assert any(r[2] > 0 for r in runs["plain_c"]) or name.endswith("constrained"), name
