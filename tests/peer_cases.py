"""What the peers' tests share (tests/test_do_mpc_peer.py, tests/test_crocoddyl_peer.py,
tests/test_peers_and_bench.py): one cycle of a peer with the windows the closed loop
passes, and a stand-in for the bench's run that records which controllers it was given."""

from __future__ import annotations

import numpy as np


def peer_cycle(ctrl, nom, k, dx, shift=0):
    """One cycle at step k of the plan, with the loop's windows (x_nominal
    read ``shift`` periods late to model a misaligned window)."""
    N = ctrl.config.horizon
    dx = np.asarray(dx, dtype=float)
    return ctrl.compute(
        dx,
        nom.u[k : k + N],
        x=nom.x[k] + dx,
        u_prev=nom.u[max(k - 1, 0)],
        x_nominal=nom.x[k + 1 - shift : k + 1 + N - shift],
    )


class Started(Exception):
    """Raised by `recording_run` in place of the bench's run."""


def recording_run(ran: dict):
    """A stand-in for `robotmpc.bench.latency.run`: it puts the controllers it
    is given in ``ran["controllers"]`` and raises `Started`."""

    def run(ctrls, *a, **k):
        ran["controllers"] = ctrls
        raise Started

    return run
