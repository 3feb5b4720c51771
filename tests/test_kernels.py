"""The gains' fixed-size C kernels (csrc/kernels.c) against CasADi's description of them.

The oracle is the CasADi expression each kernel replaces
(`robotmpc.model.linalg_symbolic`), evaluated by CasADi's own virtual machine
(no generated C), at seeded inputs, for the UR5's and the Panda's sizes and a
3-joint arm's. Each kernel is called through its flat entry point in the
compiled linear algebra library, the code both backends run. Then what they
must refuse: a non-finite value in any input (code 1), a result that is not
finite (code 2).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robotmpc.control.linalg import CycleLinearAlgebra
from robotmpc.model import linalg_symbolic as ls
from robotmpc.native.kernels import KERNEL_FUNCTIONS, kernels_for
from robotmpc.native.model_codegen import FunctionSpec, linalg_prefix
from robotmpc.native.shared_object import NativeFunction

SIZES = [(6, 3), (12, 6), (14, 7)]
REL = 1e-10


def _described(prefix: str, nx: int, nu: int) -> dict[str, ca.Function]:
    return {**ls.build_riccati_steps(prefix, nx, nu), **ls.cost_steps(prefix, nx, nu)}


@pytest.fixture(scope="module", params=SIZES, ids=[f"{nx}x{nu}" for nx, nu in SIZES])
def library(request):
    nx, nu = request.param
    la = CycleLinearAlgebra(nx=nx, nu=nu)
    prefix = linalg_prefix(nx, nu)
    described = _described(prefix, nx, nu)
    natives = {
        name: NativeFunction(la._lib, FunctionSpec.from_casadi(name, described[name]).to_dict(), name)
        for name in KERNEL_FUNCTIONS
    }
    return nx, nu, described, natives


def _inputs(name: str, nx: int, nu: int, rng) -> dict[str, np.ndarray]:
    """Seeded, well-posed inputs by argument name: a stable-ish A, SPD weights and X."""

    def spd(n, scale=1.0):
        m = rng.standard_normal((n, n))
        return scale * (m @ m.T / n + np.eye(n))

    return {
        "A": np.eye(nx) + 0.05 * rng.standard_normal((nx, nx)),
        "B": rng.standard_normal((nx, nu)),
        "Q": spd(nx),
        "R": spd(nu, 0.1),
        "X": spd(nx, 10.0),
        "G": spd(nx, 0.5),
        "H": spd(nx, 2.0),
        "M": 0.3 * rng.standard_normal((nx, nx)) / np.sqrt(nx),
        "M1": 0.3 * rng.standard_normal((nx, nx)) / np.sqrt(nx),
        "M2": 0.3 * rng.standard_normal((nx, nx)) / np.sqrt(nx),
        "K": 0.1 * rng.standard_normal((nu, nx)),
        "K_LQ": 0.1 * rng.standard_normal((nu, nx)),
        "K_ML": 0.01 * rng.standard_normal((nu, nx)),
        "F1": 0.5 * rng.standard_normal((nx, nx)) / np.sqrt(nx),
        "F2": 0.5 * rng.standard_normal((nx, nx)) / np.sqrt(nx),
        "C12": spd(nx),
        "C22": spd(nx),
        "X12": rng.standard_normal((nx, nx)),
        "X22": spd(nx, 3.0),
        "P_LQ": spd(nx, 5.0),
    }


def _casadi(f: ca.Function, values: list[np.ndarray]) -> list[np.ndarray]:
    """The CasADi function on C-order values: it reads each as its transpose (linalg_symbolic)."""
    outs = f(*[v.T if v.ndim == 2 else v for v in values])
    outs = outs if isinstance(outs, tuple) else (outs,)
    return [np.asarray(o) for o in outs]


def _native(fn: NativeFunction, values: list[np.ndarray]) -> list[np.ndarray]:
    for i, v in enumerate(values):
        fn.load(i, v)
    fn.call()
    return [o.copy() for o in fn.outs]


def test_every_kernel_replaces_its_casadi_function_in_the_built_libraries():
    """Above the paper arm's size both libraries take all eleven; at its size none."""
    for nx, nu in SIZES:
        assert kernels_for(_described("p", nx, nu), nx, nu).names == KERNEL_FUNCTIONS
    assert kernels_for(_described("p", 4, 2), 4, 2) is None


