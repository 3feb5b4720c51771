"""Plants the closed loop steps: what the controller's model is *not*.

`PlantSpec` (a scenario's ``[plant]`` section) says how the real arm differs
from the controller's model; `make_plant` builds the engine that simulates
it. Engines:

``model``
    The arm's own equations, integrated by the generated RK4 with
    ``plant_substeps`` (`ModelPlant`; the default: the paper's runs).
``mujoco``
    MuJoCo, from an MJCF written from the plant's parameters
    (`robotmpc.sim.plants.mujoco`, optional: ``pip install robotmpc[mujoco]``).

The core never imports MuJoCo; the engine is loaded only when asked for.
"""

from .base import ENGINES, Plant, PlantSpec, lumped_payload, plant_params
from .model import ModelPlant


def make_plant(spec: PlantSpec, params, arm=None, directory=None) -> Plant:
    """The plant ``spec`` describes, for the nominal arm ``params``.

    Parameters
    ----------
    spec : PlantSpec
    params : ArmParams
        The controller's (nominal) arm; the plant is this arm changed as
        ``spec`` says.
    arm : Arm, optional
        The compiled nominal arm, reused by the ``model`` engine when the
        plant has the nominal masses.
    directory : path, optional
        Generated-code directory for the ``model`` engine's arm.
    """
    if spec.engine == "model":
        return ModelPlant(spec, params, arm=arm, directory=directory)
    from .mujoco import MujocoPlant  # optional dependency, imported on demand

    return MujocoPlant(spec, params)


__all__ = ["ENGINES", "ModelPlant", "Plant", "PlantSpec", "lumped_payload", "make_plant", "plant_params"]
