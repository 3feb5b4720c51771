"""The ``mujoco`` engine: the plant simulated by MuJoCo (optional dependency).

`mjcf` writes an MJCF model from the plant's parameters and `MujocoPlant`
steps it. MuJoCo is imported by this module only (``pip install
robotmpc[mujoco]``); the rest of robotmpc never needs it.

The model
---------
Two bodies in a chain, each a hinge about z (counter-clockwise positive, no
limits), each link along its body's +x so that ``qpos = [q1, q2]`` are the
project's angles (q1 from the horizontal, q2 relative to link 1); gravity
``(0, -g, 0)``. Link i's inertial sits at ``lc_i`` along +x with mass ``m_i``
and the inertia of a rod: ``I_i`` about the two axes normal to the link and a
negligible value along it (MuJoCo requires all three principal values and
``Ixx + Iyy >= Izz``; only the z one acts in the plane). The masses and
inertias are `plant_params` (the scaled links); a payload is its own body,
fixed on link 2 at ``l2 + payload_offset`` with the payload's mass and a
negligible (valid) inertia; unlike the ``model`` engine's lumped link it
may sit beyond the tip so far that the combined centre of mass lies past
l2. Torques act through ``<motor>`` actuators with
gear 1 and no control range: the closed loop clips and counts, the plant
applies what it is given. Viscous friction is the joints' ``damping``
(torque ``-b dq``, in MuJoCo's passive force, explicit under RK4: with it the
plant takes the substeps that keep RK4 stable, `stable_substeps` of
`robotmpc.sim.plants.friction`), Coulomb friction their ``frictionloss``. No contacts (``<flag contact="disable"/>``
and the visual geoms have contype = conaffinity = 0).

MuJoCo's frictionloss is a *soft* constraint, not ideal Coulomb friction
-------------------------------------------------------------------------
MuJoCo solves it in every RK4 stage (Newton solver, tolerance 1e-8) as a
constraint on each joint's rate with reference acceleration ``-b dq``,
``b = 2 / (d_max * timeconst)``, made soft by an impedance d (a regulariser
``R = (1 - d) / d`` times the joint's inverse inertia at qpos = 0) and
bounded by c. For one joint alone the torque is about
``f = -clip(d (a_free + b dq) / A, -c, c)`` (``a_free``: its acceleration
without friction, A its inverse inertia); with two, A is the 2x2 ``M^-1``.
So the torque opposes ``dq + a_free / b``, the rate the joint would have
``1 / b`` later without friction, not the rate it has now; and it cannot
stick exactly.

With MuJoCo's defaults (``solreffriction`` 0.02 s, ``solimpfriction`` d =
0.9-0.95: ``1 / b`` = 9.5 ms) that is a leaky stiction: at rest under a net
torque imbalance below c the joint moved 20 % (median; up to 35 %) of what
it moves without friction in one period (300 seeded random configurations
of the paper arm, c = (2, 1) N m, imbalance 0.5 c), and the torque reversed
up to ~10 ms before a joint stopped. This module therefore sets
`FRICTION_SOLREF` = (2 ms, 1) and `FRICTION_SOLIMP` d = 0.99
(``1 / b`` = 1 ms), measured on the same points:

* at rest, imbalance 0.5 c or 0.9 c: the joint moves 0.6 % (median; up to
  1.1 %) of its frictionless motion over one period (its rate 0.6 % at most),
  ~1e-6 rad/s absolute: nearly at rest (the tests allow 2 %);
* above the breakaway, or moving, while a joint is not within ~1 ms of
  reversing: the torque is exactly ``-c sign(dq)`` (saturated), i.e. ideal
  Coulomb friction: accelerations to 1e-14 and one period to 5e-10 of an
  adaptive solution with ``u - c sign(dq)``; at random points with the
  paper's torques and |dq| up to 3 rad/s, 5 of 174 periods in which no
  joint reverses differ (by up to 2e-2) because a joint came that close to
  reversing;
* the friction torque is a continuous function of the state (a clip), so
  RK4 keeps working but is only low order across the kinks; MuJoCo keeps
  the time constant >= 2 timesteps (at fewer than 10 substeps it raises
  2 ms to 2 T / substeps).

Accuracy and cost of the default substeps (chosen: 16)
------------------------------------------------------
One period (T = 10 ms) of MuJoCo's RK4 with ``substeps`` steps of T/substeps,
against a tight adaptive solution (scipy ``solve_ivp`` DOP853, rtol = atol =
1e-12, on the in-process CasADi forward dynamics) at 1000 seeded random
points (any angles, rates up to 3 rad/s, |u1| <= 90, |u2| <= 15 N m): max
and median over the points of the max-norm state error; and the wall time of
one `MujocoPlant.step` (median of 5 x 1000 calls; MuJoCo 4.0.1, CPython
3.11, this machine's two cores shared with a background mutation run: the
range of three measurements):

========  =========  ============  ===============
substeps  max error  median error  cost per period
========  =========  ============  ===============
8         1.1e-07    9.8e-11         66 -   87 us
10        4.4e-08    4.0e-11        100 -  113 us
12        2.1e-08    1.9e-11         98 -  128 us
16        6.7e-09    6.1e-12        130 -  171 us
32        4.2e-10    3.9e-13        243 -  338 us
100       8.0e-12    9.1e-15        758 - 1049 us
========  =========  ============  ===============

Measured with ``python -m robotmpc.sim.plants.measure paper`` (`robotmpc.sim.plants.measure`). The error
falls as substeps^-4 (classical RK4) down to the reference's own ~1e-12; the
cost is 5 - 10 us per RK4 step (four ``mj_forward`` passes; disabling unused
pipeline stages changed nothing measurable), against 3 - 10 us for a whole
period of the ``model`` engine. The controller dominates a closed-loop run
(0.06 - 0.11 s for the 600 periods of lmt-late with the model plant), and
``python benchmarks/plants.py`` measured the whole run with the MuJoCo plant
at 1.9 - 2.4x (median of paired ratios 2.1 - 2.2) the model plant's at 16
substeps, 1.8 at 10, 2.0 at 12, 2.7 - 3.4 at 32, 7.8 at 100.

16 is chosen, although it sits ~10 % above a 2x run-time target that 12 would
meet: it is the ``model`` engine's own scheme and step (RK4, plant_substeps =
16), so the nominal MuJoCo plant equals the model plant to rounding (1e-15
per period) and reproduces its closed loop (lmt-late J to 1e-14 relative),
and a difference between the engines in a scenario comes from the mismatch
it describes (friction, the payload as a body), not from the integrator. Its
error is 16x below that of the controller's own model (RK4, 8 substeps:
1.1e-7; a plant at 8 would *be* the prediction model), where 12 keeps 5x and
10 only 2.5x. 32 buys another 16x of accuracy nobody needs at 1.7x the
MuJoCo cost. `MujocoPlant(..., substeps=12)` is the cheaper choice when run
time matters more than that identity.
"""

