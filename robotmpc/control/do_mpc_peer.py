"""do-mpc as a peer: the Python nonlinear MPC a user would pick instead of robotmpc.

`DoMPC` has the public interface the closed loop uses (`name`, `config`,
`arm`, `compute`, `reset`, `warm_up`) and solves, each cycle, with do-mpc
(https://www.do-mpc.com) on CasADi and IPOPT:

    min  sum_{i<N} (x_i - x_N,k+i)' Q (x_i - x_N,k+i) + (u_i - U_N,k+i)' R (u_i - U_N,k+i)
         + (x_N - x_N,k+N)' Q (x_N - x_N,k+N)
    s.t. x_0 = x_k,  dx/dt = f(x, u) (the arm's nonlinear continuous dynamics),
         u piecewise constant over each period T,  -u_max <= u_i <= u_max

with N = 30 periods (`horizon`), the dynamics discretised by do-mpc's
default orthogonal collocation (Radau, degree 2, one finite element per
period) and Q, R, u_max of the `ControllerConfig`. The model is
`robotmpc.model.symbolic.forward_dynamics_expr` of the same `ArmParams` (the
CasADi description the generated C comes from, not a second derivation).
The reference window (x_N,k .. x_N,k+N and U_N,k .. U_N,k+N-1) enters as
do-mpc time-varying parameters (tvp), refilled every cycle; x_N,k is the
measured state less ``dx``. do-mpc warm-starts IPOPT from the previous
cycle's solution (unshifted, as do-mpc does); after `reset`, and after a
failed solve, the first cycle starts from the measured state and U_N,k.

The peer is optional: do-mpc is imported when a `DoMPC` is constructed, and
a missing do-mpc raises ImportError naming the extra
(``pip install robotmpc[peers]``). IPOPT and do-mpc print nothing (IPOPT's
print level 0, no banner, no timing; do-mpc's import and setup warnings are
silenced), so a cycle writes nothing to stdout or stderr.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..model.params import ArmParams
from ..model.robot import Robot
from ..problem.config import ControllerConfig
from .inputs import peer_inputs
from .result import ControlResult, ControlStatus, PhaseTimes

_clock = time.perf_counter_ns
HORIZON = 30  # periods (0.3 s at T = 10 ms)
INSTALL_HINT = "pip install robotmpc[peers]"


def _import_do_mpc():
    """do-mpc, imported quietly (its import warns about optional extras such
    as PyTorch, which this peer does not use)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
    except ImportError as exc:
        raise ImportError(
            f"the do-mpc peer needs the do-mpc package, which is not installed "
            f"({exc}); install it with `{INSTALL_HINT}`"
        ) from None
    except AttributeError as exc:  # do-mpc < 5.1.2 with CasADi 3.8: casadi.tools no longer re-exports casadi
        raise ImportError(
            f"this do-mpc does not work with CasADi 3.8 ({exc}); do-mpc >= 5.1.2 is needed: `{INSTALL_HINT}`"
        ) from None
    return do_mpc


