"""The interpolation QP on OSQP's embedded C (see `robotmpc.native.qp_codegen`).

`EmbeddedSimplexQP` has `SimplexQP`'s interface and answers: ``solve(H, f,
G, lo, hi)``, ``refine(eps)``, ``cold_start()``, each one ctypes call into
the generated library over preallocated buffers. The library of a controller
layout holds one OSQP workspace per QP its controller builds (the compact
and full instances, and the slack variants under the SOFT policy), and is
loaded through `robotmpc.native.manifest.load_library`, so a stale, foreign or
edited build is refused with `GeneratedCodeError`.

An OSQP workspace is a C global: one `EmbeddedSimplexQP` at a time can own
each instance of a loaded library (a second one raises RuntimeError; drop
the first, or build the layout into another directory for a second copy).
Unlike `SimplexQP`, which hands bad data to OSQP and solves whatever OSQP
kept, a non-finite H, f or G, a NaN bound or data OSQP rejects (lo > hi)
raise ValueError before anything is solved.
"""

from __future__ import annotations

import ctypes
import math
import weakref
from pathlib import Path

import numpy as np
import osqp

from ..native.manifest import GeneratedCodeError, load_library
from ..native.qp_describe import KIND, qp_instances, qp_parameters, qp_prefix
from ..native.qp_wrapper_c import DSTAT, ISTAT
from ..problem.config import ControllerConfig
from ..problem.qp import QPSolution, iteration_ns

Status = osqp.SolverStatus
_dp = ctypes.POINTER(ctypes.c_double)
_ip = ctypes.POINTER(ctypes.c_int)
_v = ctypes.c_void_p
# Live owners of each (library path, instance prefix).
_OWNERS: dict[tuple[str, str], weakref.ref] = {}


class QPLibrary:
    """The loaded QP library of one controller layout.

    Parameters
    ----------
    config : ControllerConfig, optional
        Paper defaults if omitted.
    n_params : int
        1 (LM) or 2 (LMT).
    directory : path, optional
        Generated-code directory (default as `robotmpc.Arm`).
    """

    def __init__(self, config: ControllerConfig | None = None, n_params: int = 2, directory: str | Path | None = None):
        self.config = config if config is not None else ControllerConfig()
        self.n_params = n_params
        self.prefix = qp_prefix(self.config, n_params)
        self.lib, self.entry = load_library(
            self.prefix, KIND, qp_parameters(self.config, n_params), Path(directory) if directory is not None else None
        )
        self.path = str(Path(self.lib._name).resolve())
        self.instances = {inst.role: inst for inst in qp_instances(self.config, n_params)}

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(self.instances)

    def qp(self, role: str) -> EmbeddedSimplexQP:
        """The QP of ``role`` ("compact", "full", "soft_full", "soft_compact")."""
        return EmbeddedSimplexQP(self, role)

    def qps(self) -> dict[str, EmbeddedSimplexQP]:
        """All of them, as `Controller.__init__` builds them."""
        return {role: self.qp(role) for role in self.roles}


