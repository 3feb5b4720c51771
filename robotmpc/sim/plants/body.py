"""The plant's rigid body from its spec: the controller's model with the spec's
mismatch applied (the paper arm's link mass scales; a `Robot` takes none).

The payload, which both kinds of arm take, is lumped by `robotmpc.model.payload`.
"""

from __future__ import annotations

import dataclasses

from ...model.params import ArmParams
from ...model.robot import Robot
from .spec import PlantSpec


def plant_params(spec: PlantSpec, params: ArmParams) -> ArmParams:
    """The plant's rigid-body parameters without the payload: the nominal
    arm with its links' masses and inertias scaled."""
    if spec.m1_scale == 1.0 and spec.m2_scale == 1.0:
        return params
    return dataclasses.replace(
        params,
        m1=params.m1 * spec.m1_scale,
        I1=params.I1 * spec.m1_scale,
        m2=params.m2 * spec.m2_scale,
        I2=params.I2 * spec.m2_scale,
    )


def _robot_label(robot: Robot) -> str:
    return f"robot {robot.name!r}"


def plant_robot(spec: PlantSpec, robot: Robot) -> Robot:
    """The plant's `Robot` without the payload: ``robot`` itself.

    The paper arm's mass scales (``m1_scale``, ``m2_scale``) name its two
    links; for a `Robot` they are refused rather than guessed at.

    Raises
    ------
    ValueError
        If ``spec`` scales a link's mass.
    """
    if spec.m1_scale != 1.0 or spec.m2_scale != 1.0:
        raise ValueError(
            f"plant.m1_scale and plant.m2_scale scale the paper arm's two links; {_robot_label(robot)} "
            "takes none (leave them at 1: a different body is a different URDF)"
        )
    return robot
