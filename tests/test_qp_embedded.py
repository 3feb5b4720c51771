"""The interpolation QP on OSQP's embedded C against the Python OSQP it came from.

`robotmpc.native.qp_codegen` turns the controllers' `SimplexQP` instances into
OSQP's embedded C (plus a polish step, which embedded OSQP lacks, redone as
OSQP does it); `EmbeddedSimplexQP` runs it. Here both solvers get the same
seeded random LM and LMT problems in the same warm-started sequence (cold
starts in between), and must agree on status, iteration count and point;
the optimal points are checked against the exact active-set oracle.
Observed on this machine: every status, iteration count and point is
bitwise identical (the asserted tolerance is 1e-9), polished points match
the oracle to ~1e-15, unpolished ones (no active set) to ~1e-5.

The comparisons use the libraries `make codegen` builds into generated/; the
guards of a QP library are tested in tests/test_qp_embedded_guards.py.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import osqp
import pytest

from robotmpc.control import LM, LMT, ControllerConfig, InfeasibilityPolicy
from robotmpc.control.qp_embedded import QPLibrary
from robotmpc.native.manifest import default_directory, read_manifest
from robotmpc.native.qp_describe import qp_instances, qp_prefix
from robotmpc.problem.qp import RHO0

try:
    from tests.oracles.qp_exact import solve_qp_exact
except ImportError:  # tests/ itself on sys.path
    from oracles.qp_exact import solve_qp_exact

Status = osqp.SolverStatus
HARD = ControllerConfig()
SOFT = ControllerConfig(policy=InfeasibilityPolicy.SOFT)
TOL = 1e-9
OSQP_NAN = float(0x7FC00000)  # what OSQP 1.x writes for "no solution" (osqp_api_constants.h)


def fresh_library(config, n, directory) -> QPLibrary:
    """The library `make codegen` built for (config, n), copied with its
    manifest entry into ``directory`` and loaded from there: a shared object
    at a new path has fresh C globals, so its workspaces are exactly as
    generated (as a newly set-up SimplexQP is), whatever other tests did."""
    src = default_directory()
    built = read_manifest(src)
    prefix = qp_prefix(config, n)
    assert prefix in built["libraries"], "QP library not built: run `make codegen`"
    entry = built["libraries"][prefix]
    for name in [*entry["sources"], entry["library"]]:
        (directory / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src / name, directory / name)
    (directory / "manifest.json").write_text(json.dumps({"schema": built["schema"], "libraries": {prefix: entry}}))
    return QPLibrary(config, n, directory)


@pytest.fixture
def libs(tmp_path):
    """libs(soft, n) -> a fresh QPLibrary of the default (or SOFT) config."""
    made = {}

    def get(soft, n):
        if (soft, n) not in made:
            d = tmp_path / f"{'soft' if soft else 'hard'}{n}"
            d.mkdir()
            made[(soft, n)] = fresh_library(SOFT if soft else HARD, n, d)
        return made[(soft, n)]

    return get


@pytest.fixture
def pair(libs):
    """pair(soft, n, role) -> (new Python SimplexQP, fresh EmbeddedSimplexQP)."""
    made = []

    def make(soft, n, role):
        lib = libs(soft, n)
        emb = lib.qp(role)
        made.append(emb)
        return lib.instances[role].simplex_qp(lib.config.osqp), emb

    yield make
    for emb in made:
        emb.release()


def random_qp(rng, n, rows, infeasible=False):
    """A well-posed LM (n = 1) or LMT (n = 2) QP: H positive definite, random
    rows feasible at a random point of the simplex with random margins (some
    tiny, so they bind), the unconstrained minimiser pushed away, about 20%
    of the bounds at -inf / +inf and 10% of the rows free on both sides.
    ``infeasible``: one row no simplex point satisfies."""
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.05 * np.eye(n)
    th0 = rng.dirichlet(np.ones(n + 1))[:n]
    G = rng.normal(size=(rows, n)) * rng.uniform(0.1, 10.0, size=(rows, 1))
    g0, scale = G @ th0, np.abs(G).sum(axis=1)
    lo = g0 - rng.uniform(0.0, 1.0, rows) ** 2 * scale
    hi = g0 + rng.uniform(0.0, 1.0, rows) ** 2 * scale
    f = -H @ (th0 + 2.0 * rng.normal(size=n))
    lo[rng.random(rows) < 0.2] = -np.inf
    hi[rng.random(rows) < 0.2] = np.inf
    free = rng.random(rows) < 0.1
    lo[free], hi[free] = -np.inf, np.inf
    if infeasible:
        r = rng.integers(rows)
        lo[r], hi[r] = -np.inf, min(0.0, G[r].min()) - rng.uniform(0.01, 1.0)
    return H, f, G, lo, hi


def exact(H, f, G, lo, hi):
    n = H.shape[0]
    fu, fl = np.isfinite(hi), np.isfinite(lo)
    Gi = np.vstack([G[fu], -G[fl], -np.eye(n), np.ones((1, n))])
    return solve_qp_exact(H, f, Gi, np.r_[hi[fu], -lo[fl], np.zeros(n), 1.0])


def assert_same(a, b, what=""):
    assert a.status == b.status, what
    assert a.iterations == b.iterations, what
    assert (a.theta is None) == (b.theta is None), what
    if a.theta is not None:
        np.testing.assert_allclose(b.theta, a.theta, rtol=0, atol=TOL, err_msg=what)
        assert abs(a.slack - b.slack) <= TOL, what


# ------------------------------------------------------------- describe
@pytest.mark.parametrize(
    "config",
    [
        HARD,
        SOFT,
        ControllerConfig(horizon=4, policy="soft"),
        ControllerConfig(x_min=[-3, -9, -3, -9], x_max=[3, 9, 3, 9]),
    ],
    ids=["default", "soft", "short-soft", "state-bounds"],
)
@pytest.mark.parametrize("cls", [LM, LMT])
def test_instances_are_the_controllers(la, config, cls):
    """qp_instances lists exactly the SimplexQPs Controller.__init__ builds."""
    ctrl = cls(config, linalg=la, backend="python")
    built = ctrl._qp_instances()
    listed = qp_instances(config, cls.n_params)
    order = {"compact": ctrl._qp_small, "full": ctrl._qp, "soft_compact": ctrl._soft_small, "soft_full": ctrl._soft}
    assert sorted(i.role for i in listed) == sorted(r for r, q in order.items() if q is not None)
    assert len(built) == len(listed)
    for inst in listed:
        theirs, ours = order[inst.role], inst.simplex_qp(config.osqp)
        assert (theirs.n, theirs.rows, theirs.soft, theirs.m) == (ours.n, ours.rows, ours.soft, ours.m)
        for name in ("_q", "_l", "_u", "_Px", "_A_data"):
            np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name))


# --------------------------------------------------- agreement with Python
@pytest.mark.parametrize("n", [1, 2], ids=["LM", "LMT"])
def test_random_instances_match_python_osqp_and_the_oracle(pair, n):
    """150 compact (12-row) and 150 full (100-row) problems per controller,
    each solver cold-started every 50 and warm-started in between."""
    rng = np.random.default_rng(100 + n)
    seen = {"infeasible": 0, "polished": 0, "unpolished": 0, "inaccurate": 0}
    for role, rows in (("compact", 12), ("full", 100)):
        py, emb = pair(False, n, role)
        assert (emb.n, emb.rows, emb.nv, emb.m) == (py.n, py.rows, py.nv, py.m) == (n, rows, n, rows + 2 * n - 1)
        for k in range(150):
            if k % 50 == 0:
                py.cold_start()
                emb.cold_start()
            infeasible = k % 7 == 3
            data = random_qp(rng, n, rows, infeasible)
            a, b = py.solve(*data), emb.solve(*data)
            what = f"{role} #{k}"
            assert_same(a, b, what)
            ref = exact(*data)
            assert ref.feasible is not infeasible
            if infeasible:
                assert b.status is Status.OSQP_PRIMAL_INFEASIBLE, what
                # OSQP 1.x "NaN" is (OSQPFloat)0x7fc00000UL = 2143289344.0, a
                # finite number; the Python interface returns it the same way.
                assert b.theta is None or np.all(b.theta == OSQP_NAN), what
                seen["infeasible"] += 1
            elif b.status is Status.OSQP_SOLVED_INACCURATE:  # max_iter on a hard one: no accuracy claim
                seen["inaccurate"] += 1
            else:
                assert b.status is Status.OSQP_SOLVED, what
                # Polished: the exact active-set solution; else ADMM's accuracy.
                polished = emb.info["status_polish"] == 1
                seen["polished" if polished else "unpolished"] += 1
                np.testing.assert_allclose(b.theta, ref.x, rtol=0, atol=1e-9 if polished else 1e-3, err_msg=what)
    assert sum(seen.values()) == 300 and seen["infeasible"] == 42
    assert seen["polished"] >= 200 and seen["inaccurate"] <= 3, seen


@pytest.mark.parametrize("n", [1, 2], ids=["LM", "LMT"])
def test_many_active_rows(pair, n):
    """Polishing with dozens of active rows (scaled copies of a few binding
    constraints): the reduced KKT system's ordering table covers every
    count of active rows up to m."""
    rng = np.random.default_rng(300 + n)
    py, emb = pair(False, n, "full")
    most = 0
    for k in range(10):
        H, f, G, lo, hi = random_qp(rng, n, 100)
        th = exact(H, f, G, lo, hi).x
        base = rng.normal(size=(2, n))
        for r in range(60):  # copies of two rows, binding at the unconstrained minimiser's side
            g = base[r % 2] * rng.uniform(0.5, 2.0)
            G[r], lo[r], hi[r] = g, -np.inf, g @ th
        f = -H @ (th + 3.0 * (base[0] + base[1]))
        a, b = py.solve(H, f, G, lo, hi), emb.solve(H, f, G, lo, hi)
        assert_same(a, b, f"#{k}")
        if emb.info["status_polish"] == 1:
            most = max(most, int(np.count_nonzero(emb.y)))
            np.testing.assert_allclose(b.theta, exact(H, f, G, lo, hi).x, rtol=0, atol=1e-9)
    assert most > 30


def test_refine_and_cold_start_behave_like_python(pair):
    rng = np.random.default_rng(7)
    py, emb = pair(False, 2, "full")
    for _ in range(30):
        data = random_qp(rng, 2, 100)
        assert_same(py.solve(*data), emb.solve(*data))
    # refine: the same data again at eps = 1e-10, warm-started, then the
    # configured tolerances are back.
    for eps in (1e-10, 1e-7):
        a, b = py.refine(eps), emb.refine(eps)
        assert_same(a, b, f"refine({eps})")
        np.testing.assert_allclose(b.theta, exact(*data).x, rtol=0, atol=1e-9)
    assert emb.tolerances == (HARD.osqp.eps_abs, HARD.osqp.eps_rel)
    nxt = random_qp(rng, 2, 100)
    assert_same(py.solve(*nxt), emb.solve(*nxt), "after refine")
    # The step size has adapted by now; cold_start resets it and the iterate.
    assert emb.info["rho"] != RHO0
    py.cold_start()
    emb.cold_start()
    other = random_qp(rng, 2, 100)
    a, b = py.solve(*other), emb.solve(*other)
    assert_same(a, b, "after cold start")
    assert b.iterations != 0 and emb.info["status_polish"] == 1
    # ... to where a never-used instance starts (up to the rounding the
    # previous data's scaling leaves in the updated data).
    first = type(py)(2, 100, HARD.osqp).solve(*other)
    assert first.status == b.status
    np.testing.assert_allclose(b.theta, first.theta, rtol=0, atol=TOL)


@pytest.mark.parametrize("n", [1, 2], ids=["LM", "LMT"])
def test_soft_variant_matches_python(pair, n):
    """The slack QPs, half of the problems infeasible (when the controller
    solves them), warm-started in sequence. (Three variables: beyond the
    oracle; the slack's exactness is SimplexQP's business.)"""
    rng = np.random.default_rng(200 + n)
    for role, rows in (("soft_compact", 12), ("soft_full", 100)):
        py, emb = pair(True, n, role)
        assert emb.soft and emb.nv == n + 1 and emb.m == 2 * rows + 2 * n
        solved = 0
        for k in range(60):
            data = random_qp(rng, n, rows, infeasible=k % 2 == 0)
            a, b = py.solve(*data), emb.solve(*data)
            assert_same(a, b, f"{role} #{k}")
            if b.status is Status.OSQP_SOLVED:
                solved += 1
                assert b.slack >= -1e-9
                if k % 2 == 0:  # infeasible as a hard problem: the slack pays
                    assert b.slack > 1e-6
        assert solved >= 30


def test_two_layouts_in_one_process_are_independent(pair):
    """LM and LMT (and compact and full of one library) interleaved: each
    embedded instance follows its own Python twin exactly."""
    rng = np.random.default_rng(11)
    twins = {(n, role): pair(False, n, role) for n in (1, 2) for role in ("compact", "full")}
    for k in range(40):
        for (n, role), (py, emb) in twins.items():
            data = random_qp(rng, n, py.rows, infeasible=k % 9 == 4)
            assert_same(py.solve(*data), emb.solve(*data), f"{n} {role} #{k}")
    # Each warm start is its own: a cold start of one leaves the others alone.
    twins[(1, "compact")][0].cold_start()
    twins[(1, "compact")][1].cold_start()
    for (n, role), (py, emb) in twins.items():
        data = random_qp(rng, n, py.rows)
        assert_same(py.solve(*data), emb.solve(*data), f"{n} {role} after one cold start")


def test_an_instance_has_one_owner(libs):
    lib = libs(False, 2)
    first = lib.qp("compact")
    with pytest.raises(RuntimeError, match="already owned"):
        lib.qp("compact")
    first.release()
    second = lib.qp("compact")
    second.release()


def test_controller_qps_match(la, libs):
    """The QPs a real controller poses (its warm-up cycles), through both."""
    lib = libs(True, 2)
    ctrl = LMT(SOFT, linalg=la, backend="python")

    class Twin:
        def __init__(self, py, emb):
            self.py, self.emb, self.calls = py, emb, 0
            self.max_iter, self.iter_ns = py.max_iter, py.iter_ns

        def solve(self, *data, **kw):
            a, b = self.py.solve(*data, **kw), self.emb.solve(*data, **kw)
            assert_same(a, b)
            self.calls += 1
            return a

        def refine(self, eps=1e-10, **kw):
            a, b = self.py.refine(eps, **kw), self.emb.refine(eps, **kw)
            assert_same(a, b)
            return a

        def cold_start(self):
            self.py.cold_start()
            self.emb.cold_start()

        def rebuild(self):  # the controller's reset; both instances are fresh when it is first called
            self.py.rebuild()
            self.emb.cold_start()

    twins = {}
    for attr, role in (
        ("_qp_small", "compact"),
        ("_qp", "full"),
        ("_soft", "soft_full"),
        ("_soft_small", "soft_compact"),
    ):
        twins[role] = Twin(getattr(ctrl, attr), lib.qp(role))
        setattr(ctrl, attr, twins[role])
    try:
        ctrl.reset()
        ctrl.warm_up()
        assert sum(t.calls for t in twins.values()) >= 2
    finally:
        for t in twins.values():
            t.emb.release()


def test_bad_data_is_refused(pair):
    py, emb = pair(False, 1, "compact")
    H, f, G, lo, hi = random_qp(np.random.default_rng(3), 1, 12)
    for bad in ("H", "G", "lo"):
        args = {"H": H.copy(), "f": f, "G": G.copy(), "lo": lo.copy(), "hi": hi}
        args[bad].flat[0] = np.nan
        with pytest.raises(ValueError, match="finite"):
            emb.solve(**args)
    with pytest.raises(ValueError, match="bounds update"):
        emb.solve(H, f, G, hi + 1.0, hi)  # lo > hi
    with pytest.raises(ValueError):
        emb.solve(H, f, G[:5], lo, hi)
    # Nothing was spoiled: the next good solve is Python's.
    assert_same(py.solve(H, f, G, lo, hi), emb.solve(H, f, G, lo, hi))