class EmbeddedSimplexQP:
    """One `SimplexQP` instance of a controller, solved by embedded OSQP.

    Parameters
    ----------
    library : QPLibrary
    role : str
        Which of the library's instances.
    """

    def __init__(self, library: QPLibrary, role: str):
        if role not in library.instances:
            raise ValueError(f"no QP instance {role!r} in {library.prefix} (it has {list(library.roles)})")
        spec = library.entry["functions"][role]
        inst = library.instances[role]
        key = (library.path, spec["prefix"])
        owner = _OWNERS.get(key)
        if owner is not None and owner() is not None:
            raise RuntimeError(
                f"QP instance {spec['prefix']} of {library.path} is already owned by another "
                "EmbeddedSimplexQP (an OSQP workspace is a C global); drop that one first"
            )
        d = spec["dims"]
        self.n, self.rows, self.soft = inst.n, inst.rows, inst.soft
        self.nv, self.m = d["nv"], d["m"]
        self.max_iter = int(library.entry["parameters"]["settings"]["max_iter"])
        self.iter_ns = iteration_ns(self.m)
        if spec["instance"] != inst.to_dict() or self.nv != self.n + (1 if self.soft else 0):
            raise GeneratedCodeError(f"{library.prefix}: manifest instance {role} does not match the layout asked for")
        lib = library.lib
        self.library = library  # keeps the shared object alive
        self.role = role
        sym = spec["symbols"]
        dims = (ctypes.c_int * 6)()
        getattr(lib, sym["dims"])(dims)
        compiled = list(dims)
        if compiled != [self.nv, self.m, d["nnz_P"], d["nnz_A"], self.n, self.rows]:
            raise GeneratedCodeError(
                f"{library.path}: instance {role} was compiled with dimensions {compiled}, "
                f"the manifest says {d}: run `make codegen`"
            )
        self._solve_c = getattr(lib, sym["solve"])
        self._solve_c.argtypes = [_v] * 9
        self._solve_c.restype = ctypes.c_int
        self._update_solve_c = getattr(lib, sym["update_solve"])
        self._update_solve_c.argtypes = [_v] * 9
        self._update_solve_c.restype = ctypes.c_int
        self._cold_start_c = getattr(lib, sym["cold_start"])
        self._cold_start_c.restype = ctypes.c_int
        self._set_eps_c = getattr(lib, sym["set_eps"])
        self._set_eps_c.argtypes = [ctypes.c_double, ctypes.c_double]
        self._set_eps_c.restype = ctypes.c_int
        self._set_max_iter_c = getattr(lib, sym["set_max_iter"])
        self._set_max_iter_c.argtypes = [ctypes.c_int]
        self._set_max_iter_c.restype = None
        self._get_eps_c = getattr(lib, sym["get_eps"])
        self._warm_start_c = getattr(lib, sym["warm_start"])
        self._warm_start_c.argtypes = [_v, _v]
        self._warm_start_c.restype = ctypes.c_int
        self._update_rho_c = getattr(lib, sym["update_rho"])
        self._update_rho_c.argtypes = [ctypes.c_double]
        self._update_rho_c.restype = ctypes.c_int
        # Preallocated buffers: inputs (numpy, so assignment checks shapes
        # and converts) and outputs (ctypes arrays, read as Python numbers).
        self._H = np.zeros((self.n, self.n))
        self._f = np.zeros(self.n)
        self._G = np.zeros((self.rows, self.n))
        self._lo = np.zeros(self.rows)
        self._hi = np.zeros(self.rows)
        self._x = (ctypes.c_double * self.nv)()
        self._y = (ctypes.c_double * self.m)()
        self._istat = (ctypes.c_int * len(ISTAT))()
        self._dstat = (ctypes.c_double * len(DSTAT))()
        addr = ctypes.addressof
        self._args = tuple(a.ctypes.data for a in (self._H, self._f, self._G, self._lo, self._hi)) + (
            addr(self._x),
            addr(self._y),
            addr(self._istat),
            addr(self._dstat),
        )
        self._resolve_args = (None,) * 5 + self._args[5:]
        self._eps = self.tolerances
        _OWNERS[key] = weakref.ref(self)

    # --------------------------------------------------------------- SimplexQP
    def _limit(self, max_iter: int | None) -> None:
        cap = self.max_iter if max_iter is None else min(int(max_iter), self.max_iter)
        self._set_max_iter_c(cap)

    def solve(
        self, H: np.ndarray, f: np.ndarray, G: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_iter: int | None = None
    ) -> QPSolution:
        """Update the data and solve (warm-started), as `SimplexQP.solve`
        (``max_iter``: an iteration cap below the settings').

        Parameters
        ----------
        H : (n, n), f : (n,)
            Objective ``0.5 th' H th + f' th`` (the upper triangle of H is read).
        G : (rows, n), lo, hi : (rows,)
            Horizon rows ``lo <= G th <= hi``.

        Raises
        ------
        ValueError
            On a non-finite H, f or G, a NaN in lo or hi, or data OSQP rejects.
        """
        self._H[...] = H
        self._f[...] = f
        self._G[...] = G
        self._lo[...] = lo
        self._hi[...] = hi
        self._limit(max_iter)
        rc = self._solve_c(*self._args)
        if rc:
            self._raise(rc)
        return self._result()

    def cold_start(self) -> None:
        """Forget the last solution and the adapted step size (zero warm
        start, rho back to RHO0), as `SimplexQP.cold_start`."""
        rc = self._cold_start_c()
        if rc:
            raise RuntimeError(f"OSQP cold start failed with code {rc}")

    def refine(self, eps: float = 1e-10, max_iter: int | None = None) -> QPSolution:
        """Solve the current data again to ``eps``, warm-started from the last
        iterate, then restore the configured tolerances (as `SimplexQP.refine`)."""
        self._limit(max_iter)
        rc = self._set_eps_c(eps, eps)
        if rc:
            raise ValueError(f"OSQP refused eps = {eps!r} (code {rc})")
        try:
            rc = self._update_solve_c(*self._resolve_args)
            if rc:
                self._raise(rc)
            return self._result()
        finally:
            self._set_eps_c(*self._eps)

    # ------------------------------------------------------------------ extras
    def release(self) -> None:
        """Give up the instance (another EmbeddedSimplexQP may then own it;
        this one must not be used again). Dropping the last reference does
        the same."""
        key = (self.library.path, self.library.entry["functions"][self.role]["prefix"])
        owner = _OWNERS.get(key)
        if owner is not None and owner() is self:
            del _OWNERS[key]
        self._solve_c = self._update_solve_c = self._cold_start_c = None

    def warm_start(self, x=None, y=None) -> None:
        """OSQP's warm start with the given primal (nv,) and/or dual (m,) point."""
        xs = None if x is None else np.ascontiguousarray(x, dtype=float).reshape(self.nv)
        ys = None if y is None else np.ascontiguousarray(y, dtype=float).reshape(self.m)
        rc = self._warm_start_c(None if xs is None else xs.ctypes.data, None if ys is None else ys.ctypes.data)
        if rc:
            raise RuntimeError(f"OSQP warm start failed with code {rc}")

    def update_rho(self, rho: float) -> None:
        rc = self._update_rho_c(rho)
        if rc:
            raise ValueError(f"OSQP refused rho = {rho!r} (code {rc})")

    @property
    def info(self) -> dict:
        """OSQP's info of the last solve: status, iterations, polish status,
        rho updates, objective, residuals and the current rho."""
        out = dict(zip(ISTAT, list(self._istat)))
        out.update(zip(DSTAT, list(self._dstat)))
        return out

    @property
    def tolerances(self) -> tuple[float, float]:
        """The (eps_abs, eps_rel) the C solver holds now."""
        eps = (ctypes.c_double * 2)()
        self._get_eps_c(eps)
        return eps[0], eps[1]

    @property
    def y(self) -> np.ndarray:
        """The dual point of the last solve (m,)."""
        return np.array(self._y[:])

    def _raise(self, rc: int):
        if rc == 1:
            raise ValueError("QP data must be finite (H, f, G) and free of NaN (lo, hi)")
        stage = {
            1: "the bounds update (is lo <= hi?)",
            2: "the matrix update (is H positive semidefinite?)",
            3: "the solve",
        }.get(rc // 10, "?")
        raise ValueError(f"OSQP rejected the QP data in {stage}: error code {rc % 10}")

    def _result(self) -> QPSolution:
        # As SimplexQP._run: the point only if every entry is finite.
        values = self._x[:]
        theta = None
        slack = 0.0
        if all(math.isfinite(v) for v in values):
            theta = np.array(values[: self.n])
            if self.soft:
                slack = values[self.n]
        st = self._istat
        return QPSolution(theta, slack, Status(st[0]), st[1])
