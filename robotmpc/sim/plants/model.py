"""The ``model`` engine: the arm's own equations as the plant.

The generated RK4 map ``Arm.plant_step`` (``plant_substeps`` substeps, twice
as fine as the controller's model). A payload or scaled link masses make a
different rigid body: its parameters need their own compiled arm. For the
paper arm (`ArmParams`) the payload is lumped into link 2 (`lumped_payload`)
and the arm built with ``robotmpc.native.model_codegen.build_arm(params, directory)``;
for a `Robot` the payload is lumped into the tip link's body
(`lumped_tip_payload`, a new `Robot`) and that robot is built on first use
like any other (`Arm`; a Panda takes ~15 s once). A `Robot`'s plant takes no
mass scales (`plant_robot`).

Joint friction (``viscous``, ``coulomb``, or ``friction = "urdf"``) is not in
the generated map: with any, the period is RK4 in Python over the compiled
dynamics plus the friction (`robotmpc.sim.plants.friction.FrictionRK4`:
``-B dq`` in every stage, Coulomb friction as a rate constraint), with the
substeps viscous damping needs to stay stable (`stable_substeps`: 75 for the
xArm7's own damping), the same as the MuJoCo plant's.
"""

from __future__ import annotations

import numpy as np

from ...model.params import ArmParams
from ...model.payload import lumped_payload, lumped_tip_payload
from ...model.robot import Robot
from ...native.arm import Arm
from ...native.manifest import GeneratedCodeError
from .base import Plant, PlantSpec
from .body import plant_params, plant_robot
from .friction import FrictionRK4, friction_time_constant, plant_body, plant_friction, stable_substeps


class ModelPlant(Plant):
    """The plant integrated by the generated RK4 (see module docstring).

    Parameters
    ----------
    spec : PlantSpec
        ``engine = "model"``: payload, mass scales (paper arm), joint
        friction, noise and delay.
    params : ArmParams or Robot
        The controller's (nominal) arm.
    arm : Arm, optional
        The compiled nominal arm, reused when the plant has its masses.
    directory : path, optional
        Generated-code directory for a mismatched plant's arm.

    Attributes
    ----------
    substeps : int
        RK4 steps per period: ``plant_substeps``, or more with viscous
        friction (`stable_substeps`).

    Raises
    ------
    ValueError
        For a `Robot`: mass scales, or per-joint fields that do not fit its
        joints; ``friction = "urdf"`` for `ArmParams`.
    """

    def __init__(self, spec: PlantSpec, params, arm: Arm | None = None, directory=None):
        if isinstance(params, Robot):
            spec.per_joint(params.nq, f"robot {params.name!r}")  # before any build
        friction = plant_friction(spec, params)
        self.params = self.params_for(spec, params)
        if arm is not None and arm.params == self.params:
            self.arm = arm
        else:
            try:
                self.arm = Arm(self.params, directory=directory)
            except GeneratedCodeError as exc:
                what = self.params.name if isinstance(self.params, Robot) else self.params
                raise GeneratedCodeError(
                    f"the model plant with this [plant] section is another rigid body ({what}); it needs "
                    f"its own compiled arm: robotmpc.native.model_codegen.build_arm(robotmpc.sim.plants.ModelPlant.params_for(spec, "
                    f'params), directory) -- or set engine = "mujoco", which needs no build. ({exc})'
                ) from None
        if isinstance(self.params, Robot):
            super().__init__(spec, self.arm.dt, n=self.params.nq, what=f"robot {self.params.name!r}", friction=friction)
        else:
            super().__init__(spec, self.arm.dt, friction=friction)
        self.substeps = self.params.plant_substeps
        self._friction = None
        if self.viscous.any() or self.coulomb.any():
            self.substeps = stable_substeps(plant_body(spec, params), self.viscous, self.substeps, self.arm.dt)
            self._friction = FrictionRK4(self.arm, self.viscous, self.coulomb, self.substeps)

    @staticmethod
    def params_for(spec: PlantSpec, params) -> ArmParams | Robot:
        """The rigid-body parameters of the plant ``spec`` makes of ``params``.

        Parameters
        ----------
        spec : PlantSpec
        params : ArmParams or Robot

        Returns
        -------
        ArmParams or Robot
            ``params`` itself for a nominal plant; else a new one, the
            payload lumped into link 2 (paper arm) or the tip body (`Robot`).
        """
        if isinstance(params, Robot):
            return lumped_tip_payload(plant_robot(spec, params), spec.payload_kg, spec.payload_offset)
        return lumped_payload(plant_params(spec, params), spec.payload_kg, spec.payload_offset)

    def _advance(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self._friction is None:
            return self.arm.plant_step(x, u)
        return self._friction.step(x, u)

    def to_dict(self) -> dict:
        p = self.params
        out = {
            "engine": "model",
            "spec": self.spec.to_dict(),
            "arm": p.to_dict(),
            "integrator": f"RK4, {self.substeps} substeps per period",
        }
        if self._friction is not None:  # frictionless records stay as they were
            out["friction"] = {
                "source": self.spec.friction,
                "viscous": self.viscous.tolist(),
                "coulomb": self.coulomb.tolist(),
                "model": "-B dq in every RK4 stage; Coulomb as a hard rate constraint (robotmpc.sim.plants.friction)",
                "time_constant": friction_time_constant(self._friction.h),
            }
        return out
