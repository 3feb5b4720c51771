"""The controllers: LQ, LM and LMT of the paper, the MPC peer, their two backends.

Holds the shared cycle (`base.Controller`: inputs, model, LQ gain, reset,
warm-up), what a model argument may be (`inputs`: a pair or a discrete
python-control StateSpace), what the last cycle kept (`last_cycle`: its
gains and predicted plan), the interpolating controllers
(`interpolation`), the full-MPC peer (`mpc`), the naive LMT and do-mpc
peers of the benchmark, offset-free tracking (`offset_free`), the results
(`result`), the linear algebra's compiled functions (`linalg`), the
choice of backend and the fall-back to Python (`backend`), the C backend
(`cycle_c`, and `cycle_result`, its reading of the C's answer) and the
embedded QPs (`qp_embedded`). Re-exports the names a user calls.

May import: `robotmpc.native`, `robotmpc.problem`, `robotmpc.model`,
`robotmpc.runtime`.
"""

from ..problem.config import ControllerConfig
from ..problem.settings import InfeasibilityPolicy, OSQPSettings, RolloutScope
from .base import Controller
from .interpolation import CONTROLLERS, LM, LMT, LQ
from .last_cycle import CycleLibrary
from .linalg import CycleLinearAlgebra
from .offset_free import OffsetFree
from .result import PHASES, ControlResult, ControlStatus, Gains, PhaseTimes, Prediction

__all__ = [
    "CycleLibrary",
    "CONTROLLERS",
    "LM",
    "LMT",
    "LQ",
    "Controller",
    "ControllerConfig",
    "ControlResult",
    "ControlStatus",
    "CycleLinearAlgebra",
    "Gains",
    "InfeasibilityPolicy",
    "OSQPSettings",
    "OffsetFree",
    "PHASES",
    "PhaseTimes",
    "Prediction",
    "RolloutScope",
]
