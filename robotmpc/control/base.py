"""The per-cycle pipeline every controller shares: inputs, model, gains.

`Controller` checks a cycle's inputs, linearises the arm at (x_k, u_{k-1})
(or takes a given model), solves the LQ Riccati equation and hands the rest
to its subclass's ``_finish`` (`robotmpc.control.interpolation`: LQ, LM,
LMT; `robotmpc.control.mpc`: the full-MPC peer). It also owns the state
a controller keeps between cycles (the tail, the QP warm starts) and its
`reset` and `warm_up`. Which backend runs the cycles (the generated C or
this pipeline) and the fall-back to Python: `robotmpc.control.backend`.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..model.contract import MODEL_BOUND, TORQUE_BOUND, InputError, deviation_bound, real_array, state_bound
from ..native.arm import Arm
from ..problem.config import ControllerConfig
from ..problem.layout import QP_ROW_SLOTS, rollout_grid
from ..problem.qp import SimplexQP
from ..problem.settings import InfeasibilityPolicy
from .backend import compute_c, open_backend
from .deadline import EST_GAIN, late
from .inputs import model_pair, warm_up_model
from .last_cycle import LastCycle
from .linalg import CycleLinearAlgebra
from .result import ControlResult, ControlStatus

_clock = time.perf_counter_ns


def _vector(name: str, value, shape, bound=None) -> np.ndarray:
    return real_array(name, value, shape, bound)


class Controller(LastCycle):
    """Common pipeline of the controllers (use `LQ`, `LM`, `LMT` or the MPC peer).

    A loop calls `compute` once per period; `gains` and `prediction` then
    read what that cycle computed (at no cost to the cycle). `reset` before
    a new run, `warm_up` before the loop goes live.

    Parameters
    ----------
    config : ControllerConfig, optional
        Paper defaults if omitted.
    arm : Arm, optional
        Used to linearise when `compute` is given ``x`` and ``u_prev``
        rather than ``model``.
    linalg : CycleLinearAlgebra, optional
        Share one between controllers (its own ``tol`` then applies, not
        ``config.riccati_tol``); loaded from ``directory`` otherwise.
    directory : path, optional
        Generated-code directory.
    backend : {"c", "python"}, optional
        ``"c"``: each cycle is one call into the generated C cycle
        (`robotmpc.control.cycle_c`), linearised at ``x``, ``u_prev``
        (needs ``arm``, a compiled `robotmpc.Arm`: the C linearises the
        arm's parameters itself) or on a given ``model``. Its library is
        built per arm (the paper's when ``arm`` is omitted) and layout
        (horizon, state bounds, policy, OSQP settings): ``make codegen``
        builds the paper's, `robotmpc.native.cycle_codegen.build_cycle` any other.
        When none is built for this arm and layout the controller warns
        (RuntimeWarning, with how to build it) and runs the Python pipeline,
        which gives the same answers; ``backend`` then reads ``"python"``.
        A stale, edited or foreign build is refused (GeneratedCodeError).
        Neither backend runs anything unbounded in a cycle: a Riccati or
        Stein solve that does not converge within its doubling steps is the
        model's InputError in both (the C's error code), the context's plan
        and warm start unchanged, and a closed loop stops there with that
        reason.
        ``"python"``: this pipeline, the readable reference.
        Omitted: ``"c"``, unless ``arm`` is a model of your own (not an
        `Arm`: its ``linearize`` is what you want called) or ``linalg`` is
        not a `CycleLinearAlgebra`; only the Python pipeline calls those.
    """

    name = "base"
    n_params = 0  # interpolation parameters
    clock_pays_gains = True  # deadline_clock pays for K_LQ (robotmpc.control.deadline); not the MPC peer

    def __init__(
        self,
        config: ControllerConfig | None = None,
        arm: Arm | None = None,
        linalg: CycleLinearAlgebra | None = None,
        directory: str | Path | None = None,
        backend: str | None = None,
    ):
        self.config = config if config is not None else ControllerConfig()
        if not isinstance(self.config, ControllerConfig):
            raise TypeError("config must be a ControllerConfig")
        self.nx, self.nu = self.config.nx, self.config.nu
        arm_nu = getattr(arm, "nu", None) if isinstance(arm, Arm) else None
        if arm_nu is not None and arm_nu != self.nu:
            raise InputError(
                "config",
                f"is for {self.nu} joints but the arm has {arm_nu} "
                "(ControllerConfig.for_robot(arm) sizes a configuration for it)",
            )
        if linalg is not None and getattr(linalg, "nx", self.nx) != self.nx:
            raise InputError("linalg", f"is for {linalg.nx} states, the configuration for {self.nx}")
        self._state_bound = state_bound(self.nu)
        self._deviation_bound = deviation_bound(self.nu)
        self.arm = arm
        dt = getattr(arm, "dt", None)  # the period a state-space model's dt must match (inputs.model_pair)
        self._period = float(dt) if isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0 else None
        self.backend, self._cycle = open_backend(self.name, self.config, arm, linalg, directory, backend)
        self.linalg = (
            linalg
            if linalg is not None
            else CycleLinearAlgebra(
                directory, tol=self.config.riccati_tol, build=getattr(arm, "build", "auto"), nx=self.nx, nu=self.nu
            )
        )
        # No scipy in the cycle: an unconverged generated solve is an error, as in C.
        self._no_fallback = {"fallback": False} if isinstance(self.linalg, CycleLinearAlgebra) else {}
        c = self.config
        self._R_ml = c.R * c.ml_factor
        self._u_max = c.u_max.tolist()
        N = c.horizon
        self._rows = self.nu * N + (self.nx * N if c.has_state_bounds else 0)
        if self.n_params:
            # Two OSQP instances, both set up once: a compact one with a few
            # row slots, used whenever the rows that can bind (see _finish)
            # fit in them -- on the paper scenarios at most 7 of 100 can --
            # and the full one for the rest. Same problem, far less work per
            # ADMM iteration and factorisation.
            self._slots = min(QP_ROW_SLOTS, self._rows)
            self._G_slots = np.zeros((self._slots, self.n_params))
            self._lo_slots = np.full(self._slots, -np.inf)
            self._hi_slots = np.full(self._slots, np.inf)
            self._qp_small = SimplexQP(self.n_params, self._slots, c.osqp)
            self._qp = SimplexQP(self.n_params, self._rows, c.osqp)
            self._active_qp = self._qp
            soft = c.policy is InfeasibilityPolicy.SOFT
            self._soft = SimplexQP(self.n_params, self._rows, c.osqp, soft_penalty=c.soft_penalty) if soft else None
            self._soft_small = (
                SimplexQP(self.n_params, self._slots, c.osqp, soft_penalty=c.soft_penalty) if soft else None
            )
        # Workspace reused every cycle.
        self._V = np.zeros((2 * self.nx, 3))
        self._lo = np.empty(self._rows)
        self._hi = np.empty(self._rows)
        self._c = np.empty(self._rows)
        self._G = np.empty((self._rows, max(self.n_params, 1)))
        # The pure candidates: LQ, ML (LM); LQ, tail, ML (LMT).
        self._vertices = {
            0: np.zeros((1, 0)),
            1: np.array([[0.0], [1.0]]),
            2: np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
        }[self.n_params]
        # The rollout policy's candidates (robotmpc.control.rollout): the vertices, then a 0.1 grid.
        self._grid = np.array(rollout_grid(self.n_params)) if self.n_params else None
        # Whether an OffsetFree wraps this controller: ``config.offset_free`` is the
        # wrapper's to apply (its disturbance observer), and a bare controller refuses it.
        self._observed = False
        # Each phase's cost when it last ran [ns] (robotmpc.control.deadline); reset keeps them.
        self._phase_ns = [0, 0, 0, 0, 0]
        self.reset()

    def check_settings_applied(self) -> None:
        """Refuse a configuration this controller would take and not apply.

        ``offset_free=True`` is applied by the `OffsetFree` wrapper (its
        disturbance observer), not by LQ, LM, LMT or the MPC alone: a bare
        controller given it would fly without offset-free tracking, as if it
        were False. `compute` and `robotmpc.sim.simulation.simulate` call this
        first.

        Raises
        ------
        robotmpc.model.contract.InputError
            Naming ``config``, with what to do instead.
        """
        if self.config.offset_free and not self._observed:
            cls = type(self).__name__
            raise InputError(
                "config",
                f"has offset_free=True, which {cls} alone does not apply (the disturbance observer is a "
                f"wrapper): use OffsetFree({cls}(config, arm=arm)), as a scenario file's offset_free does, "
                f"or set offset_free=False",
            )

    def reset(self) -> None:
        """Forget the previous plan (tail) and every QP solver's state before
        a new run (each OSQP instance is set up anew; in C, restored to its
        initial state), so that a reset controller is a fresh one, bit for
        bit, and a run does not depend on what came before it. With
        ``deadline_clock``, the phases' measured costs outlive it (they
        measure the machine: `robotmpc.control.deadline`)."""
        self._tail = None
        self._P_warm = None  # the last cycle's P_LQ, the next gain's warm start
        self._kept = None  # the last good cycle's (A, B, K_LQ, K_ML, w, z, QP plan): gains(), prediction()
        for qp in self._qp_instances():
            qp.rebuild()  # set up anew: a reset controller is a fresh one, bit for bit
        if getattr(self, "_cycle", None) is not None:
            self._cycle.reset()

    def _qp_instances(self):
        names = ("_qp_small", "_qp", "_soft_small", "_soft")
        return [q for q in (getattr(self, n, None) for n in names) if q is not None]

    def warm_up(self, attempts: int = 40) -> list[ControlStatus]:
        """Run the code paths once on a synthetic problem, then `reset`.

        The first cycle that needs the ML gain, P and the QP otherwise pays
        for page faults and cold caches in the generated code and OSQP's
        first solve (0.5-1 ms measured, against ~0.2 ms warm): call this
        before the loop goes live, as a real-time application would.

        The deviation is scaled up geometrically from tiny (the LQ plan
        feasible) until a cycle needs the QP and a second one carries a tail,
        then once more to an infeasible size.

        Parameters
        ----------
        attempts : int
            The most deviation sizes tried, from 1e-3 to 1e3 (geometrically).

        Returns
        -------
        list of ControlStatus
            The statuses of the warm-up cycles (for inspection).
        """
        c = self.config
        A, B = warm_up_model(self.nu)
        U = np.zeros((c.horizon, self.nu))
        X = np.zeros((c.horizon, self.nx)) if c.has_state_bounds else None
        seen = []
        constrained = 0
        for scale in np.geomspace(1e-3, 1e3, attempts):
            dx = np.minimum(scale, self._deviation_bound)  # inside the input contract
            r = self.compute(dx, U, model=(A, B), x_nominal=X)
            seen.append(r.status)
            if r.status is ControlStatus.OPTIMAL_CONSTRAINED:
                constrained += 1
                self.compute(dx, U, model=(A, B), x_nominal=X)  # again, with a tail
            if constrained >= 2:
                break
        seen.append(self.compute(self._deviation_bound.copy(), U, model=(A, B), x_nominal=X).status)
        self.reset()
        return seen

    # ------------------------------------------------------------------ inputs
    def _model(self, x, u_prev, model):
        nx, nu = self.nx, self.nu
        if model is not None:
            A, B = model_pair(model, nx, nu, self._period)
            return _vector("A", A, (nx, nx), MODEL_BOUND), _vector("B", B, (nx, nu), MODEL_BOUND)
        if self.arm is None:
            raise InputError(
                "model", "=(A, B) is needed, or construct the controller with an arm and give x and u_prev"
            )
        if x is None or u_prev is None:
            raise InputError("x", "and u_prev are needed to linearise (or give model=(A, B))")
        return self.arm.linearize(
            _vector("x", x, (nx,), self._state_bound), _vector("u_prev", u_prev, (nu,), TORQUE_BOUND)
        )

    def _bounds(self, u_nominal, x_nominal) -> None:
        """lo/hi of the horizon rows on du_i (and dx_i), before the offset."""
        c = self.config
        N, nx, nu = c.horizon, self.nx, self.nu
        if u_nominal is None:
            raise InputError("u_nominal", f"({N}, {nu}) is needed by {self.name.upper()}")
        U = _vector("u_nominal", u_nominal, (N, nu), TORQUE_BOUND)
        lo, hi = self._lo, self._hi
        np.subtract(-c.u_max, U, out=lo[: nu * N].reshape(N, nu))
        np.subtract(c.u_max, U, out=hi[: nu * N].reshape(N, nu))
        if c.has_state_bounds:
            if x_nominal is None:
                raise InputError("x_nominal", f"({N}, {nx}) is needed when state bounds are configured")
            # Rows i = 1..N: x_0 is the measured state, which no (alpha,
            # beta) can change, so a bound it already violates must not make
            # every plan infeasible.
            X = _vector("x_nominal", x_nominal, (N, nx), self._state_bound)
            np.subtract(c.x_min, X, out=lo[nu * N :].reshape(N, nx))
            np.subtract(c.x_max, X, out=hi[nu * N :].reshape(N, nx))

    # ----------------------------------------------------------------- runtime
    def compute(self, dx, u_nominal=None, *, x=None, u_prev=None, model=None, x_nominal=None) -> ControlResult:
        """One control cycle.

        Parameters
        ----------
        dx : array_like (nx,)
            State deviation ``x_k - x_N,k`` [rad, rad/s].
        u_nominal : array_like (N, nu)
            Nominal torques ``U_N,k .. U_N,k+N-1`` [N m] (N = config.horizon);
            the horizon constraints are ``|U_N,k+i + du_i| <= u_max``. LQ
            reads only its first row (for ``result.u``) and may be given None;
            a window given is checked whole. Always N rows: near the end of
            the plan, extend it past the end by repeating its last row (the
            end pose held; `robotmpc.sim.trajectory.nominal` samples a
            quintic past its end, and `robotmpc.sim.simulation.simulate`
            samples N steps past the run).
        x, u_prev : array_like (nx,), (nu,), optional
            Current state and last applied torque: the model is linearised
            there (needs ``arm``).
        model : (array_like (nx, nx), array_like (nx, nu)) or state-space model, optional
            The discrete model ``x+ = A x + B u`` to use instead (no
            linearisation): the pair ``(A, B)``, or anything with ``.A`` and
            ``.B``, such as a python-control ``StateSpace`` in discrete time
            (``control.ss(A, B, C, D, dt)``; C and D are not read). Refused
            (InputError naming ``model``): a continuous-time system
            (``dt = 0``), an unspecified timebase (``dt = None``), a
            sampling period other than the arm's ``dt`` (``dt = True``,
            discrete of unspecified period, is taken as the controller's).
        x_nominal : array_like (N, nx), optional
            Nominal states ``x_N,k+1 .. x_N,k+N`` (needed with state bounds,
            which apply to the predicted states x_1 .. x_N); N rows, as
            ``u_nominal``.

        Returns
        -------
        ControlResult
            The command of this cycle. Its gains and its predicted plan over
            the horizon: `gains` and `prediction`, asked for after the call.

        Raises
        ------
        robotmpc.model.contract.InputError
            A ValueError naming the argument: a wrong shape or kind (strings,
            bools, complex and object arrays are refused), NaN/inf, or a
            magnitude outside the contract's bounds (`robotmpc.model.contract`:
            ``|q| <= 3 pi`` rad, ``|dq| <= 50`` rad/s per state entry, twice that
            for ``dx``, torques <= 1e4 N m, model entries <= 1e6). A refused
            call changes nothing: the controller's next result, `gains` and
            `prediction` are as if it had not been made. A configuration with
            ``offset_free=True`` on a controller no `OffsetFree` wraps
            (InputError naming ``config``): the observer is the wrapper's.
        """
        self.check_settings_applied()
        if self._cycle is not None:  # the C checks every array given, whole (csrc/entry.c: check_window)
            return compute_c(
                self._cycle, self.arm, self.nx, self.nu, self._period, dx, u_nominal, x, u_prev, model, x_nominal
            )
        c = self.config
        if u_nominal is not None and self.name == "lq":
            # LQ reads only the first row, but a window it is handed is checked
            # whole, as LM, LMT and the MPC check theirs.
            u_nominal = _vector("u_nominal", u_nominal, (c.horizon, self.nu), TORQUE_BOUND)
        if x_nominal is not None and (self.name == "lq" or not c.has_state_bounds):
            # Not read (LQ, or no state bounds), but an input given is an input checked.
            x_nominal = _vector("x_nominal", x_nominal, (c.horizon, self.nx), self._state_bound)
        return self._with_command(self._compute_python(dx, u_nominal, x, u_prev, model, x_nominal), u_nominal)

    def _with_command(self, res: ControlResult, u_nominal) -> ControlResult:
        """``res`` of the Python pipeline with ``u``, the clipped total torque
        (on Python floats: numpy's clip costs microseconds for two numbers);
        the window was checked whole already. The C cycle clips its own."""
        if u_nominal is None:
            return res
        row = u_nominal[0].tolist() if type(u_nominal) is np.ndarray else [float(v) for v in u_nominal[0]]
        u = np.array([min(max(r + d, -m), m) for r, d, m in zip(row, res.du.tolist(), self._u_max)])
        object.__setattr__(res, "u", u)  # the result was made this call, not yet handed out
        return res

    def _compute_python(self, dx, u_nominal, x, u_prev, model, x_nominal) -> ControlResult:
        t0 = _clock()
        dx = _vector("dx", dx, (self.nx,), self._deviation_bound)
        A, B = self._model(x, u_prev, model)
        t1 = _clock()
        la, c = self.linalg, self.config
        if self.clock_pays_gains and late(c, t0, t1, self._phase_ns, EST_GAIN):
            return self._kept_gain(dx, A, B, model, t1 - t0)
        # Warm from the last cycle's P when that gives a certified gain, else
        # cold (as the C cycle, csrc/cycle.c: finish). A linear algebra of the
        # user's own without riccati_warm solves every cycle cold.
        warm_start = getattr(la, "riccati_warm", None)
        warm = warm_start(A, B, c.Q, c.R, self._P_warm) if warm_start and self._P_warm is not None else None
        if warm is not None:
            K_lq, P_lq, steps = warm
            path = "warm"
        else:
            K_lq, P_lq = la.riccati(A, B, c.Q, c.R, **self._no_fallback)
            path, steps = "cold", 0
        t2 = _clock()
        self._phase_ns[EST_GAIN] = t2 - t1
        res = self._finish(dx, A, B, K_lq, P_lq, u_nominal, x_nominal, (t0, t1, t2))
        # Kept once the cycle succeeds: a refused or failed one leaves the warm start as it was (as in C),
        # and the plan gains() and prediction() read (the caller's arrays copied, as they were).
        self._P_warm = P_lq
        if model is not None:
            A, B = A.copy(), B.copy()
        K_ml, w, z, qp = self._split
        self._kept = (A, B, K_lq, K_ml, w.copy() if w is dx else w, z, qp)
        res.__dict__.update(gains_path=path, newton_steps=steps)  # made this call, not yet handed out
        return res

    def _after(self, A, B, K_lq, w0) -> None:
        """Hook run with the chosen split (LMT stores its tail)."""

    def _finish(self, dx, A, B, K_lq, P_lq, u_nominal, x_nominal, ts) -> ControlResult:
        """The cycle after the LQ gain; sets ``self._split = (K_ML or None,
        w, z or None, the MPC peer's (du, dx) plan or None)``."""
        raise NotImplementedError
