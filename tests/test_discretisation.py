"""The prediction model's RK4 substeps against the exact flow of the dynamics.

The oracle is independent of CasADi and of RK4: pinocchio's ABA and its
analytical derivatives (`computeABADerivatives`) in scipy's DOP853, which
integrates the state and its sensitivity to (x0, u) together over one period
at rtol = atol = 1e-12 (the variational equation). Against it:

- the 64-substep reference that `fewest_substeps` measures against is exact
  to far below the tolerance;
- each bundled robot's own substep count, through the compiled model that
  runs in the cycle, is within `DISCRETISATION_TOL`, and the candidate below
  it is not (so it is the fewest);
- a model built with too few substeps warns and its manifest records an
  error that matches the oracle's.
"""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

pin = pytest.importorskip("pinocchio")

from test_robots import ORIGINAL, _pin_model, _pin_q  # noqa: E402

from robotmpc import robots  # noqa: E402
from robotmpc.model import discretisation as d  # noqa: E402
from robotmpc.native.arm import Arm  # noqa: E402

NAMES = ("panda", "ur5", "paper")


def _pinocchio(name):
    robot = robots.describe(name)
    entry = robots.BUNDLED[name]
    model = _pin_model(ORIGINAL[name], robot.joint_names, dict(entry.locked))
    assert model.nv == robot.nq
    return robot, model