from __future__ import annotations

import logging

import numpy as np

from .base import Plant, PlantSpec
from .body import plant_params
from .friction import FRICTION_IMPEDANCE, FRICTION_TIME, plant_body, plant_friction, stable_substeps

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - exercised only without mujoco
    raise ImportError(
        "the mujoco plant engine needs MuJoCo: pip install robotmpc[mujoco] "
        f"(or pip install 'mujoco>=3.2'); import failed: {exc}"
    ) from exc

DEFAULT_SUBSTEPS = 16
INTEGRATOR = "RK4"
# The inertia a rod has along itself and a point payload has about any axis
# [kg m^2]: negligible against the links' I (~0.07 kg m^2) yet positive, so the
# compiler accepts the body.
_TINY_INERTIA = 1e-12
# The frictionloss constraint's softness (see module docstring): a time
# constant of 2 ms (>= 2 timesteps from 10 substeps up; below, MuJoCo raises it
# to 2 timesteps) and impedance 0.99, for MuJoCo's default 0.02 s and 0.9-0.95.
# The model engine's Coulomb friction uses the same time constant (friction.py).
FRICTION_SOLREF = (FRICTION_TIME, 1.0)
FRICTION_SOLIMP = (FRICTION_IMPEDANCE, FRICTION_IMPEDANCE, 0.001, 0.5, 2.0)
# MuJoCo's warnings that mean the simulation blew up: it then resets the state
# (qpos = 0, qvel = 0) and goes on, so a step past one returns a state that is
# not the plant's: `MujocoPlant` raises instead.
_UNSTABLE = tuple(int(getattr(mujoco.mjtWarning, f"mjWARN_BAD{what}")) for what in ("QPOS", "QVEL", "QACC", "CTRL"))
_log = logging.getLogger("robotmpc")


class MujocoError(ValueError):
    """What MuJoCo refused (a model it cannot compile) or reported (an
    unstable simulation), in one line. A `ValueError`: the closed loop stops
    the run (verdict ``diverged``) with it as the reason."""


def _one_line(text: str) -> str:
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


def _log_warning(message: str) -> None:
    """MuJoCo's warning handler while robotmpc's is installed: one line on the ``robotmpc`` logger."""
    _log.warning("MuJoCo: %s", " ".join(str(message).split()))


