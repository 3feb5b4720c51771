"""How the plants' accuracy and cost tables in their docstrings were measured.

Each function prints its table and returns its rows; none runs on import. One
period T of a plant is compared with a tight adaptive solution of the same
equations (scipy ``solve_ivp``: DOP853 without friction, Radau, a stiff
solver, with viscous damping; rtol = atol = 1e-12) at seeded points, as the
max-norm state error, and timed per period (median of 5 passes; the cost is
noisy on a shared machine).

* `measure_paper`: the paper arm's MJCF plant against substeps
  (`robotmpc.sim.plants.mujoco`);
* `measure_urdf`: a `Robot`'s MuJoCo plant against substeps
  (`robotmpc.sim.plants.mujoco_urdf`);
* `measure_damping`: a `Robot` with its URDF's viscous damping, both engines,
  MuJoCo's RK4 and implicitfast integrators (`robotmpc.sim.plants.friction`).

Command line: ``python -m robotmpc.sim.plants.measure paper``, ``... urdf
panda``, ``... damping <file.urdf> [joint ...]``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .spec import PlantSpec


def _time(step, xs, us) -> float:
    """Median over 5 passes of the wall time of ``step(x, u)`` per call [us]."""
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for x, u in zip(xs, us):
            step(x, u)
        times.append((time.perf_counter() - t0) / len(xs))
    return float(np.median(times) * 1e6)


def _reference(fd, xs, us, dt: float, method: str = "DOP853") -> np.ndarray:
    from scipy.integrate import solve_ivp

    return np.array(
        [
            solve_ivp(lambda t, s, u=u: fd(s, u), (0.0, dt), x, method=method, rtol=1e-12, atol=1e-12).y[:, -1]
            for x, u in zip(xs, us)
        ]
    )


def _errors(step, xs, us, refs) -> np.ndarray:
    return np.array([np.max(np.abs(step(x, u) - r)) for x, u, r in zip(xs, us, refs)])


def measure_paper(counts=(8, 10, 12, 16, 32, 100), n: int = 1000, seed: int = 20260517) -> list[tuple]:
    """The paper arm's MuJoCo plant: (substeps, max error, median error, us per period) per count."""
    from ...model.params import ArmParams
    from ...model.symbolic import build_functions
    from .mujoco import MujocoPlant, mujoco

    params = ArmParams()
    fd = build_functions(params, prefix="ref")["forward_dynamics"]
    rng = np.random.default_rng(seed)
    xs = np.empty((n, 4))
    xs[:, [0, 2]] = rng.uniform(-np.pi, np.pi, size=(n, 2))
    xs[:, [1, 3]] = rng.uniform(-3.0, 3.0, size=(n, 2))
    us = rng.uniform([-90, -15], [90, 15], size=(n, 2))
    refs = _reference(lambda s, u: np.asarray(fd(s, u)).ravel(), xs, us, params.dt)
    print(f"mujoco {mujoco.__version__}; {n} points; one period T = {params.dt} s")
    print("substeps  max error   median error  us/period")
    rows = []
    for k in counts:
        plant = MujocoPlant(PlantSpec(engine="mujoco"), params, substeps=k)
        errs = _errors(plant.step, xs, us, refs)
        rows.append((k, float(errs.max()), float(np.median(errs)), _time(plant.step, xs, us)))
        print(f"{k:8d}  {rows[-1][1]:10.2e}  {rows[-1][2]:12.2e}  {rows[-1][3]:9.1f}")
    return rows


def _robot_points(robot, n: int, seed: int, torque: float = 0.5, rate: float = 3.0, arm=None):
    """Seeded states inside the joint limits (+-pi when unlimited), rates up to min(velocity limit, ``rate``),
    and efforts: up to ``torque`` times the effort limits, about the gravity torque when ``arm`` is given."""
    rng = np.random.default_rng(seed)
    lower, upper = robot.position_limits
    lower = np.where(np.isfinite(lower), lower, -np.pi)
    upper = np.where(np.isfinite(upper), upper, np.pi)
    xs = np.empty((n, robot.nx))
    xs[:, 0::2] = rng.uniform(lower, upper, size=(n, robot.nq))
    xs[:, 1::2] = rng.uniform(-1.0, 1.0, size=(n, robot.nq)) * np.minimum(robot.velocity_limits, rate)
    us = rng.uniform(-torque, torque, size=(n, robot.nq)) * robot.effort_limits
    if arm is not None:
        us += np.array([arm.lagrange(x[0::2], np.zeros(robot.nq))[2] for x in xs])
    return xs, us