@pytest.mark.parametrize("name", KERNEL_FUNCTIONS)
def test_each_kernel_equals_casadis_expression(library, name):
    nx, nu, described, natives = library
    f = described[name]
    rng = np.random.default_rng(sum(map(ord, name)) + nx)
    for _ in range(5):
        table = _inputs(name, nx, nu, rng)
        values = [table[f.name_in(i)] for i in range(f.n_in())]
        ours = _native(natives[name], values)
        ref = _casadi(f, values)
        for k, (o, r) in enumerate(zip(ours, ref)):
            r = r.T.reshape(o.shape) if r.ndim == 2 and r.shape[0] > 1 and r.shape[1] > 1 else r.reshape(o.shape)
            scale = max(1.0, float(np.max(np.abs(r))))
            err = float(np.max(np.abs(o - r)))
            assert err <= REL * scale, f"{name} output {f.name_out(k)}: {err:.3g} > {REL:g} * {scale:.3g}"


@pytest.mark.parametrize("name", KERNEL_FUNCTIONS)
def test_each_kernel_refuses_a_non_finite_value_in_every_input(library, name):
    """The flat contract's code 1, input by input and element by element position
    (first, last), with the outputs left as they were."""
    nx, nu, described, natives = library
    f, fn = described[name], natives[name]
    table = _inputs(name, nx, nu, np.random.default_rng(1))
    values = [table[f.name_in(i)] for i in range(f.n_in())]
    for i in range(f.n_in()):
        for where, bad in ((0, np.nan), (-1, np.inf)):
            for j, v in enumerate(values):
                fn.ins[j][...] = v
            fn.ins[i].reshape(-1)[where] = bad
            for o in fn.outs:
                o[...] = 7.0
            with pytest.raises(ValueError, match="input contains NaN or inf"):
                fn.call()
            assert all(np.all(o == 7.0) for o in fn.outs)


def test_a_singular_gain_system_is_refused_as_not_finite(library):
    """R + B'XB = 0 (no input authority, no input cost): code 2, not a number handed on."""
    nx, nu, _, natives = library
    values = [np.eye(nx), np.zeros((nx, nu)), np.zeros((nu, nu)), np.eye(nx)]
    for name in ("gain",):
        with pytest.raises(FloatingPointError):
            _native(natives[name], values)
    with pytest.raises(FloatingPointError):
        _native(natives["newton_start"], [np.eye(nx), np.zeros((nx, nu)), np.eye(nx), np.zeros((nu, nu)), np.eye(nx)])
    with pytest.raises(FloatingPointError):
        _native(natives["sda_start"], [np.zeros((nx, nu)), np.zeros((nu, nu))])


def test_the_certificate_finds_a_zero_at_the_last_pivot(library):
    """X positive semidefinite with its last LDL' pivot zero: the certificate's first value is
    that zero (to roundoff), not the smallest of the others, as CasADi's."""
    nx, nu, described, natives = library
    rng = np.random.default_rng(3)
    L = np.tril(rng.standard_normal((nx, nx)), -1) + np.eye(nx)
    d = np.linspace(2.0, 1.0, nx)
    d[-1] = 0.0
    X = L @ np.diag(d) @ L.T
    values = [np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((nu, nx)), X]
    pivots = _native(natives["certificate"], values)[0]
    assert abs(pivots[0]) <= 1e-12 * np.max(np.abs(X))
    ref = _casadi(described["certificate"], values)[0].ravel()
    np.testing.assert_allclose(pivots, ref, atol=1e-12 * np.max(np.abs(X)))


def test_the_linear_solves_pivot(library):
    """SDA's W = I + G H need not be symmetric or have a usable leading entry: with H = I and
    G = P - I for a cyclic permutation P, W = P has zeros on its diagonal. Elimination without
    row exchanges divides by them; the kernel must give CasADi's (QR) answer."""
    nx, nu, described, natives = library
    P = np.roll(np.eye(nx), 1, axis=1)
    rng = np.random.default_rng(4)
    A = np.eye(nx) + 0.05 * rng.standard_normal((nx, nx))
    values = [A, P - np.eye(nx), np.eye(nx)]
    ours = _native(natives["sda_step"], values)
    ref = _casadi(described["sda_step"], values)
    for o, r in zip(ours, ref):
        r = r.T.reshape(o.shape) if r.ndim == 2 and min(r.shape) > 1 else r.reshape(o.shape)
        np.testing.assert_allclose(o, r, rtol=0, atol=REL * max(1.0, float(np.max(np.abs(r)))))