def route_messages() -> None:
    """Send MuJoCo's warnings to the ``robotmpc`` logger, unless the
    program has its own handler (`mujoco.set_mju_user_warning`).

    Without a handler MuJoCo prints each warning (two lines on stdout) and
    appends it to ``MUJOCO_LOG.TXT`` in the current directory; a library
    must leave neither. MuJoCo's errors need nothing: the Python bindings
    raise them (`mujoco.FatalError`, `ValueError` from the compiler), and
    `MujocoPlant` turns them into one-line `MujocoError`.
    """
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_log_warning)


route_messages()


def _f(v: float) -> str:
    return repr(float(v))


def _v(values) -> str:
    return " ".join(_f(v) for v in values)


def mjcf(spec: PlantSpec, params, timestep: float) -> str:
    """The MJCF (XML) model of the plant ``spec`` for the nominal arm ``params``.

    Parameters
    ----------
    spec : PlantSpec
    params : ArmParams
        The controller's (nominal) arm; the links are `plant_params` of it.
    timestep : float
        MuJoCo's integration step [s].

    Raises
    ------
    ValueError
        If the payload would sit behind joint 2 (``plant.payload_offset``).
    """
    p = plant_params(spec, params)
    r = p.l2 + spec.payload_offset
    if spec.payload_kg > 0.0 and r < 0.0:
        raise ValueError(
            f"plant.payload_offset = {spec.payload_offset:g} m puts the payload {r:g} m from joint 2, "
            f"behind the joint (it must be >= -l2 = {-p.l2:g} m)"
        )
    if not (timestep > 0.0 and np.isfinite(timestep)):
        raise ValueError(f"timestep must be positive and finite, got {timestep!r}")
    b, c = spec.viscous, spec.coulomb

    def link(i, m, l, lc, inertia, pos, inner):
        return (
            f'<body name="link{i}" pos="{_f(pos)} 0 0">\n'
            f'  <joint name="j{i}" type="hinge" axis="0 0 1" limited="false" damping="{_f(b[i - 1])}" '
            f'frictionloss="{_f(c[i - 1])}" solreffriction="{_v(FRICTION_SOLREF)}" '
            f'solimpfriction="{_v(FRICTION_SOLIMP)}"/>\n'
            f'  <inertial pos="{_f(lc)} 0 0" mass="{_f(m)}" '
            f'diaginertia="{_f(_TINY_INERTIA)} {_f(inertia)} {_f(inertia)}"/>\n'
            f'  <geom type="capsule" fromto="0 0 0 {_f(l)} 0 0" size="0.02" contype="0" conaffinity="0"/>\n'
            f"{inner}</body>\n"
        )

    payload = ""
    if spec.payload_kg > 0.0:
        payload = (
            f'<body name="payload" pos="{_f(r)} 0 0">\n'
            f'  <inertial pos="0 0 0" mass="{_f(spec.payload_kg)}" '
            f'diaginertia="{_f(_TINY_INERTIA)} {_f(_TINY_INERTIA)} {_f(_TINY_INERTIA)}"/>\n'
            f'  <geom type="sphere" size="0.03" contype="0" conaffinity="0"/>\n'
            f"</body>\n"
        )
    link2 = link(2, p.m2, p.l2, p.lc2, p.I2, p.l1, payload)
    link1 = link(1, p.m1, p.l1, p.lc1, p.I1, 0.0, link2)
    return (
        '<mujoco model="robotmpc-two-link">\n'
        '<compiler angle="radian" inertiafromgeom="false"/>\n'
        f'<option timestep="{_f(timestep)}" gravity="0 {_f(-p.g)} 0" integrator="{INTEGRATOR}">\n'
        '  <flag contact="disable"/>\n'
        "</option>\n"
        f"<worldbody>\n{link1}</worldbody>\n"
        "<actuator>\n"
        '  <motor name="u1" joint="j1" gear="1" ctrllimited="false"/>\n'
        '  <motor name="u2" joint="j2" gear="1" ctrllimited="false"/>\n'
        "</actuator>\n"
        "</mujoco>\n"
    )


