"""Predictive controllers of the paper: LQ, LM and LMT."""

from .base import Controller
from .config import ControllerConfig, InfeasibilityPolicy, OSQPSettings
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
]
