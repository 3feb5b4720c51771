"""The ``model`` engine: the arm's own equations as the plant.

The generated RK4 map ``Arm.plant_step`` (``plant_substeps`` substeps, twice
as fine as the controller's model). A payload or scaled link masses make a
different rigid body: its parameters (the payload lumped into link 2, see
`lumped_payload`) need their own compiled arm, built with
``robotmpc.build.codegen.build_arm(params, directory)``.
"""

from __future__ import annotations

import numpy as np

from ...build.arm import Arm
from ...build.manifest import GeneratedCodeError
from ...model.params import ArmParams
from .base import Plant, PlantSpec, lumped_payload, plant_params


class ModelPlant(Plant):
    """The plant integrated by the generated RK4 (see module docstring).

    Parameters
    ----------
    spec : PlantSpec
        ``engine = "model"``; friction is refused by `PlantSpec`.
    params : ArmParams
        The controller's (nominal) arm.
    arm : Arm, optional
        The compiled nominal arm, reused when the plant has its masses.
    directory : path, optional
        Generated-code directory for a mismatched plant's arm.
    """

    def __init__(self, spec: PlantSpec, params, arm: Arm | None = None, directory=None):
        self.params = self.params_for(spec, params)
        if arm is not None and arm.params == self.params:
            self.arm = arm
        else:
            try:
                self.arm = Arm(self.params, directory=directory)
            except GeneratedCodeError as exc:
                raise GeneratedCodeError(
                    f"the model plant with this [plant] section is another rigid body ({self.params}); it needs "
                    f"its own compiled arm: robotmpc.build.codegen.build_arm(robotmpc.sim.plants.ModelPlant.params_for(spec, "
                    f'params), directory) -- or set engine = "mujoco", which needs no build. ({exc})'
                ) from None
        super().__init__(spec, self.arm.dt)

    @staticmethod
    def params_for(spec: PlantSpec, params) -> ArmParams:
        """The rigid-body parameters of the plant ``spec`` makes of ``params``."""
        return lumped_payload(plant_params(spec, params), spec.payload_kg, spec.payload_offset)

    def _advance(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.arm.plant_step(x, u)

    def to_dict(self) -> dict:
        return {
            "engine": "model",
            "spec": self.spec.to_dict(),
            "arm": self.params.to_dict(),
            "integrator": f"RK4, {self.params.plant_substeps} substeps per period",
        }