def _exact_jacobians(model, dt: float, x: np.ndarray, u: np.ndarray):
    """(A, B) of the exact flow over ``dt`` with u held, in robotmpc's interleaved state. The
    integrated positions are joint angles (a continuous joint's pinocchio configuration is
    their cosine and sine), so derivatives along the tangent are derivatives in them."""
    data = model.createData()
    n = model.nv
    nz = 2 * n

    def rhs(_, y):
        q, v = y[:n], y[n:nz]
        S = y[nz:].reshape(nz, nz + n)
        pin.computeABADerivatives(model, data, _pin_q(model, q), v, u)
        minv = np.triu(data.Minv) + np.triu(data.Minv, 1).T
        J = np.zeros((nz, nz))
        J[:n, n:] = np.eye(n)
        J[n:, :n], J[n:, n:] = data.ddq_dq, data.ddq_dv
        dS = J @ S
        dS[n:, nz:] += minv
        return np.concatenate([v, data.ddq, dS.ravel()])

    q0, v0 = x[0::2], x[1::2]
    S0 = np.hstack([np.eye(nz), np.zeros((nz, n))])
    sol = solve_ivp(rhs, (0.0, dt), np.concatenate([q0, v0, S0.ravel()]), method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success
    S = sol.y[nz:, -1].reshape(nz, nz + n)
    # [q; v] -> interleaved [q1, v1, ...]: position i of the interleaved state is row perm[i] of [q; v].
    perm = np.array([k for i in range(n) for k in (i, n + i)])
    return S[np.ix_(perm, perm)], S[perm, nz:]


@pytest.fixture(scope="module")
def exact():
    """Per robot: its default sample points and the exact (A, B) at each."""
    out = {}
    for name in NAMES:
        robot, model = _pinocchio(name)
        x, u = d.sample_points(robot)
        AB = [_exact_jacobians(model, robot.dt, xk, uk) for xk, uk in zip(x, u)]
        out[name] = (robot, x, u, np.array([a for a, _ in AB]), np.array([b for _, b in AB]))
    return out


def _errors(A, B, A_exact, B_exact):
    """Worst relative errors of (A - I) and of B, written apart from `discretisation.relative_errors`."""
    worst_a = worst_b = 0.0
    for a, b, ae, be in zip(A, B, A_exact, B_exact):
        worst_a = max(worst_a, np.max(np.abs(a - ae)) / np.max(np.abs(ae - np.eye(len(ae)))))
        worst_b = max(worst_b, np.max(np.abs(b - be)) / np.max(np.abs(be)))
    return worst_a, worst_b


@pytest.mark.parametrize("name", NAMES)
def test_the_reference_is_the_exact_flow_far_below_the_tolerance(exact, name):
    robot, x, u, A_exact, B_exact = exact[name]
    A, B = d.jacobians(robot, d.REFERENCE_SUBSTEPS, x, u)
    assert max(_errors(A, B, A_exact, B_exact)) <= 1e-3 * d.DISCRETISATION_TOL


@pytest.mark.parametrize("name", NAMES)
def test_each_bundled_robot_runs_the_fewest_substeps_within_the_tolerance(exact, name):
    """The compiled model (what the cycle linearises) is within the tolerance of the exact flow;
    the next candidate down is not, and `fewest_substeps` agrees."""
    robot, x, u, A_exact, B_exact = exact[name]
    assert robot.substeps == robots.BUNDLED[name].substeps
    arm = robots.load(name)
    compiled = [arm.linearize(xk, uk) for xk, uk in zip(x, u)]
    A = np.array([a for a, _ in compiled])
    B = np.array([b for _, b in compiled])
    assert max(_errors(A, B, A_exact, B_exact)) <= d.DISCRETISATION_TOL
    below = d.CANDIDATES.index(robot.substeps) - 1
    if below >= 0:
        A, B = d.jacobians(robot, d.CANDIDATES[below], x, u)
        assert max(_errors(A, B, A_exact, B_exact)) > d.DISCRETISATION_TOL
    assert d.fewest_substeps(robot) == robot.substeps


def test_a_build_with_too_few_substeps_warns_and_records_the_oracles_error(tmp_path, exact):
    robot, x, u, A_exact, B_exact = exact["paper"]
    coarse = dataclasses.replace(robot, substeps=2)
    with pytest.warns(RuntimeWarning, match=r"2 substeps .* above the tolerance 0\.0001: substeps=8 is within it"):
        arm = Arm(coarse, directory=tmp_path)
    record = arm.manifest_entry["discretisation"]
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["libraries"][arm.prefix]["discretisation"] == record
    assert record["substeps"] == 2 and record["tolerance"] == d.DISCRETISATION_TOL
    compiled = [arm.linearize(xk, uk) for xk, uk in zip(x, u)]
    oracle = _errors(np.array([a for a, _ in compiled]), np.array([b for _, b in compiled]), A_exact, B_exact)
    np.testing.assert_allclose([record["error_A"], record["error_B"]], oracle, rtol=1e-3)
    assert record["error_A"] > d.DISCRETISATION_TOL

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fine = Arm(robot, directory=tmp_path)
    assert fine.manifest_entry["discretisation"]["error_A"] <= d.DISCRETISATION_TOL


def test_no_substep_count_fits_a_period_far_too_long():
    robot = dataclasses.replace(robots.describe("paper"), dt=2.0)
    with pytest.raises(ValueError, match=r"even 32 RK4 substeps over dt = 2 s .* shorten the period"):
        d.fewest_substeps(robot)


def test_the_sample_points_fill_the_robots_box():
    """Positions, velocities and efforts reach across their limits, seeded."""
    robot = robots.describe("panda")
    x, u = d.sample_points(robot, count=400)
    lo, hi = robot.position_limits
    for values, low, high in ((x[:, 0::2], lo, hi), (x[:, 1::2], -robot.velocity_limits, robot.velocity_limits)):
        assert np.all(values >= low) and np.all(values <= high)
        span = (values.max(axis=0) - values.min(axis=0)) / (high - low)
        assert np.all(span > 0.9)
    assert np.all(np.abs(u) <= robot.effort_limits) and np.all(np.abs(u).max(axis=0) > 0.9 * robot.effort_limits)
    np.testing.assert_array_equal(d.sample_points(robot, count=400)[0], x)


def test_a_build_no_substep_count_fits_warns_to_shorten_the_period(tmp_path):
    """At a 2 s period the paper arm's RK4 blows up at 8 substeps: its error is NaN, which must
    warn (NaN > tol is false) and be recorded as no number (the manifest is strict JSON)."""
    robot = dataclasses.replace(robots.describe("paper"), dt=2.0)
    match = r"above the tolerance 0\.0001: even 32 substeps leave .*: shorten the period"
    with pytest.warns(RuntimeWarning, match=match):
        arm = Arm(robot, directory=tmp_path)
    record = arm.manifest_entry["discretisation"]
    assert record["error_A"] is None and record["error_B"] is None
    assert "NaN" not in (tmp_path / "manifest.json").read_text()


@pytest.mark.parametrize("name", ("panda", "ur5"))
def test_a_urdf_read_with_auto_substeps_takes_the_fewest_the_exact_flow_allows(exact, name):
    """``substeps="auto"`` on example-robot-data's own file: the fewest candidate whose (A, B) the
    exact flow (pinocchio's ABA derivatives in DOP853) puts within the tolerance; and the bench's
    runs made for a URDF (`bench_scenarios`) fly that model."""
    from robotmpc.experiments.robot_option import bench_scenarios
    from robotmpc.model.urdf import read_urdf

    robot, x, u, A_exact, B_exact = exact[name]
    fits = [
        s for s in d.CANDIDATES if max(_errors(*d.jacobians(robot, s, x, u), A_exact, B_exact)) <= d.DISCRETISATION_TOL
    ]
    joints, locked = list(robot.joint_names), dict(robots.BUNDLED[name].locked)
    auto = read_urdf(ORIGINAL[name], joints, locked=locked, substeps="auto")
    assert auto.substeps == fits[0]
    assert read_urdf(ORIGINAL[name], joints, locked=locked).substeps == 8  # an int stays what it was
    table = {"urdf": str(ORIGINAL[name]), "joints": joints, **({"locked": locked} if locked else {})}
    assert {s.arm.substeps for s in bench_scenarios(table)} == {fits[0]}
