"""robotmpc: fast constrained predictive control for robot arms on generated C."""

from .arm import Arm
from .manifest import GeneratedCodeError
from .params import ArmParams

__all__ = ["Arm", "ArmParams", "GeneratedCodeError"]
__version__ = "0.1.0"
