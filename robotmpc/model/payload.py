"""A payload rigidly on the last link, lumped into that link's body: the rigid-body
model of an arm that carries a mass.

`lumped_payload` edits the paper arm's `ArmParams`, `lumped_tip_payload` a
`Robot`'s tip body; both are exact for a rigid point mass. The plants
(`robotmpc.sim.plants`) apply them when their spec carries a payload the
controller's model does not know of.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .params import ArmParams
from .robot import Body, Robot, inertia_matrix, inertia_six, merge_bodies


def lumped_payload(params: ArmParams, payload_kg: float, offset: float = 0.0) -> ArmParams:
    """``params`` with a point mass rigidly on link 2 lumped into that link.

    The mass sits at ``l2 + offset`` from joint 2 on the link's line. Exact
    for a rigid point mass: ``m2' = m2 + mp``,
    ``lc2' = (m2 lc2 + mp r) / m2'`` and, about the new centre of mass,
    ``I2' = I2 + m2 (lc2 - lc2')^2 + mp (r - lc2')^2``.
    """
    if payload_kg == 0.0:
        return params
    r = params.l2 + offset
    if r < 0:
        raise ValueError(f"the payload sits at {r:g} m from joint 2: behind the joint")
    m2 = params.m2 + payload_kg
    lc2 = (params.m2 * params.lc2 + payload_kg * r) / m2
    I2 = params.I2 + params.m2 * (params.lc2 - lc2) ** 2 + payload_kg * (r - lc2) ** 2
    # A payload beyond the tip moves the centre of mass past l2: the
    # equations only need lc2 <= the link's reach, so lengthen nothing and
    # record the true lc2 (ArmParams accepts lc2 <= l2 only).
    if lc2 > params.l2:
        raise ValueError(
            f"the lumped centre of mass ({lc2:g} m) lies beyond the tip: payload_offset too large for the model engine"
        )
    return dataclasses.replace(params, m2=m2, lc2=lc2, I2=I2)


def lumped_tip_payload(robot: Robot, payload_kg: float, offset: float = 0.0) -> Robot:
    """``robot`` with a point mass rigidly on its tip link lumped into that link's body.

    The mass sits at ``(0, 0, offset)`` in the tip link's frame (the last
    chain joint's frame, in which its `Body` is given), and is merged with
    the body by the parallel-axis theorem (`robotmpc.model.robot.merge_bodies`):
    exact for a rigid point mass.

    Parameters
    ----------
    robot : Robot
    payload_kg : float
        [kg], >= 0; 0 returns ``robot`` itself.
    offset : float
        Along the tip frame's z axis [m].

    Returns
    -------
    Robot
        A new robot (its digest, so its build, differs from ``robot``'s).
    """
    if payload_kg == 0.0:
        return robot
    last = robot.joints[-1]
    body = last.body
    mass, com, inertia = merge_bodies(
        [
            (body.mass, np.asarray(body.com, dtype=float), inertia_matrix(body.inertia)),
            (float(payload_kg), np.array([0.0, 0.0, float(offset)]), np.zeros((3, 3))),
        ]
    )
    merged = Body(mass=float(mass), com=tuple(float(v) for v in com), inertia=inertia_six(inertia))
    return dataclasses.replace(robot, joints=robot.joints[:-1] + (dataclasses.replace(last, body=merged),))
