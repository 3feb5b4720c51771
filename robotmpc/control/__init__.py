"""The controllers: LQ, LM and LMT of the paper, the MPC peer, their two backends.

Holds the shared cycle (`base.Controller`: inputs, model, LQ gain, reset,
warm-up), the interpolating controllers (`interpolation`), the full-MPC
peer (`mpc`), the naive LMT and do-mpc peers of the benchmark, offset-free
tracking (`offset_free`), the results (`result`), the linear algebra's
compiled functions (`linalg`), the C backend (`cycle_c`) and the embedded
QPs (`qp_embedded`). Re-exports the names a user calls.

May import: `robotmpc.build`, `robotmpc.problem`, `robotmpc.model`,
`robotmpc.runtime`.
"""

from ..problem.config import ControllerConfig, InfeasibilityPolicy, OSQPSettings, RolloutScope
from .base import Controller
from .interpolation import CONTROLLERS, LM, LMT, LQ
from .linalg import CycleLinearAlgebra
from .offset_free import OffsetFree
from .result import PHASES, ControlResult, ControlStatus, PhaseTimes

__all__ = [
    "CONTROLLERS",
    "LM",
    "LMT",
    "LQ",
    "Controller",
    "ControllerConfig",
    "ControlResult",
    "ControlStatus",
    "CycleLinearAlgebra",
    "InfeasibilityPolicy",
    "OSQPSettings",
    "OffsetFree",
    "PHASES",
    "PhaseTimes",
    "RolloutScope",
]
