"""C contexts: two sharing one layout, and an R refused at creation (issue 33, items 13 and 14).

Branches of the C cycle no other test pins. Each test drives the generated C
cycle (robotmpc/native/csrc/) into one branch and checks it against an oracle
that is not the code under test. All inputs are seeded; the numbers below
were measured with these seeds.

13. ``test_two_contexts_of_one_lmt_layout_alternating_each_equal_itself_alone``:
   two seeded 40-cycle histories on the default layout (the QP solved: 16
   and 15 cycles optimal-constrained) and on the one-iteration layout (16
   and 16 cycles recovered from OSQP's iterate, which carries over from
   cycle to cycle); at least 30 % asserted. Two contexts run them in
   alternating cycles; each equals itself run alone, bit for bit (command,
   split, cost, violation, status, solver status, iterations, tail).
14. ``test_a_singular_r_is_refused_by_the_c_and_changes_nothing``: past the
   config's own check, exactly singular PSD weights (diag(1, 0), diag(0,
   0.1), zero, [[1, 2], [2, 4]] and 20 seeded rank-1 ``s v v'`` with s a
   power of 4, whose Cholesky pivot is exactly 0; det 0 checked in exact
   rational arithmetic) are refused by the C for LQ, LM and LMT; a context
   running QP cycles across the refused creates equals a twin that saw
   none, and one created after them equals a fresh one. R at the config's
   documented bounds (eigenvalues 1e-6, condition 1e8) is accepted by the C
   as by the config. ``test_an_exactly_singular_r_with_a_rounded_pivot_is_refused_by_the_c``:
   ``s v v'`` with s = 2 * 4^k is exactly singular too, but its pivot rounds
   positive (4.4e-16 for [[2, 2], [2, 2]]); the C accepted it until its check
   asked every pivot for half of max(1e-6, max R_ii / 1e8), the least pivot
   an R inside the contract has. ``test_an_r_outside_the_contracts_conditioning_is_refused_by_the_c``:
   diag(1, 1e-300) and others the config refuses, refused by the C too.

The one-iteration layout is tests/test_cycle_c_equivalence.py's (built in the
background from the session's start); items 1-3: tests/test_cycle_c_branches.py,
tests/test_cycle_c_clock_guard.py.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from conftest import random_arm_point
from test_controllers_qp import random_dx, random_instance, random_U
from test_cycle_c_branches import OPT_C, _same, one_iteration  # noqa: F401  (a fixture, asked by name)
from test_cycle_c_checks import _bypassed as bypassed

from robotmpc.control import LMT, ControllerConfig, ControlStatus
from robotmpc.control.cycle_c import CCycle


# ------------------------------------- 13. contexts sharing OSQP's state
def _history(rng, arm, cfg, n):
    """n cycles around one arm point: (model, dx, U) with kicks that bind."""
    x, u = random_arm_point(rng)
    out = []
    for _ in range(n):
        A, B = arm.linearize(x + 0.03 * rng.normal(size=4), u)
        out.append(((A, B), random_dx(rng), random_U(rng, cfg)))
    return out


@pytest.mark.parametrize("layout", ["default", "one-iteration"])
def test_two_contexts_of_one_lmt_layout_alternating_each_equal_itself_alone(arm, la, request, layout):
    cfg, d = (ControllerConfig(), None) if layout == "default" else request.getfixturevalue("one_iteration")
    rng = np.random.default_rng(1313)
    histories = [_history(rng, arm, cfg, 40) for _ in range(2)]

    def fresh():
        ctrl = LMT(cfg, arm=arm, linalg=la, backend="c", directory=d)
        assert ctrl.backend == "c"
        return ctrl

    alone = []
    for h in histories:
        ctrl = fresh()
        alone.append([(ctrl.compute(dx, U, model=m), ctrl._cycle.tail) for m, dx, U in h])
    for runs in alone:
        statuses = [r.status for r, _ in runs]
        wanted = OPT_C if layout == "default" else ControlStatus.SOLVER_FAILED_RECOVERED
        assert statuses.count(wanted) >= 0.3 * len(statuses), statuses  # the QP really ran
    pair = [fresh(), fresh()]
    for k in range(40):
        for ctrl, h, ref in zip(pair, histories, alone):
            m, dx, U = h[k]
            r = ctrl.compute(dx, U, model=m)
            _same(r, ref[k][0])
            np.testing.assert_array_equal(ctrl._cycle.tail, ref[k][1])


# ------------------------------------------------ 14. a singular R in C
def _bypassed(R) -> ControllerConfig:
    """The default config with R set past its own checks (a C user has no Python config)."""
    return bypassed(ControllerConfig(), "R", R)


def _exactly_singular(R) -> bool:
    """det R == 0 and R symmetric PSD, in exact rational arithmetic of its float entries."""
    a, b, c, e = (Fraction(float(v)) for v in np.asarray(R).ravel())
    return b == c and a >= 0 and e >= 0 and a * e - b * c == 0


def _singular_family(rng, n, scales):
    """Seeded rank-1 weights s v v' (v small integers, s from ``scales``) and the plain cases."""
    out = [np.diag([1.0, 0.0]), np.diag([0.0, 0.1]), np.zeros((2, 2)), np.array([[1.0, 2.0], [2.0, 4.0]])]
    while len(out) < n:
        v = rng.integers(-3, 4, size=2)
        if v.any():
            out.append(float(rng.choice(scales)) * np.outer(v, v).astype(float))
    return out


