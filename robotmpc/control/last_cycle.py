"""What a controller keeps of its last successful cycle: its gains and its plan.

`Controller` (`robotmpc.control.base`) inherits `gains` and `prediction`
from `LastCycle`. A cycle that succeeds keeps its model ``(A, B)``, its
gains and its split ``[w; z]`` of ``dx`` (the Python pipeline: references
to the arrays it made, copies of the caller's; the C backend: the context's
copy, ``<prefix>_gains`` and ``<prefix>_plan`` in the generated header);
nothing is rolled out until asked for, so a loop that never asks pays a few
copies per cycle and nothing else. A refused or failed call keeps nothing,
so both accessors still answer for the last good cycle.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from .deadline import kept_gain_result
from .result import Gains, Prediction

NO_CYCLE = "has no successful cycle since it was made or reset: call compute first"


def two_mode_prediction(A, B, K_lq, K_ml, w, z, steps: int) -> Prediction:
    """The two-mode rollout of a split over ``steps`` periods (`Prediction`;
    ``K_ml`` None: ``z`` must be 0 and is not propagated)."""
    nx, nu = B.shape
    du, dx = np.empty((steps, nu)), np.empty((steps + 1, nx))
    Phi = A - B @ K_lq
    Phi_ml = None if K_ml is None else A - B @ K_ml
    wi, zi = w, z
    for i in range(steps):
        dx[i] = wi + zi
        du[i] = -K_lq @ wi if K_ml is None else -K_lq @ wi - K_ml @ zi
        wi = Phi @ wi
        zi = zi if Phi_ml is None else Phi_ml @ zi
    dx[steps] = wi + zi
    return Prediction(du, dx, np.array(w, dtype=float), np.array(z, dtype=float))


class CycleLibrary(NamedTuple):
    """The generated C cycle a controller calls (`LastCycle.c_library`):
    what a C program of one's own includes and links to run the same cycle.

    Parameters
    ----------
    prefix : str
        Every symbol's prefix, ``cycle_<hash>`` (``<prefix>_create``,
        ``<prefix>_cycle``, ...).
    library : Path
        The shared object, ``lib<prefix>.so``.
    header : Path
        Its header, ``<prefix>_cycle.h``, in the same directory.
    """

    prefix: str
    library: Path
    header: Path


class LastCycle:
    """The accessors of what the last successful cycle kept (see the module
    docstring), and that cycle's gain used again when the deadline leaves no
    time for one; mixed into `robotmpc.control.base.Controller`."""

    def _kept_gain(self, dx, A, B, model, model_ns: int):
        """No time for this cycle's gain (`robotmpc.control.deadline`): the
        last good cycle's K_LQ on ``dx``, its plan (and LMT's tail) continued
        on this model (``A``, ``B``; copied when the caller's ``model``); the
        warm start unchanged."""
        K = None if self._kept is None else self._kept[2]
        res = kept_gain_result(K, dx, self.nu, model_ns)
        if K is not None:
            self._after(A, B, K, dx)
            if model is not None:
                A, B = A.copy(), B.copy()
            self._kept = (A, B, K, None, dx.copy(), None, None)
        return res

    def gains(self) -> Gains:
        """The feedback gains of the last successful cycle.

        Read from what that cycle kept (the C context's copy on
        ``backend="c"``): nothing is solved here, and a cycle pays nothing
        for it but a copy of its model, gains and split. A refused or failed
        call changes nothing: this still returns the last good cycle's.

        Returns
        -------
        Gains
            ``K_lq`` (nu, nx) and ``K_ml`` (nu, nx) or None when that cycle
            did not solve the mean-level gain (LQ and the MPC peer never do;
            LM and LMT only when the LQ plan broke a horizon constraint).

        Raises
        ------
        RuntimeError
            Before the first successful cycle and after `reset`.
        """
        if self._cycle is not None:
            got = self._cycle.gains()
        else:
            kept = self._kept
            got = None if kept is None else (kept[2].copy(), None if kept[3] is None else kept[3].copy())
        if got is None:
            raise RuntimeError(f"{type(self).__name__}.gains(): the controller {NO_CYCLE}")
        return Gains(*got)

    def c_library(self) -> CycleLibrary | None:
        """The generated C cycle this controller calls, as loaded (and
        checked against its manifest) for its arm and layout.

        Returns
        -------
        CycleLibrary or None
            The prefix, the shared object and the header; None on the Python
            pipeline (``backend="python"``, or a layout with no build).
        """
        if self._cycle is None:
            return None
        library = Path(self._cycle.library)
        return CycleLibrary(self._cycle.prefix, library, library.with_name(f"{self._cycle.prefix}_cycle.h"))

    def prediction(self) -> Prediction:
        """The plan of the last successful cycle over the horizon, under its
        chosen split (alpha, beta), in deviations from the nominal trajectory.

        Rolled out when asked (on ``backend="c"`` by the C context,
        ``<prefix>_plan``), from the model, gains and split that cycle kept:
        calling it costs the rollout, not calling it costs nothing. A
        refused or failed call changes nothing.

        Returns
        -------
        Prediction
            ``du`` (N, nu) [N m], ``dx`` (N + 1, nx), the split ``w``, ``z``
            (nx,); N = ``config.horizon``. ``du[0]`` equals that cycle's
            ``result.du`` to rounding.

        Raises
        ------
        RuntimeError
            Before the first successful cycle and after `reset`; for the MPC
            peer also when its last cycle's QP was not solved (its command
            was the LQ recovery, no plan).
        """
        N = self.config.horizon
        if self._cycle is not None:
            got = self._cycle.prediction(N)
        elif self._kept is None:
            got = None
        else:
            A, B, K_lq, K_ml, w, z, qp = self._kept
            if qp is not None:
                got = Prediction(qp[0].copy(), qp[1].copy())
            elif w is not None:
                got = two_mode_prediction(A, B, K_lq, K_ml, w, np.zeros(self.nx) if z is None else z, N)
            else:
                got = None
        if got is None:
            self.gains()  # raises when there is no cycle at all
            raise RuntimeError(
                f"{type(self).__name__}.prediction(): the last cycle's QP was not solved (its command is the LQ "
                "gain's, clipped): it has no plan"
            )
        return got