class MujocoEngine(Plant):
    """What every MuJoCo plant shares once its model is compiled (``self.model``,
    ``self.data``, ``self.substeps``, ``self.timestep``, ``self._constrained``):
    loading ``(x, u)`` in robotmpc's interleaved state order, one period of
    ``substeps`` steps, MuJoCo's stability check, the accelerations, and the
    integrator and friction part of the plant's record. `MujocoPlant` (the
    paper arm's MJCF) and `robotmpc.sim.plants.mujoco_urdf.MujocoURDFPlant`
    (a robot's URDF) build the model."""

    def _load(self, x: np.ndarray, u: np.ndarray) -> None:
        n = self.n
        if x.shape != (2 * n,) or u.shape != (n,):
            raise ValueError(f"x must have shape ({2 * n},) and u ({n},), got {x.shape} and {u.shape}")
        d = self.data
        d.time = 0.0
        d.qpos[:] = x[0::2]
        d.qvel[:] = x[1::2]
        d.ctrl[:] = u
        if self._constrained:
            # With friction the constraint solver warm-starts from the last
            # solution; clearing it each period makes a step a function of (x, u)
            # alone, whatever was stepped before.
            d.qacc_warmstart[:] = 0.0

    def _advance(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        self._load(x, u)
        d = self.data
        try:
            mujoco.mj_step(self.model, d, nstep=self.substeps)
        except mujoco.FatalError as exc:
            raise MujocoError(f"MuJoCo could not step the plant: {_one_line(exc)}") from None
        self._check_stable()
        out = np.empty(2 * self.n)
        out[0::2] = d.qpos
        out[1::2] = d.qvel
        return out

    def _check_stable(self) -> None:
        """Raise `MujocoError` if MuJoCo found the last step unstable (and
        so reset its state); its warning counters start again from zero."""
        w = self.data.warning
        bad = [i for i in _UNSTABLE if w[i].number]
        if bad:
            text = mujoco.mju_warningText(bad[0], w[bad[0]].lastinfo)
            for i in bad:
                w[i].number = 0
            raise MujocoError(f"MuJoCo found the plant unstable within one period of {self.dt:g} s: {text}")

    def accelerations(self, x, u) -> np.ndarray:
        """MuJoCo's joint accelerations ``qacc`` at ``(x, u)`` (`mujoco.mj_forward`).

        Parameters
        ----------
        x : array_like, shape (2 n,)
        u : array_like, shape (n,)

        Returns
        -------
        ndarray, shape (n,)
            [rad/s^2 or m/s^2]; comparable with ``Arm.forward_dynamics(x, u)[1::2]``.
        """
        self._load(np.asarray(x, dtype=float), np.asarray(u, dtype=float))
        mujoco.mj_forward(self.model, self.data)
        self._check_stable()
        return self.data.qacc.copy()

    def _engine_record(self) -> dict:
        """The timestep, the integrator and the friction model, for `to_dict`."""
        m = self.model
        return {
            "timestep": self.timestep,
            "substeps": self.substeps,
            "mujoco": mujoco.__version__,
            "integrator": f"MuJoCo {INTEGRATOR}, {self.substeps} steps of {self.timestep:g} s per period",
            "friction": {
                "source": self.spec.friction,
                "viscous": self.viscous.tolist(),
                "coulomb": self.coulomb.tolist(),
                "model": "MuJoCo frictionloss (soft constraint)",
                "solreffriction": m.dof_solref[0].tolist(),
                "solimpfriction": m.dof_solimp[0].tolist(),
                # MuJoCo keeps the time constant >= 2 timesteps
                "time_constant": max(float(m.dof_solref[0, 0]), 2.0 * self.timestep),
            },
        }


class MujocoPlant(MujocoEngine):
    """The plant simulated by MuJoCo (see module docstring).

    Parameters
    ----------
    spec : PlantSpec
        Payload, friction, mass scales, noise and delay of the plant
        (``friction = "urdf"`` is refused: `ArmParams` has no URDF).
    params : ArmParams
        The controller's (nominal) arm; its ``dt`` is the period T.
    substeps : int, optional
        MuJoCo RK4 steps per period (default `DEFAULT_SUBSTEPS`, or more
        with viscous friction: `stable_substeps`).
    """

    def __init__(self, spec: PlantSpec, params, substeps: int | None = None):
        if spec.engine != "mujoco":
            raise ValueError(
                f'plant.engine is {spec.engine!r}: MujocoPlant simulates engine = "mujoco" '
                "(use robotmpc.sim.plants.make_plant)"
            )
        friction = plant_friction(spec, params)
        if substeps is None:
            substeps = stable_substeps(plant_body(spec, params), friction[0], DEFAULT_SUBSTEPS, params.dt)
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        self.nominal_params = params
        self.params = plant_params(spec, params)
        self.substeps = substeps
        self.timestep = params.dt / substeps
        self.xml = mjcf(spec, params, self.timestep)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as exc:  # the compiler's message spans lines
            default = PlantSpec().to_dict()
            changed = ", ".join(f"{k} = {v}" for k, v in spec.to_dict().items() if v != default[k])
            raise MujocoError(
                f"MuJoCo cannot compile the plant's model ([plant] {changed}): {_one_line(exc)}"
            ) from None
        self.data = mujoco.MjData(self.model)
        self._constrained = any(spec.coulomb)  # see MujocoEngine._load
        super().__init__(spec, params.dt, friction=friction)

    def to_dict(self) -> dict:
        return {"engine": "mujoco", "spec": self.spec.to_dict(), "arm": self.params.to_dict(), **self._engine_record()}