REFUSED = "the C cycle refused the .* settings: R must be finite, symmetric and positive definite"


def test_a_singular_r_is_refused_by_the_c_and_changes_nothing(arm):
    # with s a power of 4 the Cholesky pivot of s v v' is exactly 0.0 in floating point
    family = _singular_family(np.random.default_rng(14), 24, [4.0**e for e in range(-3, 4)])
    rng = np.random.default_rng(1414)
    inst = [random_instance(rng, arm, ControllerConfig()) for _ in range(6)]
    used, twin = (LMT(arm=arm, backend="c") for _ in range(2))

    def cycles(ctrl, part):
        out = []
        for (A1, B1), (A2, B2), dx1, dx2, U1, U2 in part:
            out += [ctrl.compute(dx1, U1, model=(A1, B1)), ctrl.compute(dx2, U2, model=(A2, B2))]
        return out

    first = cycles(twin, inst[:3])
    assert [r.status for r in first].count(OPT_C) >= 2  # the shared OSQP instances are in use
    for a, b in zip(cycles(used, inst[:3]), first):
        _same(a, b)
    for R in family:
        assert _exactly_singular(R), R
        assert np.linalg.eigvalsh(R).min() >= -1e-12  # PSD, rank-deficient
        for controller in ("lq", "lm", "lmt"):
            with pytest.raises(ValueError, match=REFUSED):
                CCycle(arm.params, controller, _bypassed(R))
    for a, b in zip(cycles(used, inst[3:]), cycles(twin, inst[3:])):
        _same(a, b)
    late = LMT(arm=arm, backend="c")  # created after the refusals: a fresh context
    for a, b in zip(cycles(late, inst[:3]), first):
        _same(a, b)
    # the config's documented bounds (eigenvalues >= 1e-6, condition <= 1e8) are no reason to refuse
    for R in (np.diag([1e-6, 1e-6]), np.diag([1e2, 1e-6]), np.diag([1e-6, 1e2])):
        cfg = ControllerConfig(R=R)
        for controller in ("lq", "lm", "lmt"):
            CCycle(arm.params, controller, cfg)


def test_an_exactly_singular_r_with_a_rounded_pivot_is_refused_by_the_c(arm):
    """s v v' with s = 2 * 4^k is exactly singular, but its Cholesky pivot rounds positive
    (R = [[2, 2], [2, 2]]: 4.4e-16). The C accepted it while its error code promised to refuse
    an R that is not positive definite; the first cycle then failed in the Riccati solve."""
    family = [np.array([[2.0, 2.0], [2.0, 2.0]])]
    family += _singular_family(np.random.default_rng(15), 24, [2.0 * 4.0**e for e in range(-3, 4)])
    accepted = []
    for R in family:
        assert _exactly_singular(R), R
        try:
            CCycle(arm.params, "lq", _bypassed(R))
            accepted.append(R.tolist())
        except ValueError:
            pass
    assert not accepted, accepted


@pytest.mark.parametrize(
    "R",
    [np.diag([1.0, 1e-300]), np.diag([1e-7, 1e-7]), np.diag([1e3, 1e-6]), np.diag([1e-300, 1e-300])],
    ids=["tiny-pivot", "below-weight-min", "condition-1e9", "both-tiny"],
)
def test_an_r_outside_the_contracts_conditioning_is_refused_by_the_c(arm, R):
    """Positive definite in exact arithmetic, but outside what the config allows (eigenvalues
    >= 1e-6, condition number <= 1e8) by more than the C's factor-two slack."""
    assert np.linalg.eigvalsh(R).min() > 0
    with pytest.raises(Exception, match="R"):
        ControllerConfig(R=R)  # the config refuses it too
    for controller in ("lq", "lm", "lmt"):
        with pytest.raises(ValueError, match=REFUSED):
            CCycle(arm.params, controller, _bypassed(R))
