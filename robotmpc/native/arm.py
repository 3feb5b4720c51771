"""The compiled arm, called from Python in microseconds.

`Arm` loads the shared object generated for its `ArmParams` (the paper's
two-link arm) or its `Robot` (any serial arm, read from a URDF: `Arm.from_urdf`; see
`robotmpc.native.model_codegen`) and calls the flat C entry points through ctypes with
preallocated buffers: inputs are copied into fixed arrays whose addresses are
computed once, so a call costs one copy, one foreign call and (unless
``out=`` is given) one array copy for the result.

Finiteness of inputs and outputs is checked in C (see the generated
``*_api.c``); shapes are checked here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..model.params import ArmParams
from ..model.robot import Robot
from .locate import check_build_policy, load_or_build
from .model_codegen import EXPOSED_ARM_FUNCTIONS, arm_kind, arm_prefix
from .shared_object import NativeFunction, deliver


class Arm:
    """An arm's model as compiled C: the paper's two-link arm, or any serial arm.

    Parameters
    ----------
    params : ArmParams or Robot, optional
        The paper arm's physical parameters (its hand-written model; the
        paper's values by default), or a `Robot` read from a description
        (`from_urdf`, `robotmpc.robots.load`).
    directory : path, optional
        Generated-code directory (default: $ROBOTMPC_GENERATED_DIR, the
        checkout's ``generated/``, or the per-user cache; see
        `robotmpc.native.locate`).
    build : {"auto", "never"}
        With ``"auto"`` a missing or stale shared object is built there on
        first use (logged, a few seconds); ``"never"`` refuses instead, for
        deployments that must not compile at start-up. Controllers built on
        this arm follow the same policy for their compiled cycles.

    Raises
    ------
    robotmpc.native.manifest.GeneratedCodeError
        If no up-to-date shared object for ``params`` exists there and
        ``build="never"``. The message says to run ``robotmpc codegen`` (or
        ``codegen.build_arm``).
    robotmpc.native.locate.BuildError
        If the first-use build cannot run (no C compiler: it names the one it
        looked for).

    Notes
    -----
    State ``x = [q1, dq1, ..., qn, dqn]`` (rad, rad/s; m, m/s for a
    prismatic joint), input ``u = [u1, ..., un]`` (N m; N). For the paper's
    arm n = 2, q1 is measured from the horizontal and q2 relative to link 1.
    An `Arm` holds preallocated buffers and is not thread-safe; make one per
    thread.
    """

    def __init__(
        self, params: ArmParams | Robot | None = None, directory: str | Path | None = None, build: str = "auto"
    ):
        from .model_codegen import build_arm

        self.params = params if params is not None else ArmParams()
        if not isinstance(self.params, ArmParams | Robot):
            raise TypeError(f"params must be an ArmParams or a Robot, got {type(self.params).__name__}")
        self.prefix = arm_prefix(self.params)
        self.directory = Path(directory) if directory is not None else None  # None: the default directory
        self.build = check_build_policy(build)
        params = self.params
        what = f"the model of robot {params.name!r}" if isinstance(params, Robot) else "the arm's model"
        self._lib, self.manifest_entry = load_or_build(
            self.prefix,
            arm_kind(self.params),
            self.params.to_dict(),
            self.directory,
            build,
            lambda d, cc: build_arm(params, directory=d, cc=cc),
            what,
        )
        specs = self.manifest_entry["functions"]
        missing = [n for n in EXPOSED_ARM_FUNCTIONS if n not in specs]
        if missing:
            raise RuntimeError(f"manifest lacks functions {missing}; run `make codegen`")
        self._fd = NativeFunction(self._lib, specs["forward_dynamics"], "forward_dynamics")
        self._step = NativeFunction(self._lib, specs["step"], "step")
        self._plant = NativeFunction(self._lib, specs["plant_step"], "plant_step")
        self._lin = NativeFunction(self._lib, specs["linearize"], "linearize")
        self._id = NativeFunction(self._lib, specs["inverse_dynamics"], "inverse_dynamics")
        self._lag = NativeFunction(self._lib, specs["lagrange"], "lagrange")

    @classmethod
    def from_urdf(
        cls,
        path,
        joints=None,
        *,
        locked: dict[str, float] | None = None,
        build: str = "auto",
        directory: str | Path | None = None,
        gravity=(0.0, 0.0, -9.81),
        dt: float = 0.01,
        substeps: int | str = 8,
        plant_substeps: int = 16,
    ) -> Arm:
        """The compiled model of a serial arm described by a URDF.

        Reads the chain (`robotmpc.model.urdf.read_urdf`), then loads its
        shared object, building it on first use: the manifest records the
        file's SHA-256 and the chosen joints, so an edited file is a new build.

        Parameters
        ----------
        path : path
            The URDF file.
        joints : sequence of str, optional
            The chain, base to tip (default: every movable joint, on one path).
        locked : dict of str to float, optional
            Positions of the other movable joints [rad or m] (default 0, or the
            nearest limit).
        build : {"auto", "never"}
            As for `Arm`.
        directory : path, optional
            As for `Arm`.
        gravity : sequence of 3 float
            In the base frame [m/s^2].
        dt : float
            Sampling period of the controller's model [s].
        substeps : int or "auto"
            RK4 substeps over `dt` of the controller's model; ``"auto"``: the
            fewest within the discretisation tolerance
            (`robotmpc.model.urdf.read_urdf`).
        plant_substeps : int
            RK4 substeps over `dt` of the plant.

        Returns
        -------
        Arm

        Raises
        ------
        robotmpc.model.urdf.URDFError
            If the file does not describe a fixed-base serial arm; nothing is
            built then.
        """
        from ..model.urdf import read_urdf

        robot = read_urdf(
            path, joints, locked=locked, gravity=gravity, dt=dt, substeps=substeps, plant_substeps=plant_substeps
        )
        return cls(robot, directory=directory, build=build)

    @property
    def robot(self) -> Robot | None:
        """The `Robot` this model was built from, or None for the paper arm's hand-written model."""
        return self.params if isinstance(self.params, Robot) else None

    @property
    def nq(self) -> int:
        """Number of joints."""
        return self.params.nq if isinstance(self.params, Robot) else 2

    @property
    def nx(self) -> int:
        """State size, ``2 * nq``."""
        return 2 * self.nq

    @property
    def nu(self) -> int:
        """Input size, ``nq``."""
        return self.nq

    @property
    def dt(self) -> float:
        """Sampling period T of the discrete model [s]."""
        return self.params.dt

    def _run2(self, e: NativeFunction, a, b) -> None:
        e.load(0, a)
        e.load(1, b)
        e.call()

    def forward_dynamics(self, x, u, out: np.ndarray | None = None) -> np.ndarray:
        """Continuous dynamics ``xdot = f(x, u)``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            State [q1, dq1, ..., qn, dqn] [rad, rad/s].
        u : array_like, shape (nu,)
            Joint torques [N m].
        out : ndarray, shape (nx,), optional
            Written in place and returned (no allocation).

        Returns
        -------
        xdot : ndarray, shape (nx,)
        """
        self._run2(self._fd, x, u)
        return deliver(self._fd.outs[0], out)

    def step(self, x, u, out: np.ndarray | None = None) -> np.ndarray:
        """Discrete map ``x_{k+1} = F(x_k, u_k)`` over `dt`.

        Classical RK4 with ``params.substeps`` substeps, ``u`` held constant
        (zero-order hold). Shapes as `forward_dynamics`.

        Parameters
        ----------
        x : array_like (nx,)
            State [rad, rad/s].
        u : array_like (nu,)
            Torque [N m], held over the period.
        out : ndarray (nx,), optional
            Written in place and returned (no allocation).
        """
        self._run2(self._step, x, u)
        return deliver(self._step.outs[0], out)

    def plant_step(self, x, u, out: np.ndarray | None = None) -> np.ndarray:
        """The finer map used as the simulated plant: RK4 with
        ``params.plant_substeps`` substeps over `dt`, ``u`` held constant.

        Parameters
        ----------
        x : array_like (nx,)
            State [rad, rad/s].
        u : array_like (nu,)
            Torque [N m], held over the period.
        out : ndarray (nx,), optional
            Written in place and returned (no allocation).
        """
        self._run2(self._plant, x, u)
        return deliver(self._plant.outs[0], out)

    def linearize(self, x, u, out: tuple[np.ndarray, np.ndarray] | None = None):
        """Discrete Jacobians of `step` at ``(x, u)``.

        Parameters
        ----------
        x : array_like, shape (nx,)
        u : array_like, shape (nu,)
        out : (ndarray (nx, nx), ndarray (nx, nu)), optional
            Written in place and returned (no allocation).

        Returns
        -------
        A : ndarray, shape (nx, nx)
            ``dF/dx`` [-].
        B : ndarray, shape (nx, nu)
            ``dF/du`` [per N m].
        """
        e = self._lin
        self._run2(e, x, u)
        A, B = e.outs
        if out is None:
            return A.copy(), B.copy()
        return deliver(A, out[0]), deliver(B, out[1])

    def inverse_dynamics(self, q, dq, ddq, out: np.ndarray | None = None) -> np.ndarray:
        """Joint torques realising ``ddq`` at ``(q, dq)`` (Newton-Euler) [N m].

        Parameters
        ----------
        q, dq, ddq : array_like, shape (nq,)
            Joint angles [rad], rates [rad/s], accelerations [rad/s^2].
        out : ndarray, shape (nq,), optional

        Returns
        -------
        tau : ndarray, shape (nq,)
        """
        e = self._id
        e.load(0, q)
        e.load(1, dq)
        e.load(2, ddq)
        e.call()
        return deliver(e.outs[0], out)

    def lagrange(self, q, dq):
        """Terms of ``u = D(q) ddq + h(q, dq) + c(q)`` (eq. 1).

        Parameters
        ----------
        q, dq : array_like (nq,)
            Joint angles [rad] and rates [rad/s].

        Returns
        -------
        D : ndarray, shape (nq, nq)
            Inertia matrix [kg m^2].
        h : ndarray, shape (nq,)
            Coriolis and centrifugal torques [N m].
        c : ndarray, shape (nq,)
            Gravity torques [N m].
        """
        e = self._lag
        self._run2(e, q, dq)
        return e.outs[0].copy(), e.outs[1].copy(), e.outs[2].copy()

    def __repr__(self) -> str:
        return f"Arm(prefix={self.prefix!r}, params={self.params!r})"
