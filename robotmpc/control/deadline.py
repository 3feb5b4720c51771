"""Every phase paid from the deadline's clock (``ControllerConfig.deadline_clock``).

With ``deadline_clock``, the cycle pays for each phase before it starts: a
phase that would end past ``deadline_us``, at the cost it took when it last
ran, is not started, and the cycle hands back the fallback for where it
stands, with the phase named (``ControlResult.deadline_phase``):

============================  ==================================================
not paid for                  command (status DEADLINE_FALLBACK)
============================  ==================================================
``gains``, before K_LQ        the last good cycle's K_LQ on this ``dx``
                              (``gains_path="kept"``); ``du = 0`` before any
``constraints``, before the   the LQ command ``-K_LQ dx`` (the actuator clips
LQ plan's check               it); ``max_violation`` NaN: not checked
``gains`` (K_ML),             the LQ command, with its plan's largest
``cost_matrix``,              violation of the horizon rows
``constraints`` (the rows)
``qp``                        the QP's own deadline (`robotmpc.control.answer`),
                              its iterations capped at what the deadline leaves
                              when it starts
============================  ==================================================

A phase not started has its measured cost halved, so that it is tried again
within a few cycles. The clock is read only where the phases are timed anyway,
so the checks add no reading. The measured costs (``Controller._phase_ns``, in C the
context's ``est_ns``) outlive `Controller.reset`: they measure the machine,
not the run. The C cycle does the same (``csrc/cycle.c``: ``late``,
``kept_gain``, ``lq_fallback``). The MPC peer is not paid from the clock
(nor are its QP solves capped). A new controller has measured nothing, so its
first cycle starts every phase; `Controller.warm_up` measures them.
"""

from __future__ import annotations

import numpy as np

from .result import ControlResult, ControlStatus, PhaseTimes, deadline_note

# The phases the clock pays for, indexing Controller._phase_ns (csrc: RMPC_EST_*).
EST_GAIN, EST_CHECK, EST_ML, EST_COST, EST_ROWS = range(5)


def late(config, t0: int, now: int, costs: list, phase: int) -> bool:
    """Whether phase ``costs[phase]`` (an ``EST_*``), starting at ``now``
    [ns] in a cycle started at ``t0``, would end past ``config.deadline_us``
    at the cost it took when it last ran (False without ``deadline_clock``).
    A phase not started has its cost halved, so that it is tried again within
    a few cycles and measured anew: one slow cycle does not lock it out."""
    if not (config.deadline_clock and now - t0 + costs[phase] > config.deadline_us * 1e3):
        return False
    costs[phase] //= 2
    return True


def kept_gain_result(K_kept, dx, nu: int, model_ns: int) -> ControlResult:
    """No time for this cycle's gain: ``du = -K_kept dx`` with the last good
    cycle's gain (``du = 0`` and ``gains_path="none"`` when there is none)."""
    du = np.zeros(nu) if K_kept is None else -K_kept @ dx
    return ControlResult(
        du,
        0.0,
        0.0,
        ControlStatus.DEADLINE_FALLBACK,
        float("nan"),
        float("nan"),
        deadline_note("gains"),
        0,
        PhaseTimes(model_ns, 0, 0, 0, 0),
        gains_path="none" if K_kept is None else "kept",
        deadline_phase="gains",
    )


def lq_fallback_result(dx, K_lq, P_lq, phase: str, violation: float, times: PhaseTimes) -> ControlResult:
    """No time for ``phase`` once K_LQ is this cycle's: the LQ command."""
    return ControlResult(
        -K_lq @ dx,
        0.0,
        0.0,
        ControlStatus.DEADLINE_FALLBACK,
        float(dx @ P_lq @ dx),
        violation,
        deadline_note(phase),
        0,
        times,
        deadline_phase=phase,
    )


def lq_violation(du_lq, dx_lq, lo, hi, rows_u: int, nx: int, state_bounds: bool) -> float:
    """The LQ plan's largest violation of the horizon rows ``lo <= row <= hi``
    (the input rows ``du_lq[:rows_u]``, then the states ``dx_lq[nx:]``)."""
    v = max(0.0, float((lo[:rows_u] - du_lq[:rows_u]).max()), float((du_lq[:rows_u] - hi[:rows_u]).max()))
    if state_bounds:
        v = max(v, float((lo[rows_u:] - dx_lq[nx:]).max()), float((dx_lq[nx:] - hi[rows_u:]).max()))
    return v
