"""Offset-free tracking: a torque-disturbance observer around any controller.

A constant model error (a payload, a wrong link mass) leaves LQ, LM and LMT
with a steady tracking error: they have no integral action. `OffsetFree`
adds it the way offset-free MPC does (Pannocchia & Rawlings, "Disturbance
models for offset-free model-predictive control", AIChE J. 49 (2003);
Maeder, Borrelli & Morari, "Linear offset-free model predictive control",
Automatica 45 (2009)): the model is augmented with a constant input
(torque) disturbance,

    x_{k+1} = F(x_k, u_k + d_k),    d_{k+1} = d_k,

with F the controller's discrete model (`Arm.step`), the disturbance is
estimated, and the controller works on the model with that torque fed
forward.

The observer
------------
The state is measured, so the state estimate is deadbeat (it is the
measurement) and only the disturbance is filtered. Each period, with the
torque that was *applied* over the last period (``u_prev`` as the closed
loop passes it: already clipped),

    r   = x_k - F(x_{k-1}, u_{k-1} + d)          (innovation, 4)
    d  <- d + gain * B^+ r                        B = dF/du at (x_{k-1}, u_{k-1} + d)
    d  <- clip(d, -u_max, u_max)

with ``B^+ = (B'B)^-1 B'`` the least-squares pseudo-inverse (2x4, B has full
column rank: the mass matrix is invertible). For a constant true offset and
an exact model, ``r = B (d_true - d) + O(|d_true - d|^2)``, so the estimation
error ``e = d - d_true`` obeys ``e_{k+1} = (1 - gain) e_k``: a pole at
``1 - gain`` per period T, a time constant ``-T / ln(1 - gain) ~ T / gain``,
independent of the controller, the trajectory and the pose. The default
gain 0.07 (`ControllerConfig.observer_gain`) puts the pole at 0.93: a time
constant of 0.138 s (~14 periods), a bandwidth of 7.3 rad/s (1.2 Hz), 95 %
of a step in 41 periods (0.41 s).

Measurement noise. With white noise ``n_k`` (covariance S) on the measured
state, ``r`` carries ``n_k - A n_{k-1}`` (the noise enters both ends of the
innovation, A = dF/dx), so ``e_k = a e_{k-1} + g B^+ (n_k - A n_{k-1})``,
``a = 1 - g``, whose stationary covariance is

    g^2 [ B^+ S B^+'  +  B^+ (a I - A) S (a I - A)' B^+' / (1 - a^2) ],

for A ~ I about ``2 g^2 / (2 - g) * B^+ S B^+'``: smaller, by ``sqrt(2 g)``
in standard deviation (0.37 at g = 0.07), than the figure
``sqrt(g / (2 - g)) * sqrt(diag(B^+ S B^+'))`` of a white innovation. The
closed loop does not enter (the applied torque is known), so this holds
under any controller. Held at the paper trajectory's start with 0.01 rad/s
of noise on both velocities, g = 0.07: 0.156 / 0.048 N m by the formula,
0.158 / 0.049 N m measured (the white-innovation figure: 0.418 / 0.130);
0.2 % and 0.3 % of the torque limits, and the tracking error is unchanged.

Choosing the gain (measured; tests/test_offset_free.py holds the numbers
for the default). Every gain measured, 0.05 to 0.2, removes the steady error
of a 1 kg payload on the paper trajectory (0.094 rad without; 1.2e-4 rad at
0.05, 7e-5 at 0.07, 3e-5 at 0.1) and keeps the noise negligible
(0.11 / 0.23 / 0.47 N m on joint 1 at 0.05 / 0.1 / 0.2). What bounds it is
the paper's own disturbance: its state kicks (0.32 rad/s per period for
0.2 s) are, to this observer, a torque of up to ~80 N m, which it learns
and then unlearns after the window, at its own pace. Turned on in the
paper's late scenarios (LM, LMT, nominal plant), g = 0.1 and 0.2 make them
an excursion (1.035 and 1.64 rad) and g = 0.02 to 0.04 leave them not settled
1 s after the window; 0.05 to 0.08 keep them stable (largest error 0.665 /
0.729 / 0.798 / 0.875 rad, error 1 s after the window 0.016 / 0.010 /
0.006 / 0.004 rad). 0.07 sits inside that band with margin on both sides
(20 % to the 1 rad bound, 3x to the 0.02 rad settle bound). The LQ late
scenario (the paper's LQ failure: an excursion) diverges with the option for
0.03 to 0.1; the early scenarios stay stable at every gain measured (LQ's
largest error grows from 0.45 to 0.80 rad at 0.07, LM's and LMT's shrink
from 0.38 to 0.27 rad). The paper's reproduction runs without the option.

Anti-windup
-----------
The update uses the torque the actuator really applied (``u_prev``, clipped
by the loop), so a saturating actuator does not corrupt the estimate: the
innovation only ever sees what the model could not explain with the torque
that acted. Pass the applied torque, not the command: a command beyond the
limits would be read as a torque deficit and the estimate would wind up.
On top of that the estimate is clamped to the actuator range,
``|d_i| <= u_max_i``: an offset the actuators could not cancel even at zero
nominal torque is no model error worth feeding forward, so a transient the
model cannot explain (a collision, the paper's state kicks, a sensor
glitch) cannot push the feedforward, or the inner controller's shifted
constraints ``|U_N - d + du| <= u_max``, beyond what the actuators can do.
Clamping is a projection onto a box that contains every such cancellable
offset (a 1 kg payload's is 6.8 / 4.2 N m at the plan's end pose), so it
never moves the estimate away from it; a true offset beyond ``u_max`` is
under-compensated (then no controller could track the plan everywhere).

The observer assumes the applied torque acts over the period it was applied;
an actuation delay (`PlantSpec.delay_periods`) breaks that during transients
(the steady state, where the torque is constant, is still offset-free).

The wrapped controller
----------------------
Each cycle `OffsetFree.compute` updates the estimate (not on the first
cycle after `reset`: there is no previous measurement), then calls the inner
controller (LQ, LM, LMT or the MPC peer) with

* the horizon's nominal torques shifted by ``-d``: the interpolation then
  enforces ``|U_N - d + du| <= u_max``, the true limits on the command;
* the model linearised at ``(x, u_prev + d)``, the torque the augmented
  model believes acted;

and returns the inner result with ``du - d`` (the loop adds U_N: the command
is ``U_N - d + du``) and ``torque_offset = d``. Its phase times include the
observer's update in ``model``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model.contract import TORQUE_BOUND, state_bound
from ..native.arm import Arm
from .base import Controller, _clock, _vector
from .result import ControlResult, ControlStatus


class OffsetFree:
    """A controller with offset-free tracking (see module docstring).

    Same interface as a `Controller`: ``config``, ``name``, ``reset()``,
    ``compute(...)``, ``warm_up()``.

    Parameters
    ----------
    inner : Controller
        LQ, LM, LMT or the MPC peer; its ``config.observer_gain`` and
        ``config.u_max`` configure the observer.
    arm : Arm, optional
        The controller's model F (defaults to ``inner.arm``).

    Attributes
    ----------
    inner : Controller
    arm : Arm
    gain : float
    torque_offset : ndarray (nu,)
        The current estimate d [N m] (a copy).
    """

    def __init__(self, inner: Controller, arm: Arm | None = None):
        if not isinstance(inner, Controller):
            raise TypeError("inner must be a Controller (LQ, LM, LMT or MPC)")
        self.inner = inner
        self.arm = arm if arm is not None else inner.arm
        if self.arm is None:
            raise ValueError("offset-free tracking needs the controller's arm (its discrete model F)")
        inner._observed = True  # its config's offset_free is applied here (Controller.compute)
        self.config = inner.config
        self.gain = self.config.observer_gain
        self.name = f"{inner.name}+offset-free"
        self._u_max = self.config.u_max
        self.nx, self.nu = inner.nx, inner.nu
        self._state_bound = state_bound(self.nu)
        self._A = np.empty((self.nx, self.nx))
        self._B = np.empty((self.nx, self.nu))
        self._pred = np.empty(self.nx)
        self.reset()

    @property
    def linalg(self):
        return self.inner.linalg

    @property
    def torque_offset(self) -> np.ndarray:
        return self._d.copy()

    def gains(self):
        """The inner controller's gains of its last successful cycle
        (`robotmpc.control.base.Controller.gains`).

        Returns
        -------
        robotmpc.control.Gains
        """
        return self.inner.gains()

    def prediction(self):
        """The inner controller's plan of its last successful cycle
        (`robotmpc.control.base.Controller.prediction`), its torques against
        the unshifted U_N as ``result.du`` is: ``du[i]`` contains ``-d``, the
        offset of that cycle held over the horizon.

        Returns
        -------
        robotmpc.control.Prediction
        """
        plan = self.inner.prediction()
        return dataclasses.replace(plan, du=plan.du - self._d)

    def reset(self) -> None:
        """Before a new run: forget the estimate (d = 0) and the last
        measurement, and reset the inner controller."""
        self._d = np.zeros(self.nu)
        self._x_last: np.ndarray | None = None
        self.inner.reset()

    def warm_up(self, attempts: int = 40) -> list[ControlStatus]:
        """The inner controller's `Controller.warm_up` (which resets it);
        the observer is reset too.

        Parameters
        ----------
        attempts : int
            As `Controller.warm_up`.
        """
        seen = self.inner.warm_up(attempts)
        self.reset()
        return seen

    def _estimate(self, x_prev: np.ndarray, u_applied: np.ndarray, x: np.ndarray) -> np.ndarray:
        """One observer step, not stored: ``clip(d + gain B^+ (x - F(x_prev, u + d)))``."""
        v = u_applied + self._d
        pred = self.arm.step(x_prev, v, out=self._pred)
        B = self.arm.linearize(x_prev, v, out=(self._A, self._B))[1]
        Bt = B.T
        if self.nu != 2:
            # B^+ r for any number of joints: B'B is symmetric positive definite.
            step = np.linalg.solve(Bt @ B, Bt @ (x - pred))
            return np.clip(self._d + self.gain * step, -self._u_max, self._u_max)
        # B^+ r = (B'B)^-1 B' r, the 2x2 normal equations solved in closed
        # form (B'B is symmetric positive definite; on Python floats: numpy's
        # solve costs ~10 us for this, the update as a whole is on every cycle).
        (g00, g01), (_, g11) = (Bt @ B).tolist()
        b0, b1 = (Bt @ (x - pred)).tolist()
        det = g00 * g11 - g01 * g01
        k = self.gain / det
        (m0, m1), (d0, d1) = self._u_max.tolist(), self._d.tolist()
        d0 += k * (g11 * b0 - g01 * b1)
        d1 += k * (g00 * b1 - g01 * b0)
        return np.array([min(max(d0, -m0), m0), min(max(d1, -m1), m1)])

    def compute(self, dx, u_nominal=None, *, x=None, u_prev=None, model=None, x_nominal=None) -> ControlResult:
        """One control cycle with the offset fed forward.

        Parameters
        ----------
        dx, u_nominal, x, u_prev, model, x_nominal
            As `Controller.compute`.

        Notes
        -----
        ``u_prev`` must be the
        torque actually applied over the last period (after clipping). The
        estimate is updated from (previous ``x``, ``u_prev``, ``x``) when both
        ``x`` and ``u_prev`` are given (a cycle without them, e.g. with only
        ``model``, leaves the estimate and breaks the chain: the next cycle
        does not update).

        Returns
        -------
        ControlResult
            The inner controller's, with ``du`` (against the unshifted U_N)
            containing ``-d`` and ``torque_offset = d``.

        Raises
        ------
        robotmpc.model.contract.InputError
            As `Controller.compute`; ``x`` and ``u_prev`` are checked against
            the contract before the observer reads them. A refused call
            changes nothing: neither the estimate, nor the stored
            measurement, nor the inner controller.
        """
        t0 = _clock()
        # A call that raises changes no state: every input is checked, and the
        # new estimate computed, before anything is stored; the estimate and
        # the measurement are stored only once the inner controller has
        # accepted the cycle.
        chained = x is not None and u_prev is not None
        d = self._d
        if chained:
            x = _vector("x", x, (self.nx,), self._state_bound)
            u_prev = _vector("u_prev", u_prev, (self.nu,), TORQUE_BOUND)
            if self._x_last is not None:
                d = self._estimate(self._x_last, u_prev, x)
            u_lin = u_prev + d
        else:
            u_lin = u_prev
        d = d.copy()
        if u_nominal is not None:
            u_nominal = _vector("u_nominal", u_nominal, (self.config.horizon, self.nu), TORQUE_BOUND) - d
        t1 = _clock()
        res = self.inner.compute(dx, u_nominal, x=x, u_prev=u_lin, model=model, x_nominal=x_nominal)
        self._d = d
        self._x_last = x.copy() if chained else None
        times = dataclasses.replace(res.times, model=res.times.model + (t1 - t0))
        return dataclasses.replace(res, du=res.du - d, torque_offset=d.copy(), times=times)