def measure_urdf(arm, urdf, counts=(8, 12, 16, 32), n: int = 200, seed: int = 20260521) -> list[tuple]:
    """A `Robot`'s nominal MuJoCo plant: (substeps, max error, median error, us per period) per count.

    Measured as ``measure_urdf(robotmpc.robots.load(name), robotmpc.robots.path(name))``.
    """
    from .mujoco_urdf import MujocoURDFPlant

    robot = arm.robot
    xs, us = _robot_points(robot, n, seed)
    refs = _reference(arm.forward_dynamics, xs, us, robot.dt)
    rows = []
    for k in counts:
        plant = MujocoURDFPlant(PlantSpec(engine="mujoco"), robot, urdf, substeps=k)
        errs = _errors(plant.step, xs, us, refs)
        rows.append((k, float(errs.max()), float(np.median(errs)), _time(plant.step, xs, us)))
        print(f"{robot.name:6s} {k:4d}  {rows[-1][1]:10.2e}  {rows[-1][2]:12.2e}  {rows[-1][3]:9.1f}")
    model = [np.max(np.abs(arm.step(x, u) - r)) for x, u, r in zip(xs, us, refs)]
    plant_map = [np.max(np.abs(arm.plant_step(x, u) - r)) for x, u, r in zip(xs, us, refs)]
    print(
        f"{robot.name:6s} Arm.step ({robot.substeps} substeps) max {max(model):.2e}; "
        f"Arm.plant_step ({robot.plant_substeps}) max {max(plant_map):.2e}"
    )
    return rows


def measure_damping(arm, urdf, n: int = 40, seed: int = 20260601, implicit=(16, 75, 160)) -> list[tuple]:
    """A `Robot` with its URDF's viscous damping (Coulomb friction left out), on both engines.

    Points: `_robot_points` with rates up to 1 rad/s and torques the gravity
    torque plus up to 1 % of the effort limits (the xArm7's frictionless
    wrist leaves the input contract's 50 rad/s within a period at more). Rows ``(plant, substeps, max error, median error, us per
    period)``: the frictionless ``Arm.plant_step`` against a frictionless
    reference (the accuracy the plant had), then the damped plants against a
    damped one: the model engine (`FrictionRK4`), MuJoCo RK4 at the chosen
    substeps and at ``plant_substeps`` (unstable for a stiff arm: error
    ``inf``), MuJoCo ``implicitfast`` at ``implicit`` substeps.

    Measured as ``measure_damping(Arm.from_urdf(path), path)``, e.g. the xArm7
    of example-robot-data (``python -m robotmpc.sim.plants.measure damping
    .../xarm_description/urdf/xarm7.urdf``).
    """
    import dataclasses

    from .model import ModelPlant
    from .mujoco import MujocoError, mujoco
    from .mujoco_urdf import MujocoURDFPlant

    robot = dataclasses.replace(arm.robot)
    viscous = np.array([j.damping for j in robot.joints])
    spec = PlantSpec(dof=robot.nq, viscous=tuple(viscous))
    xs, us = _robot_points(robot, n, seed, torque=0.01, rate=1.0, arm=arm)
    plain = _reference(arm.forward_dynamics, xs, us, robot.dt)
    refs = _reference(lambda s, u: arm.forward_dynamics(s, u - viscous * s[1::2]), xs, us, robot.dt, "Radau")
    model = ModelPlant(spec, robot, arm=arm)
    k = model.substeps
    rows = []

    def row(label, substeps, step, against):
        try:
            errs = _errors(step, xs, us, against)
            rows.append((label, substeps, float(errs.max()), float(np.median(errs)), _time(step, xs, us)))
        except MujocoError:
            rows.append((label, substeps, float("inf"), float("inf"), float("nan")))
        print(f"{label:28s} {substeps:4d}  {rows[-1][2]:10.2e}  {rows[-1][3]:12.2e}  {rows[-1][4]:9.1f}")

    print(f"robot {robot.name!r}: damping {viscous.tolist()} N m s/rad; {n} points; T = {robot.dt} s")
    print("plant                        substeps  max error  median error  us/period")
    row("no damping, Arm.plant_step", robot.plant_substeps, arm.plant_step, plain)
    row("damping, model engine", k, model.step, refs)
    for substeps in sorted({k, robot.plant_substeps}):
        plant = MujocoURDFPlant(dataclasses.replace(spec, engine="mujoco"), robot, urdf, substeps=substeps)
        row("damping, MuJoCo RK4", substeps, plant.step, refs)
    for substeps in implicit:
        plant = MujocoURDFPlant(dataclasses.replace(spec, engine="mujoco"), robot, urdf, substeps=substeps)
        plant.model.opt.integrator = int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
        row("damping, MuJoCo implicitfast", substeps, plant.step, refs)
    return rows


def main(argv=None) -> int:
    """``paper`` | ``urdf <bundled robot>`` | ``damping <file.urdf> [joint ...]``."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["paper"]:
        measure_paper()
    elif argv[:1] == ["urdf"] and len(argv) == 2:
        from ... import robots

        measure_urdf(robots.load(argv[1]), robots.path(argv[1]))
    elif argv[:1] == ["damping"] and len(argv) >= 2:
        from ...native.arm import Arm

        measure_damping(Arm.from_urdf(argv[1], argv[2:] or None), argv[1])
    else:
        print(__doc__.strip().splitlines()[-2:], file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
