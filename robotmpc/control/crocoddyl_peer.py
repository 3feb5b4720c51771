"""Crocoddyl as a peer: box-FDDP nonlinear MPC of a URDF arm behind the loop's interface.

`CrocoddylMPC` has the public interface the closed loop uses (`name`,
`config`, `arm`, `compute`, `reset`, `warm_up`) and, each cycle, takes one
iteration of Crocoddyl's box-FDDP (https://github.com/loco-3d/crocoddyl) on

    min  sum_{i<N} (x_i - x_N,k+i)' Q (x_i - x_N,k+i) + (u_i - U_N,k+i)' R (u_i - U_N,k+i)
         + (x_N - x_N,k+N)' Q (x_N - x_N,k+N)
    s.t. x_0 = x_k,  x_{i+1} = x_i + T f(x_i, u_i) (Crocoddyl's semi-implicit Euler:
         v+ = v + T a, q+ = q + T v+), a = pinocchio's ABA,  -u_max <= u_i <= u_max

with N = 50 periods (`horizon`) of T = ``robot.dt`` and Q, R, u_max of the
`ControllerConfig` (Q and R must be diagonal: Crocoddyl's weighted
quadratic activation is; its Euler nodes weigh their running cost by T and
its terminal node does not, so the running weights are 2 Q / T, 2 R / T and
the terminal one 2 Q, which makes Crocoddyl's cost this objective). The model is pinocchio's, built from the same
URDF as the robot (`robotmpc.robots.path` for a bundled one), with the
joints outside the chain locked where the `Robot` locks them and the
robot's gravity. The plan is warm-started by shifting the previous one a
period (the nominal window after `reset`), and one iteration is taken per
cycle, on one thread.

Crocoddyl's dynamics are checked at construction against pinocchio's
``aba`` and against robotmpc's compiled forward dynamics
(`robotmpc.control.crocoddyl_model.check_dynamics`):
a pinocchio other than the one Crocoddyl was built against makes them
silently wrong (with crocoddyl 3.2.1 and libpinocchio 4.1.0, by about
20 rad/s^2), and the peer refuses to run then.

The peer is optional and lives in a virtual environment of its own
(Crocoddyl's pip dependencies pin an example-robot-data older than the
test extras' one)::

    python3 -m venv .venv-crocoddyl
    .venv-crocoddyl/bin/pip install -e '.[crocoddyl]'   # or: make crocoddyl

Crocoddyl and pinocchio are imported when a `CrocoddylMPC` is constructed;
when missing, ImportError names that command. A cycle prints nothing.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np

from ..model.robot import Robot
from ..problem.config import ControllerConfig
from .crocoddyl_model import CHECK_SAMPLES, _import_crocoddyl, check_dynamics, pinocchio_model
from .inputs import peer_inputs
from .result import ControlResult, ControlStatus, PhaseTimes

_clock = time.perf_counter_ns
HORIZON = 50  # nodes (0.5 s at T = 10 ms)


class CrocoddylMPC:
    """Nonlinear MPC of a URDF arm by Crocoddyl's box-FDDP; see the module docstring.

    Parameters
    ----------
    config : ControllerConfig, optional
        Q (2n, 2n), R (n, n), both diagonal, and u_max (n,) [N m]; by default
        `ControllerConfig` for the arm's joints. ``config.horizon`` is the
        length of the nominal windows the loop passes; it must be at least
        ``horizon``. State bounds are refused (ValueError).
    arm : Arm
        robotmpc's compiled model of the arm; ``arm.params`` must be a
        `Robot` (a URDF arm: the paper's `ArmParams` arm is refused, use
        ``robotmpc.robots.load("paper")``). Its forward dynamics check
        Crocoddyl's; the loop's plans come from it.
    horizon : int
        Nodes N of the shooting problem, periods of ``robot.dt`` (default 50).
    urdf : path, optional
        The URDF the robot was read from; for a bundled robot its file by
        default (`robotmpc.robots.path`). A file whose SHA-256 is not the
        robot's ``source_sha256`` is refused.

    Raises
    ------
    ImportError
        Crocoddyl or pinocchio missing.
    ValueError
        Refused arguments (see above).
    RuntimeError
        Crocoddyl's dynamics disagree with pinocchio's or robotmpc's
        (`check_dynamics`).
    """

    name = "crocoddyl"
    n_params = 0

    def __init__(self, config: ControllerConfig | None = None, arm=None, *, horizon: int = HORIZON, urdf=None):
        if arm is None or not isinstance(getattr(arm, "params", None), Robot):
            raise ValueError(
                "Crocoddyl peer: arm must be a robotmpc Arm of a URDF robot (arm.params a Robot); "
                "the paper's ArmParams arm is not supported (use robotmpc.robots.load('paper'))"
            )
        robot = arm.params
        self.config = config if config is not None else ControllerConfig.for_robot(robot)
        if not isinstance(self.config, ControllerConfig):
            raise TypeError("config must be a ControllerConfig")
        c = self.config
        if c.has_state_bounds:
            raise ValueError(
                "Crocoddyl peer: state bounds are not supported (input limits only); use a config without x_min/x_max"
            )
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        if c.horizon < horizon:
            raise ValueError(
                f"config.horizon ({c.horizon}) must be at least the NMPC horizon ({horizon}): "
                "the loop passes config.horizon rows of the nominal window"
            )
        if c.nu != robot.nq:
            raise ValueError(f"config is for {c.nu} joints, the arm has {robot.nq}")
        Q, R = np.asarray(c.Q, dtype=float), np.asarray(c.R, dtype=float)
        if np.any(Q != np.diag(np.diag(Q))) or np.any(R != np.diag(np.diag(R))):
            raise ValueError("Crocoddyl peer: Q and R must be diagonal (Crocoddyl's weighted quadratic activation)")
        self.arm, self.params, self.horizon = arm, robot, int(horizon)
        self.nu, self.nx = robot.nq, robot.nx
        n = robot.nq
        # robotmpc's interleaved [q1, dq1, ..., qn, dqn] <-> Crocoddyl's [q; v].
        self._to_croc = np.concatenate([np.arange(0, 2 * n, 2), np.arange(1, 2 * n, 2)])
        self.urdf = self._urdf(robot, urdf)
        croc, pin = _import_crocoddyl()
        self.pin_model = pinocchio_model(pin, robot, self.urdf)
        state = croc.StateMultibody(self.pin_model)
        actuation = croc.ActuationModelFull(state)
        self._q, self._r = np.diag(Q)[self._to_croc], np.diag(R)  # Q in [q; v] order
        # Crocoddyl's cost is 1/2 r' W r, and its Euler nodes weigh their running cost by dt
        # (an integral); the terminal node's is not: the stated objective needs W = 2 Q / dt, 2 R / dt
        # on the running nodes and 2 Q on the terminal one.
        dt = robot.dt
        lb, ub = -np.asarray(c.u_max, dtype=float), np.asarray(c.u_max, dtype=float)
        self._rx, self._ru, nodes = [], [], []
        for i in range(self.horizon + 1):
            wx = 2.0 * self._q / (dt if i < self.horizon else 1.0)
            wu = 2.0 * self._r / dt
            costs = croc.CostModelSum(state, n)
            rx = croc.ResidualModelState(state, np.zeros(2 * n), n)
            costs.addCost("x", croc.CostModelResidual(state, croc.ActivationModelWeightedQuad(wx), rx), 1.0)
            self._rx.append(rx)
            if i < self.horizon:
                ru = croc.ResidualModelControl(state, np.zeros(n))
                costs.addCost("u", croc.CostModelResidual(state, croc.ActivationModelWeightedQuad(wu), ru), 1.0)
                self._ru.append(ru)
            dam = croc.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)
            dam.u_lb, dam.u_ub = lb, ub  # before wrapping: the integrator copies the bounds
            iam = croc.IntegratedActionModelEuler(dam, dt if i < self.horizon else 0.0)
            iam.u_lb, iam.u_ub = lb, ub
            nodes.append(iam)
        self._differential = nodes[0].differential
        self.dynamics_check = self.check_dynamics()  # before any cycle is timed
        self.problem = croc.ShootingProblem(np.zeros(2 * n), nodes[:-1], nodes[-1])
        self.problem.nthreads = 1  # Crocoddyl's default of 2 is ~30x slower on a loaded 2-core machine
        self.solver = croc.SolverBoxFDDP(self.problem)
        self.reset()

    @staticmethod
    def _urdf(robot: Robot, urdf) -> Path:
        if urdf is None:
            from .. import robots

            if robot.name not in robots.BUNDLED:
                raise ValueError(f"Crocoddyl peer: robot {robot.name!r} is not bundled; give urdf= (its file)")
            urdf = robots.path(robot.name)
        path = Path(urdf)
        if not path.is_file():
            raise ValueError(f"Crocoddyl peer: urdf {str(path)!r} is not a file")
        if robot.source_sha256 and hashlib.sha256(path.read_bytes()).hexdigest() != robot.source_sha256:
            raise ValueError(f"Crocoddyl peer: {path} is not the file robot {robot.name!r} was read from (SHA-256)")
        return path

    # ------------------------------------------------------------------ state
    def check_dynamics(self, samples: int = CHECK_SAMPLES, seed: int = 0) -> dict:
        """`check_dynamics` on this peer's models; see there (RuntimeError on a mismatch).

        Returns
        -------
        dict
            The largest relative errors ``crocoddyl_vs_aba``, ``aba_vs_robotmpc``.
        """
        return check_dynamics(self._differential, self.pin_model, self.arm, samples=samples, seed=seed)

    def reset(self) -> None:
        """Forget the warm start: the next cycle starts from the nominal window."""
        self._xs = None
        self._us = None

    def warm_up(self, attempts: int = 1) -> list[ControlStatus]:
        """Solve ``attempts`` (default 1) synthetic problems, then `reset`.

        The problem: the arm held at the middle of its joint ranges by its
        gravity torques, kicked by 0.1 rad/s on every joint. Returns the
        statuses.
        """
        N, n = self.config.horizon, self.nu
        lo, hi = self.params.position_limits
        q = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
        x_eq = np.column_stack([q, np.zeros(n)]).ravel()
        g = np.clip(self.arm.inverse_dynamics(q, np.zeros(n), np.zeros(n)), -self.config.u_max, self.config.u_max)
        U, X = np.tile(g, (N, 1)), np.tile(x_eq, (N, 1))
        dx = np.tile([0.0, 0.1], n)
        seen = [self.compute(dx, U, x=x_eq + dx, x_nominal=X).status for _ in range(max(1, int(attempts)))]
        self.reset()
        return seen

    # ---------------------------------------------------------------- runtime
    def compute(self, dx, u_nominal=None, *, x=None, u_prev=None, model=None, x_nominal=None) -> ControlResult:
        """One control cycle: one box-FDDP iteration from the measured state.

        Parameters
        ----------
        dx : array_like (2n,)
            ``x_k - x_N,k``, interleaved [rad, rad/s]; the current nominal
            state is ``x - dx``.
        u_nominal : array_like (>= N, n)
            ``U_N,k, U_N,k+1, ...`` [N m]; the first `horizon` rows are used.
        x : array_like (2n,)
            The measured state, interleaved (required: the NMPC predicts from it).
        u_prev : array_like (n,), optional
            Checked if given, otherwise unused (no move penalty).
        model : must be None
            A linear model is refused: the NMPC uses the nonlinear arm.
        x_nominal : array_like (>= N, 2n)
            ``x_N,k+1, x_N,k+2, ...``, interleaved; the first `horizon` rows are used.

        Returns
        -------
        ControlResult
            ``du = u_0 - U_N,k`` clipped so that the torque is inside the
            limits; status ``optimal-constrained`` when the iteration gives a
            finite plan of finite cost (``solver_status`` ``"converged"`` or
            ``"iterating"``, ``qp_iterations`` 1), otherwise
            ``solver-failed-recovered`` (``"no-step"``: the backward pass
            failed at the largest regularisation; ``"non-finite"``) with
            ``du = 0`` clipped and the warm start forgotten. ``cost`` is the plan's objective (above),
            ``max_violation`` its largest excess over the torque limits
            [N m]. Phases: ``model`` the input checks, ``constraints``
            loading the references and the warm start, ``qp`` the
            iteration and reading the plan back.

        Raises
        ------
        ValueError
            On ``model=``, a missing ``x``, ``x_nominal`` or ``u_nominal``,
            wrong shapes, or NaN/inf in any input; nothing is changed then.
        """
        t0 = _clock()
        NX, NU = self.nx, self.nu  # noqa: N806
        dx, x, U, X = peer_inputs(
            "Crocoddyl peer", NX, NU, self.horizon, self.config.horizon, dx, u_nominal, x, u_prev, model, x_nominal
        )
        c, N, to_croc = self.config, self.horizon, self._to_croc
        t1 = _clock()
        ref = np.empty((N + 1, NX))
        ref[0] = (x - dx)[to_croc]
        ref[1:] = X[:, to_croc]
        for rx, r in zip(self._rx, ref, strict=True):
            rx.reference = r
        for ru, u in zip(self._ru, U, strict=True):
            ru.reference = u
        x0 = x[to_croc]
        self.problem.x0 = x0
        if self._xs is None:  # the nominal window
            xs = [x0, *ref[1:]]
            us = list(U)
        else:  # the previous plan shifted by one period, its new last node from the window
            xs = [x0, *self._xs[2:], ref[N]]
            us = [*self._us[1:], U[N - 1]]
        t2 = _clock()
        solver = self.solver
        try:
            converged = bool(solver.solve(xs, us, 1, False))
            # iter stays 0 when the backward pass failed up to the largest regularisation (no step taken).
            stepped = converged or solver.iter > 0
            Xp = np.array(solver.xs, dtype=float)
            Up = np.array(solver.us, dtype=float)
        except (RuntimeError, ValueError, ArithmeticError):
            converged, stepped, Xp, Up = False, False, np.full((N + 1, NX), np.nan), np.full((N, NU), np.nan)
        lo, hi = -c.u_max - U[0], c.u_max - U[0]
        ex, eu = Xp - ref, Up - U
        with np.errstate(over="ignore", invalid="ignore"):
            cost = float(np.einsum("ki,ki,i->", ex, ex, self._q) + np.einsum("ki,ki,i->", eu, eu, self._r))
        if stepped and np.isfinite(cost) and np.isfinite(Xp).all() and np.isfinite(Up).all():
            self._xs, self._us = list(Xp), list(Up)
            violation = float(max(0.0, (np.abs(Up) - c.u_max).max()))
            du = np.clip(Up[0] - U[0], lo, hi)
            cstatus, status = ControlStatus.OPTIMAL_CONSTRAINED, "converged" if converged else "iterating"
        else:
            du = np.clip(np.zeros(NU), lo, hi)  # the nominal torque, clipped into the limits
            cost, violation = float("nan"), 0.0
            cstatus, status = ControlStatus.SOLVER_FAILED_RECOVERED, "no-step" if not stepped else "non-finite"
            self.reset()  # do not warm-start from a failed iterate
        t3 = _clock()
        return ControlResult(
            du,
            0.0,
            0.0,
            cstatus,
            cost,
            violation,
            status,
            1,
            PhaseTimes(model=t1 - t0, constraints=t2 - t1, qp=t3 - t2),
        )
