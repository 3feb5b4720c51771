"""Plants the closed loop steps: what the controller's model is *not*.

`PlantSpec` (a scenario's ``[plant]`` section) says how the real arm differs
from the controller's model; `make_plant` builds the engine that simulates
it, for the paper arm (`ArmParams`) or any serial arm (`Robot`). Engines:

``model``
    The arm's own equations, integrated by the generated RK4 with
    ``plant_substeps`` (`ModelPlant`; the default: the paper's runs).
``mujoco``
    MuJoCo (optional: ``pip install robotmpc[mujoco]``): for the paper arm
    from an MJCF written from its parameters (`robotmpc.sim.plants.mujoco`),
    for a `Robot` from its own URDF compiled by MuJoCo
    (`robotmpc.sim.plants.mujoco_urdf.MujocoURDFPlant`).

The core never imports MuJoCo; the engine is loaded only when asked for.
"""

from ...model.params import ArmParams
from ...model.payload import lumped_payload, lumped_tip_payload
from ...model.robot import Robot
from .base import ENGINES, Plant, PlantSpec
from .body import plant_params, plant_robot
from .model import ModelPlant


def make_plant(spec: PlantSpec, params, arm=None, directory=None, urdf=None) -> Plant:
    """The plant ``spec`` describes, for the nominal arm ``params``.

    Parameters
    ----------
    spec : PlantSpec
    params : ArmParams or Robot
        The controller's (nominal) arm; the plant is this arm changed as
        ``spec`` says.
    arm : Arm, optional
        The compiled nominal arm, reused by the ``model`` engine when the
        plant has the nominal masses.
    directory : path, optional
        Generated-code directory for the ``model`` engine's arm.
    urdf : path, optional
        For a `Robot` and ``engine = "mujoco"``: the URDF it was read from
        (a `Robot` does not record its path; the file's SHA-256 must equal
        ``Robot.source_sha256``); required there, e.g.
        ``robotmpc.robots.path("panda")`` for a bundled robot. Not taken for
        the paper arm's `ArmParams`.

    Returns
    -------
    Plant
        `ModelPlant`, `robotmpc.sim.plants.mujoco.MujocoPlant` (`ArmParams`)
        or `robotmpc.sim.plants.mujoco_urdf.MujocoURDFPlant` (`Robot`).

    Raises
    ------
    ValueError
        ``spec`` does not fit the arm (per-joint lengths, mass scales for a
        `Robot`), ``urdf`` given for `ArmParams` or missing for a `Robot`'s
        MuJoCo plant.
    """
    if isinstance(params, ArmParams) and urdf is not None:
        raise ValueError("make_plant: urdf is for a Robot's MuJoCo plant; the paper arm's ArmParams take none")
    if spec.engine == "model":
        return ModelPlant(spec, params, arm=arm, directory=directory)
    if isinstance(params, Robot):
        from .mujoco_urdf import MujocoURDFPlant  # optional dependency, imported on demand

        if urdf is None:
            raise ValueError(
                f'make_plant: engine = "mujoco" compiles robot {params.name!r}\'s URDF, and a Robot does not '
                "record its path: pass urdf=<the file it was read from> (a bundled robot's: robotmpc.robots.path(name))"
            )
        return MujocoURDFPlant(spec, params, urdf)
    from .mujoco import MujocoPlant  # optional dependency, imported on demand

    return MujocoPlant(spec, params)


__all__ = [
    "ENGINES",
    "ModelPlant",
    "Plant",
    "PlantSpec",
    "lumped_payload",
    "lumped_tip_payload",
    "make_plant",
    "plant_params",
    "plant_robot",
]