class DoMPC:
    """Nonlinear MPC of the arm by do-mpc (collocation, IPOPT); see the module docstring.

    Parameters
    ----------
    config : ControllerConfig, optional
        Q, R and u_max (the paper's by default). ``config.horizon`` is the
        length of the nominal windows the loop passes; it must be at least
        ``horizon``. State bounds are refused (ValueError).
    arm : Arm, optional
        The arm whose ``params`` (`ArmParams`) give the model; the paper's
        arm if omitted. Only its parameters are used (the NMPC evaluates the
        dynamics through CasADi, not the compiled C).
    horizon : int
        Prediction horizon N in periods of ``params.dt`` (default 30).
    ipopt_options : dict, optional
        Extra `casadi.nlpsol` options (e.g. ``{"ipopt.max_iter": 50}``),
        applied over the quiet defaults.
    """

    name = "do-mpc"
    n_params = 0

    def __init__(
        self,
        config: ControllerConfig | None = None,
        arm=None,
        *,
        horizon: int = HORIZON,
        ipopt_options: dict | None = None,
    ):
        self.config = config if config is not None else ControllerConfig()
        if not isinstance(self.config, ControllerConfig):
            raise TypeError("config must be a ControllerConfig")
        c = self.config
        if c.has_state_bounds:
            raise ValueError(
                "do-mpc peer: state bounds are not supported (input limits only); use a config without x_min/x_max"
            )
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        if c.horizon < horizon:
            raise ValueError(
                f"config.horizon ({c.horizon}) must be at least the NMPC horizon ({horizon}): "
                "the loop passes config.horizon rows of the nominal window"
            )
        self.arm = arm
        self.params = arm.params if arm is not None else ArmParams()
        if not isinstance(self.params, ArmParams | Robot):
            raise TypeError("arm.params must be an ArmParams or a Robot")
        self.nu = self.params.nq if isinstance(self.params, Robot) else 2
        self.nx = 2 * self.nu
        if c.nu != self.nu:
            raise ValueError(f"config is for {c.nu} joints, the arm has {self.nu}")
        NX, NU = self.nx, self.nu  # noqa: N806
        self.horizon = int(horizon)
        do_mpc = _import_do_mpc()
        import casadi as ca

        if isinstance(self.params, Robot):
            from ..model.rigid_body import forward_dynamics_expr as rigid_body_dynamics

            def forward_dynamics_expr(p, x, u):
                return rigid_body_dynamics(p, x, u)[0]
        else:
            from ..model.symbolic import forward_dynamics_expr

        self._ca = ca
        N, p = self.horizon, self.params
        with warnings.catch_warnings():
            # do-mpc's setup calls numpy on casadi values (a casadi FutureWarning).
            warnings.simplefilter("ignore")
            model = do_mpc.model.Model("continuous", "SX")
            x = model.set_variable("_x", "x", shape=(NX, 1))
            u = model.set_variable("_u", "u", shape=(NU, 1))
            x_ref = model.set_variable("_tvp", "x_ref", shape=(NX, 1))
            u_ref = model.set_variable("_tvp", "u_ref", shape=(NU, 1))
            model.set_rhs("x", forward_dynamics_expr(p, x, u))
            model.setup()

            mpc = do_mpc.controller.MPC(model)
            s = mpc.settings
            s.n_horizon = N
            s.t_step = p.dt
            s.state_discretization = "collocation"
            s.store_full_solution = False
            s.store_lagr_multiplier = False
            s.store_solver_stats = []
            s.supress_ipopt_output()  # ipopt.print_level 0, ipopt.sb yes, print_time 0
            if ipopt_options:
                s.nlpsol_opts.update(dict(ipopt_options))
            Q, R = ca.DM(c.Q), ca.DM(c.R)
            e, v = x - x_ref, u - u_ref
            mpc.set_objective(lterm=ca.bilin(Q, e, e) + ca.bilin(R, v, v), mterm=ca.bilin(Q, e, e))
            mpc.set_rterm(u=0.0)  # no move penalty: the cost is the paper's (and keeps do-mpc from warning)
            mpc.bounds["lower", "_u", "u"] = -c.u_max
            mpc.bounds["upper", "_u", "u"] = c.u_max
            self._tvp = mpc.get_tvp_template()
            mpc.set_tvp_fun(lambda t_now: self._tvp)
            mpc.setup()
        self._mpc = mpc
        # Where the plan's interval end states x_0..x_N and inputs u_0..u_{N-1}
        # sit in do-mpc's (unscaled) solution vector, found once.
        n = mpc.opt_x.shape[0]
        where = mpc.opt_x(ca.DM(np.arange(n, dtype=float)))
        self._ix = np.array([np.asarray(where["_x", i, 0, -1]).ravel() for i in range(N + 1)], dtype=int)
        self._iu = np.array([np.asarray(where["_u", i, 0]).ravel() for i in range(N)], dtype=int)
        # The reference window, laid out as do-mpc's tvp vector: per period [x_ref (4), u_ref (2)].
        self._ref = np.zeros((N + 1, NX + NU))
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the warm start (IPOPT's primal and dual guess) and do-mpc's
        history before a new run."""
        self._cold = True
        self._mpc.flags["initial_run"] = False  # do-mpc passes no multipliers to IPOPT until a solve has run
        self._mpc.reset_history()

    def warm_up(self, attempts: int = 1) -> list[ControlStatus]:
        """Solve ``attempts`` (default 1) synthetic problems, then `reset`.

        The problem: the arm hanging at rest (q = (-pi/2, 0), zero torque),
        kicked by 0.1 rad/s on both joints. Returns the statuses.
        """
        N, nq = self.config.horizon, self.nu
        x_eq = np.zeros(self.nx)
        if isinstance(self.params, Robot):  # mid-range of the joints' limits (0 where unlimited)
            lo, hi = self.params.position_limits
            x_eq[0::2] = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
        else:
            x_eq[0] = -np.pi / 2
        U = np.zeros((N, nq))
        X = np.tile(x_eq, (N, 1))
        dx = np.tile([0.0, 0.1], nq)
        seen = [self.compute(dx, U, x=x_eq + dx, x_nominal=X).status for _ in range(max(1, int(attempts)))]
        self.reset()
        return seen

    # ---------------------------------------------------------------- runtime
    def compute(self, dx, u_nominal=None, *, x=None, u_prev=None, model=None, x_nominal=None) -> ControlResult:
        """One control cycle: solve the NMPC from the measured state.

        Parameters
        ----------
        dx : array_like (4,)
            ``x_k - x_N,k`` [rad, rad/s]; the current nominal state is ``x - dx``.
        u_nominal : array_like (>= 30, 2)
            ``U_N,k, U_N,k+1, ...`` [N m]; the first `horizon` rows are used.
        x : array_like (4,)
            The measured state (required: the NMPC predicts from it).
        u_prev : array_like (2,), optional
            Checked if given, otherwise unused (no move penalty).
        model : must be None
            A linear model is refused: the NMPC uses the nonlinear arm.
        x_nominal : array_like (>= 30, 4)
            ``x_N,k+1, x_N,k+2, ...``; the first `horizon` rows are used.

        Returns
        -------
        ControlResult
            ``du = u_0 - U_N,k``; status ``optimal-constrained`` when IPOPT
            succeeds (``solver_status`` is its return status, e.g.
            ``Solve_Succeeded``), otherwise ``solver-failed-recovered`` with
            ``du = 0`` clipped so that the torque is inside the limits.
            ``cost`` is the plan's objective (above), ``max_violation`` the
            plan's largest excess over the torque limits (IPOPT may relax a
            bound by ~1e-8 relative; the returned du is clipped to them).
            Phases: ``model`` the input checks, ``constraints`` loading the
            reference window into do-mpc, ``qp`` do-mpc's ``make_step``
            (IPOPT) and reading the plan back.

        Raises
        ------
        ValueError
            On ``model=``, a missing ``x``, ``x_nominal`` or ``u_nominal``,
            wrong shapes, or NaN/inf in any input.
        """
        t0 = _clock()
        NX, NU = self.nx, self.nu  # noqa: N806
        dx, x, U, X = peer_inputs(
            "do-mpc peer", NX, NU, self.horizon, self.config.horizon, dx, u_nominal, x, u_prev, model, x_nominal
        )
        c, mpc, ca, N = self.config, self._mpc, self._ca, self.horizon
        t1 = _clock()
        ref = self._ref
        ref[0, :NX] = x - dx
        ref[1:, :NX] = X
        ref[:N, NX:] = U
        ref[N, NX:] = U[-1]  # unused (the terminal term weighs the state only)
        self._tvp.master = ca.DM(ref.ravel())
        if self._cold:
            mpc.x0 = x
            mpc.u0 = U[0]
            mpc.set_initial_guess()
            self._cold = False
        t2 = _clock()
        u0 = np.asarray(mpc.make_step(x), dtype=float).ravel()
        stats = mpc.solver_stats
        mpc.data.init_storage()  # keep do-mpc's per-step history from growing without bound
        status = str(stats.get("return_status", "unknown"))
        lo, hi = -c.u_max - U[0], c.u_max - U[0]
        sol = np.asarray(mpc.opt_x_num_unscaled.cat, dtype=float).ravel()
        ok = bool(stats.get("success", False)) and np.all(np.isfinite(u0)) and np.all(np.isfinite(sol))
        if ok:
            Xp, Up = sol[self._ix], sol[self._iu]
            ex, eu = Xp - ref[:, :NX], Up - ref[:N, NX:]
            cost = float(np.einsum("ki,ij,kj->", ex, c.Q, ex) + np.einsum("ki,ij,kj->", eu, c.R, eu))
            violation = float(max(0.0, (np.abs(Up) - c.u_max).max()))
            du = np.clip(u0 - U[0], lo, hi)
            cstatus = ControlStatus.OPTIMAL_CONSTRAINED
        else:
            du = np.clip(np.zeros(NU), lo, hi)  # the nominal torque, clipped into the limits
            cost, violation = float("nan"), 0.0
            cstatus = ControlStatus.SOLVER_FAILED_RECOVERED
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
            int(stats.get("iter_count", -1)),
            PhaseTimes(model=t1 - t0, constraints=t2 - t1, qp=t3 - t2),
        )
