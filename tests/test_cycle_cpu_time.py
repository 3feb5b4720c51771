"""The closed loop times each controller call twice: wall time and the thread's CPU time.

The bench reports both (`robotmpc bench`: ``total_us`` and ``cpu_us``), so a
machine's other load, which lengthens the wall time of a call but not its CPU
time, can be told from the controller's own work. The oracle is what the two
clocks must show for a call that sleeps (wall time, no CPU time) and for one
that spins (both).
"""

from __future__ import annotations

import time

import numpy as np

from robotmpc.control import LQ
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.sim.simulation import ClosedLoop

SLEEP = 0.004  # s
SPIN = 0.002  # s


class _Timed:
    """LQ behind a call that first sleeps, or spins, for a fixed time."""

    def __init__(self, inner, spin: bool):
        self.inner, self.spin = inner, spin
        self.config, self.name = inner.config, inner.name

    def reset(self):
        self.inner.reset()

    def compute(self, *args, **kwargs):
        if self.spin:
            end = time.thread_time() + SPIN
            while time.thread_time() < end:
                pass
        else:
            time.sleep(SLEEP)
        return self.inner.compute(*args, **kwargs)


def _loop(arm, spin: bool, periods: int = 5) -> ClosedLoop:
    sc = next(s for s in paper_scenarios() if s.name == "lq-late")
    lp = ClosedLoop(
        arm, _Timed(LQ(sc.controller_config, arm=arm), spin), sc.trajectory, sc.disturbance, sc.duration, sc.stability
    )
    for _ in range(periods):
        lp.step()
    return lp


def test_a_sleeping_call_costs_wall_time_and_no_cpu_time(arm):
    lp = _loop(arm, spin=False)
    wall, cpu = lp.cycle_ns[: lp.k] * 1e-9, lp.cycle_cpu_ns[: lp.k] * 1e-9
    assert np.all(wall >= SLEEP)
    assert np.all(cpu < 0.5 * SLEEP) and np.all(cpu > 0)


def test_a_spinning_call_costs_its_cpu_time_and_never_more_than_its_wall_time(arm):
    lp = _loop(arm, spin=True)
    wall, cpu = lp.cycle_ns[: lp.k] * 1e-9, lp.cycle_cpu_ns[: lp.k] * 1e-9
    assert np.all(cpu >= SPIN)
    assert np.all(cpu <= wall + 1e-4)  # one thread: its CPU time fits in the call's wall time (clock grain)
