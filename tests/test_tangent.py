"""A robot's linearisation in C (csrc/tangent.c) against CasADi's description of it.

The oracle is the RK4 tangent of `robotmpc.model.integrators` on the robot's
stage function, evaluated by CasADi's own virtual machine (no generated C:
`robotmpc.model.discretisation.jacobians`). The C replays its expressions in
the same order, so the compiled (A, B) are the same bits at seeded points of
each bundled robot's box. Then what it must refuse: a stage function whose
velocity rows are not the unit rows it skips (at build time), a non-finite
input (code 1) and a result that is not finite (code 2).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robotmpc import robots
from robotmpc.model import discretisation as d
from robotmpc.native.kernels import tangent_kernel


@pytest.mark.parametrize("name", ["panda", "ur5", "paper"])
def test_the_compiled_linearisation_is_casadis_tangent_bit_for_bit(name):
    robot = robots.describe(name)
    arm = robots.load(name)
    assert any(s.endswith("_tangent.c") for s in arm.manifest_entry["sources"])  # the kernel is what runs
    x, u = d.sample_points(robot, count=40, seed=11)
    A_ref, B_ref = d.jacobians(robot, robot.substeps, x, u)
    for k in range(len(x)):
        A, B = arm.linearize(x[k], u[k])
        np.testing.assert_array_equal(A, A_ref[k])
        np.testing.assert_array_equal(B, B_ref[k])


def test_a_stage_function_without_unit_velocity_rows_is_refused_at_build():
    """tangent.c copies the velocity rows instead of multiplying them: a description whose
    df/dx row of q_i' is not the unit row (or whose df/du row is not empty) must not build."""
    robot = robots.describe("paper")
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    for xdot in (
        ca.vertcat(2 * x[1], u[0] - x[0], x[3], u[1] - x[2]),  # q1' = 2 dq1
        ca.vertcat(x[1] + u[0], u[0] - x[0], x[3], u[1] - x[2]),  # q1' moved by the torque
        ca.vertcat(x[1], u[0] - x[0], x[3] + x[0], u[1] - x[2]),  # q2' moved by q1
    ):
        fj = ca.Function("fj", [x, u], [xdot, ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
        with pytest.raises(ValueError, match="is not the unit row|is not empty"):
            tangent_kernel(robot, fj)
    good = ca.vertcat(x[1], u[0] - x[0] * x[2], x[3], u[1] - x[2])
    fj = ca.Function("fj", [x, u], [good, ca.jacobian(good, x), ca.jacobian(good, u)])
    assert tangent_kernel(robot, fj).names == ("linearize",)


def test_the_linearisation_refuses_a_non_finite_input_and_result():
    """The C's own checks, past the Python contract: NaN or inf in x or u is code 1 with the
    outputs untouched; a state that overflows the dynamics is code 2."""
    arm = robots.load("panda")
    fn = arm._lin
    x, u = d.sample_points(robots.describe("panda"), count=1, seed=2)
    for i, bad in ((0, np.nan), (1, np.inf), (0, -np.inf)):
        fn.ins[0][...], fn.ins[1][...] = x[0], u[0]
        fn.ins[i].reshape(-1)[-1] = bad
        for o in fn.outs:
            o[...] = 7.0
        with pytest.raises(ValueError, match="input contains NaN or inf"):
            fn.call()
        assert all(np.all(o == 7.0) for o in fn.outs)
    fn.ins[0][...], fn.ins[1][...] = x[0], u[0]
    fn.ins[0][1::2] = 1e200  # velocities far past anything finite in the Coriolis terms
    with pytest.raises(FloatingPointError):
        fn.call()
