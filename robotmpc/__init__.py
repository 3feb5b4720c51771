"""robotmpc: fast constrained predictive control for robot arms on generated C.

The stages are subpackages, each importing only the ones below it:

``runtime``      atomic files, console, executors, task store
``model``        describe: the arm's parameters and symbols, a robot from its URDF, the input contract
``problem``      the controllers' configuration, layout and QPs (read by native and control)
``native``       generate -> build -> load the C; the compiled `Arm`
``robots``       the bundled robots (paper, panda, ur5)
``control``      LQ, LM, LMT, the MPC peer, offset-free tracking, the C backend
``sim``          trajectory, disturbances, plants, the closed loop
``experiments``  scenarios, the reproduction, sweeps, maps, studies
``bench``        latency, the pure-C floor, the stress run

with `robotmpc.cli` and `robotmpc.commands` on top. The names a user calls
are re-exported here.
"""

from . import robots
from ._version import __version__
from .control import LM, LMT, LQ, ControllerConfig, ControlResult, ControlStatus, OffsetFree, OSQPSettings
from .control.mpc import MPC
from .experiments.runs import run_scenario
from .experiments.scenarios import load_scenario, paper_scenarios
from .model.contract import InputError
from .model.params import ArmParams
from .model.robot import Robot
from .model.urdf import URDFError
from .native.arm import Arm
from .native.errors import GeneratedCodeError
from .sim.disturbance import Disturbance
from .sim.outcome import RunResult, StabilityCriterion
from .sim.plants import ModelPlant, PlantSpec, make_plant
from .sim.simulation import simulate
from .sim.trajectory import QuinticTrajectory, nominal

__all__ = [
    "LM",
    "LMT",
    "LQ",
    "MPC",
    "Arm",
    "ArmParams",
    "ControlResult",
    "ControlStatus",
    "ControllerConfig",
    "Disturbance",
    "GeneratedCodeError",
    "InputError",
    "ModelPlant",
    "OSQPSettings",
    "OffsetFree",
    "PlantSpec",
    "QuinticTrajectory",
    "Robot",
    "RunResult",
    "StabilityCriterion",
    "URDFError",
    "__version__",
    "load_scenario",
    "make_plant",
    "nominal",
    "paper_scenarios",
    "robots",
    "run_scenario",
    "simulate",
]
