"""What a QP library is specialised on: the describe stage of `robotmpc.native.qp_codegen`.

`qp_instances` lists the `SimplexQP` instances a controller configuration
builds (`QPInstance`; `MPCInstance` for the full-MPC peer's sparse QP),
`qp_parameters` what the generated code depends on (OSQP's version and
embedded sources, its settings, the instances), `qp_prefix` the library's
name from their hash. The loader (`robotmpc.control.qp_embedded`) and the
cycle's generator read these without importing the generator itself.
"""

from __future__ import annotations

import hashlib
import importlib.resources
from dataclasses import asdict, dataclass
from functools import cache
from pathlib import Path

import numpy as np
import osqp

from ..problem.config import ControllerConfig
from ..problem.layout import QP_ROW_SLOTS
from ..problem.qp import RHO0, SimplexQP
from ..problem.settings import InfeasibilityPolicy, OSQPSettings
from .manifest import description_hash
from .qp_tracing import EMBEDDED

KIND = "qp"
# Bump when the generated wrapper's API or the emitted layout changes.
QP_FORMAT = "1"


@dataclass(frozen=True)
class QPInstance:
    """One `SimplexQP` of a controller: its role and constructor arguments."""

    role: str
    n: int
    rows: int
    soft_penalty: float | None = None
    soft_quadratic: float | None = None

    @property
    def soft(self) -> bool:
        return self.soft_penalty is not None

    def simplex_qp(self, settings: OSQPSettings) -> SimplexQP:
        return SimplexQP(
            self.n, self.rows, settings, soft_penalty=self.soft_penalty, soft_quadratic=self.soft_quadratic
        )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class MPCInstance:
    """The sparse QP of the full-MPC peer (`robotmpc.control.mpc.MPC`):
    its workspace is generated as the peer sets it up; it is neither packed
    nor polished (the peer is not), and its caller fills OSQP's arrays."""

    role: str
    horizon: int
    nx: int = 4
    nu: int = 2
    n = 0  # no interpolation parameters
    soft = False
    soft_penalty = None

    @property
    def rows(self) -> int:
        return self.nu * self.horizon  # its input-limit rows

    def setup(self, settings: OSQPSettings):
        """The peer's QP structure and its OSQP, set up as the peer sets them up
        (the paper's weights for the paper arm's sizes, unit weights otherwise:
        every cycle writes its own P)."""
        from ..problem.mpc_qp import setup_solver, sparse_mpc

        qp = sparse_mpc(self.horizon, self.nx, self.nu)
        sized = {} if (self.nx, self.nu) == (4, 2) else _unit_weights(self.nu)
        return qp, setup_solver(qp, ControllerConfig(horizon=self.horizon, osqp=settings, **sized))

    def to_dict(self) -> dict:
        return {"role": self.role, "kind": "mpc", "horizon": self.horizon, "nx": self.nx, "nu": self.nu}


def _unit_weights(nu: int) -> dict:
    """ControllerConfig fields of unit weights and limits for ``nu`` inputs: a layout's stand-in."""
    return {"u_max": [1.0] * nu, "Q": np.eye(2 * nu), "R": np.eye(nu)}


def qp_instances(config: ControllerConfig | None, n_params: int) -> tuple[QPInstance, ...]:
    """The QP instances `Controller.__init__` builds for ``config`` and
    ``n_params`` interpolation parameters (1: LM, 2: LMT), in its order:
    the compact one (``QP_ROW_SLOTS`` rows at most), the full one, and with
    the SOFT policy the two slack variants."""
    c = config if config is not None else ControllerConfig()
    if n_params not in (1, 2):
        raise ValueError("n_params must be 1 (LM) or 2 (LMT)")
    N = c.horizon
    rows = c.nu * N + (c.nx * N if c.has_state_bounds else 0)
    slots = min(QP_ROW_SLOTS, rows)
    out = [QPInstance("compact", n_params, slots), QPInstance("full", n_params, rows)]
    if c.policy is InfeasibilityPolicy.SOFT:
        out += [
            QPInstance("soft_full", n_params, rows, soft_penalty=c.soft_penalty),
            QPInstance("soft_compact", n_params, slots, soft_penalty=c.soft_penalty),
        ]
    return tuple(out)


def osqp_settings_dict(s: OSQPSettings) -> dict:
    """The OSQPSettings fields OSQP sees (the acceptance tolerances are
    robotmpc's own checks and need no rebuild)."""
    return {"eps_abs": s.eps_abs, "eps_rel": s.eps_rel, "max_iter": s.max_iter, "polish": s.polish}


@cache
def osqp_codegen_digest() -> str:
    """SHA-256 over the installed osqp package's embedded C sources (what
    every generated library copies)."""
    root = Path(str(importlib.resources.files("osqp.codegen").joinpath("codegen_src")))
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.suffix in (".c", ".h"):
            h.update(p.relative_to(root).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def qp_parameters(config: ControllerConfig | None, n_params: int) -> dict:
    """What a QP library is specialised on (JSON-ready; the manifest's
    ``parameters``)."""
    c = config if config is not None else ControllerConfig()
    return {
        "format": QP_FORMAT,
        "osqp_version": osqp.__version__,
        "osqp_codegen_sha256": osqp_codegen_digest(),
        "embedded": dict(EMBEDDED),
        "rho0": RHO0,
        "settings": osqp_settings_dict(c.osqp),
        "n_params": n_params,
        "instances": [inst.to_dict() for inst in qp_instances(c, n_params)],
    }


def qp_prefix(config: ControllerConfig | None, n_params: int) -> str:
    """C symbol prefix of the QP library for ``config``: ``qp_<12 hex>``."""
    return "qp_" + description_hash(KIND, qp_parameters(config, n_params))[:12]
