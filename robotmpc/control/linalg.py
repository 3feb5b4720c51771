"""The controllers' per-cycle linear algebra, through the generated C.

`CycleLinearAlgebra` loads the ``linalg`` library built by ``make codegen``
(see `robotmpc.model.linalg_symbolic`) and exposes its functions over
preallocated buffers. Each answer is checked: a relative residual above the
configured tolerance (an unconverged doubling, e.g. a mode with a time
constant of minutes) or a non-finite value is refused. Called directly, the
solve then falls back to scipy, counted, never hidden; the controllers call
it without that fallback (their cycle runs nothing unbounded) and stop with
an error instead, as the C cycle does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.linalg as sla

from ..model.contract import InputError
from ..model.linalg_algorithms import DOUBLING_STEPS, GAIN_TOL, LYAPUNOV_MARGIN, NEWTON_STEPS, STEIN_EXIT
from ..native.locate import load_or_build
from ..native.model_codegen import build_linalg, linalg_parameters, linalg_prefix
from ..native.shared_object import NativeFunction


class CycleLinearAlgebra:
    """Riccati gains, two-mode cost matrix and horizon prediction.

    Parameters
    ----------
    directory : path, optional
        Generated-code directory (default as `robotmpc.Arm`).
    tol : float
        Largest accepted relative residual of a generated solution (its
        convergence indicator must also be below `CONVERGED`).
    build : {"auto", "never"}
        Build the library on first use when it is missing or stale (see
        `robotmpc.native.locate`), or refuse.
    nx, nu : int
        State and input sizes (the paper arm's by default); one library per size.

    Attributes
    ----------
    fallbacks : int
        Number of solves that fell back to scipy.
    """

    # Largest accepted convergence indicator (norm of the last doubled matrix).
    CONVERGED = 1e-12

    def __init__(
        self, directory: str | Path | None = None, tol: float = 1e-8, build: str = "auto", nx: int = 4, nu: int = 2
    ):
        prefix = linalg_prefix(nx, nu)
        params = linalg_parameters(nx, nu)
        lib, entry = load_or_build(
            prefix,
            "linalg",
            params,
            Path(directory) if directory is not None else None,
            build,
            lambda d, cc: build_linalg(directory=d, cc=cc, nx=nx, nu=nu),
            f"the controllers' linear algebra ({nx} states, {nu} inputs)",
        )
        self.nx, self.nu = nx, nu
        self._lib = lib  # keep the shared object alive
        self.block = params["prediction_block"]
        specs = entry["functions"]
        self._riccati = NativeFunction(lib, specs["riccati"], "riccati")
        self._cost = NativeFunction(lib, specs["cost_matrix"], "cost_matrix")
        self._pred = NativeFunction(lib, specs["prediction"], "prediction")
        self._lq_pred = NativeFunction(lib, specs["lq_prediction"], "lq_prediction")
        # The warm gains' pieces (linalg_symbolic.warm_functions)
        self._closed_loop = NativeFunction(lib, specs["closed_loop"], "closed_loop")
        self._gain = NativeFunction(lib, specs["gain"], "gain")
        self._certificate = NativeFunction(lib, specs["certificate"], "certificate")
        self.direct_stein = "stein_direct" in specs
        stein = "stein_direct" if self.direct_stein else "stein_step"
        self._stein = NativeFunction(lib, specs[stein], stein)
        self._buffers: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # per chained function
        self.tol = tol
        self.fallbacks = 0

    def riccati(self, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *, fallback: bool = True):
        """Stabilising DARE solution and gain for ``x+ = A x + B u``.

        Parameters
        ----------
        A : ndarray (nx, nx)
        B : ndarray (nx, nu)
            The discrete model.
        Q : ndarray (nx, nx)
        R : ndarray (nu, nu)
            Stage cost ``x'Qx + u'Ru``.
        fallback : bool
            Whether an unconverged or inaccurate generated solve falls back
            to scipy (counted in ``fallbacks``). The controllers pass False:
            their cycle runs nothing unbounded.

        Returns
        -------
        K : ndarray (nu, nx)
            ``u = -K x``.
        P : ndarray (nx, nx)
            Cost-to-go ``x' P x``.

        Both are fresh arrays (the caller keeps them across the cycle).

        Raises
        ------
        robotmpc.model.contract.InputError
            Without ``fallback``: the generated solve did not converge within
            its ``DOUBLING_STEPS`` or missed ``tol`` (`not_converged`; the C
            cycle's ``RMPC_ERR_RICCATI_NOT_CONVERGED``).
        """
        e = self._riccati
        ins = e.ins
        ins[0][...] = A
        ins[1][...] = B
        ins[2][...] = Q
        ins[3][...] = R
        try:
            e.call()
            res = e.outs[2]
            ok = res[0] <= self.tol and res[1] <= self.CONVERGED
        except FloatingPointError:
            ok = False
        if ok:
            return e.outs[0].copy(), e.outs[1].copy()
        if not fallback:
            raise not_converged("Riccati")
        self.fallbacks += 1
        return riccati_scipy(A, B, Q, R)

    def riccati_warm(self, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, P_prev: np.ndarray):
        """The LQ gain by Newton (Hewer) steps from a previous cost-to-go, or
        None when the cold solve (`riccati`) must take over.

        The same loop as the C cycle's (csrc/cycle.c, ``riccati_warm``), on
        the same generated pieces (`robotmpc.model.linalg_symbolic`): from
        ``K = gain(P_prev)``, each step solves K's Stein equation for its cost
        X (directly, or by doubling) and takes the next gain ``gain(X)``; once
        that moves less than ``GAIN_TOL`` relative (max-abs), it is returned
        with X after Lyapunov's inequality with X certifies that it
        stabilises (A, B) (`robotmpc.model.linalg_algorithms.certificate`).
        None when the certificate fails, a value is not finite, or
        ``NEWTON_STEPS`` run out.

        Parameters
        ----------
        A, B : ndarray (nx, nx), (nx, nu)
            The discrete model.
        Q, R : ndarray (nx, nx), (nu, nu)
            Stage cost weights.
        P_prev : ndarray (nx, nx)
            The previous cycle's cost-to-go ``P_LQ`` (any finite matrix is
            safe: an uncertified gain is never returned).

        Returns
        -------
        (K, P, steps) or None
            ``u = -K x`` (nu, nx), the cost-to-go of the gain before it (nx,
            nx; within the gain's accuracy of K's own) and the Newton steps
            taken. Fresh arrays.
        """
        g, cl, cert = self._gain, self._closed_loop, self._certificate
        try:
            g.ins[0][...], g.ins[1][...], g.ins[2][...], g.ins[3][...] = A, B, R, P_prev
            g.call()
            K = g.outs[0].copy()
            cl.ins[0][...], cl.ins[1][...], cl.ins[2][...], cl.ins[3][...] = A, B, Q, R
            for step in range(1, NEWTON_STEPS + 1):
                cl.ins[4][...] = K
                cl.call()
                X = self._stein_solve(cl.outs[0], cl.outs[1])
                if X is None:
                    return None
                g.ins[3][...] = X
                g.call()
                K_next = g.outs[0]
                if np.abs(K_next - K).max() <= GAIN_TOL * np.abs(K_next).max():
                    cert.ins[0][...], cert.ins[1][...], cert.ins[2][...], cert.ins[3][...] = A, B, K_next, X
                    cert.call()
                    pivots = cert.outs[0].ravel()
                    if not (pivots[0] > LYAPUNOV_MARGIN and pivots[1] > LYAPUNOV_MARGIN):
                        return None
                    return K_next.copy(), X, step
                K = K_next.copy()
        except (ValueError, FloatingPointError, RuntimeError):  # a generated call's nonzero code, as in C
            return None
        return None

    def _stein_solve(self, F: np.ndarray, C: np.ndarray) -> np.ndarray | None:
        """X of ``X = F'XF + C``, or None (as csrc/cycle.c's ``stein``: the
        doubling converges only for a Schur-stable F)."""
        st = self._stein
        if self.direct_stein:
            st.ins[0][...], st.ins[1][...] = F, C
            st.call()
            return st.outs[0].copy()
        X, M = C.copy(), F.copy()
        indicator = np.inf
        for _ in range(DOUBLING_STEPS):
            if indicator <= STEIN_EXIT:
                break
            st.ins[0][...], st.ins[1][...] = X, M
            st.call()
            X[...], M[...] = st.outs[0], st.outs[1]
            indicator = st.outs[2].item()
        return X if indicator <= STEIN_EXIT else None

    def cost_matrix(self, A, B, K_lq, K_ml, P_lq, Q, R, *, fallback: bool = True) -> np.ndarray:
        """(2 nx, 2 nx) ``P`` with ``J = [w; z]' P [w; z]`` for the two-mode prediction
        ``w+ = Phi_LQ w``, ``z+ = Phi_ML z``, ``du = -K_LQ w - K_ML z``, stage
        cost ``x'Qx + du'R du`` with ``x = w + z``.

        Parameters
        ----------
        A, B : ndarray (nx, nx), (nx, nu)
            The discrete model.
        K_lq, K_ml : ndarray (nu, nx)
            The two modes' gains.
        P_lq : ndarray (nx, nx)
            LQ's cost-to-go (the (w, w) block).
        Q, R : ndarray (nx, nx), (nu, nu)
            Stage cost weights.
        fallback : bool
            As `riccati`'s: False raises `not_converged`'s InputError (the C
            cycle's ``RMPC_ERR_STEIN_NOT_CONVERGED``) instead of calling scipy.
        """
        e = self._cost
        for i, v in enumerate((A, B, K_lq, K_ml, P_lq, Q, R)):
            e.ins[i][...] = v
        try:
            e.call()
            res = e.outs[1]  # rows: P12, P22; columns: residual, indicator
            ok = res[:, 0].max() <= self.tol and res[:, 1].max() <= self.CONVERGED
        except FloatingPointError:
            ok = False
        if ok:
            return e.outs[0].copy()
        if not fallback:
            raise not_converged("cost matrix's Stein")
        self.fallbacks += 1
        return cost_matrix_scipy(A, B, K_lq, K_ml, Q, R)

    def prediction(self, A, B, K_lq, K_ml, V: np.ndarray, horizon: int):
        """Predicted inputs and states of the splits in the columns of V.

        Parameters
        ----------
        A, B : ndarray (nx, nx), (nx, nu)
            The discrete model.
        K_lq, K_ml : ndarray (nu, nx)
            The two modes' gains.
        V : ndarray (2 nx, 3)
            Columns ``[w; z]``.
        horizon : int
            Steps N to predict (any N >= 1: blocks are chained).

        Returns
        -------
        DU : ndarray (nu N, 3)
            Rows ``2i, 2i+1``: ``du_i`` of each column.
        DX : ndarray (nx N, 3)
            Rows ``4i..4i+3``: ``x_i`` (deviation) of each column.

        Views of internal buffers, valid until the next call.
        """
        return self._chain(self._pred, (A, B, K_lq, K_ml, V), horizon)

    def lq_prediction(self, A, B, K_lq, w, horizon: int):
        """Predicted inputs ``-K_LQ Phi_LQ^i w`` (2N,) and states
        ``Phi_LQ^i w`` (4N,) of the LQ plan; views valid until the next call.

        Parameters
        ----------
        A, B : ndarray (nx, nx), (nx, nu)
            The discrete model.
        K_lq : ndarray (nu, nx)
            LQ's gain.
        w : ndarray (nx,)
            The initial state deviation.
        horizon : int
            Steps N.
        """
        return self._chain(self._lq_pred, (A, B, K_lq, w), horizon)

    def _chain(self, e: NativeFunction, inputs, horizon: int):
        """Run a block prediction ``ceil(horizon / block)`` times, feeding its
        end state (third output) back as its last input, and return the first
        ``horizon`` steps of the stacked inputs (2 rows a step) and states (4)."""
        L = self.block
        n_blocks = -(-horizon // L)
        nu, nx = self.nu, self.nx
        DU, DX = self._buffers.get(e.name, (None, None))
        if DU is None or DU.shape[0] < nu * L * n_blocks:
            DU = np.empty((nu * L * n_blocks,) + e.outs[0].shape[1:])
            DX = np.empty((nx * L * n_blocks,) + e.outs[1].shape[1:])
            self._buffers[e.name] = (DU, DX)
        for i, v in enumerate(inputs):
            e.ins[i][...] = v
        for b in range(n_blocks):
            e.call()
            DU[nu * L * b : nu * L * (b + 1)] = e.outs[0]
            DX[nx * L * b : nx * L * (b + 1)] = e.outs[1]
            e.ins[-1][...] = e.outs[2]
        return DU[: nu * horizon], DX[: nx * horizon]


def riccati_scipy(A, B, Q, R):
    """scipy's DARE solution and gain (the oracle, and the slow fallback).

    Parameters
    ----------
    A, B : ndarray (nx, nx), (nx, nu)
        The discrete model.
    Q, R : ndarray (nx, nx), (nu, nu)
        Stage cost weights.

    Returns
    -------
    K : ndarray (nu, nx)
    P : ndarray (nx, nx)

    Raises
    ------
    robotmpc.model.contract.InputError
        Naming ``model``: the pair has no finite stabilising solution (it is
        not stabilisable, or too ill-conditioned for these weights). scipy's
        own LinAlgError or ValueError names no argument.
    """
    try:
        P = sla.solve_discrete_are(A, B, Q, R)
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise _unsolvable(exc) from None
    if not (np.isfinite(P).all() and np.isfinite(K).all()):
        raise _unsolvable("a non-finite solution")
    return K, P


def not_converged(solver: str) -> InputError:
    """The contract's error for a model whose bounded doubling solve does not
    converge (both backends raise it, no scipy in the cycle).

    Parameters
    ----------
    solver : str
        Which solve: ``"Riccati"`` or ``"cost matrix's Stein"``.
    """
    return _unsolvable(
        f"the {solver} solver did not converge in its {DOUBLING_STEPS} doubling steps (a mode that is not "
        f"stabilisable, or slower than a closed-loop time constant of about six minutes)"
    )


def _unsolvable(why) -> InputError:
    return InputError(
        "model",
        f"(A, B) has no finite stabilising Riccati solution for the configured weights "
        f"(is the pair stabilisable?): {why}",
    )


def cost_matrix_scipy(A, B, K_lq, K_ml, Q, R):
    """The two-mode cost matrix by scipy's discrete Lyapunov solver on the
    8-state block system (the oracle, and the slow fallback)."""
    n = A.shape[0]
    Phi = np.block([[A - B @ K_lq, np.zeros((n, n))], [np.zeros((n, n)), A - B @ K_ml]])
    Cx = np.hstack([np.eye(n), np.eye(n)])
    Cu = np.hstack([-K_lq, -K_ml])
    stage = Cx.T @ Q @ Cx + Cu.T @ R @ Cu
    try:
        P = sla.solve_discrete_lyapunov(Phi.T, stage)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise _unsolvable(exc) from None
    if not np.isfinite(P).all():
        raise _unsolvable("a non-finite cost matrix")
    return 0.5 * (P + P.T)
