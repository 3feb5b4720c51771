"""What defines the generated code: the describing modules and the hashes over them.

The text of every module listed here goes into the description hash of the
libraries it describes (`description_hash`), so an edit to any of them means
a new build: the arm's symbolic model and its parameters, the generators,
the C of the cycle and the QPs, and the controllers' layout and QP
formulations (`robotmpc.problem`) that the C compiles in. Paths are below
the package root.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import casadi as ca

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
# Bump when the layout of the generated API changes.
FORMAT_VERSION = "1"
# Modules whose text defines what every generated library computes.
_DESCRIPTION_MODULES = ("model/symbolic.py", "model/integrators.py", "model/params.py", "native/model_codegen.py")


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return _sha256_bytes(path.read_bytes())


def description_hash(kind: str, parameters: dict) -> str:
    """Hash of the symbolic description (module sources), the format version,
    the CasADi version and the parameters."""
    h = hashlib.sha256()
    here = PACKAGE_ROOT
    for name in _DESCRIPTION_MODULES + _EXTRA_MODULES.get(kind, ()):
        h.update(name.encode())
        h.update((here / name).read_bytes())
    h.update(f"format={FORMAT_VERSION};casadi={ca.__version__};kind={kind}".encode())
    h.update(json.dumps(parameters, sort_keys=True).encode())
    return h.hexdigest()


# Extra description modules per kind of generated library (paths below robotmpc/).
_QP_SOURCES = (
    "native/qp_codegen.py",
    "native/qp_describe.py",
    "native/qp_tracing.py",
    "native/qp_wrapper_c.py",
    "native/csrc/qp_polish.c",
    "problem/qp.py",
    "problem/config.py",
    "problem/settings.py",
    "problem/layout.py",
)
_EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "robot": (
        "model/robot.py",
        "model/rigid_body.py",
        "model/robot_functions.py",
        "native/kernels.py",
        "native/csrc/tangent.c",
    ),
    "linalg": ("model/linalg_symbolic.py", "model/linalg_algorithms.py", "native/kernels.py", "native/csrc/kernels.c"),
    "cycle": (
        "model/linalg_symbolic.py",
        "model/linalg_algorithms.py",
        "model/robot.py",
        "model/rigid_body.py",
        "model/robot_functions.py",
        "native/cycle_codegen.py",
        "native/cycle_layout_header.py",
        "native/cycle_header.py",
        "native/csrc/cycle_internal.h",
        "native/csrc/context.c",
        "native/csrc/cycle.c",
        "native/csrc/rollout.c",
        "native/csrc/gains.c",
        "native/csrc/entry.c",
        "native/csrc/answer.c",
        "native/csrc/mpc.c",
        "native/kernels.py",
        "native/csrc/kernels.c",
        "native/csrc/tangent.c",
        "problem/mpc_qp.py",
        *_QP_SOURCES,
    ),
    "qp": _QP_SOURCES,
}


def spec_hash(specs: dict) -> str:
    """SHA-256 of the manifest's function specs (symbols and shapes)."""
    return _sha256_bytes(json.dumps(specs, sort_keys=True).encode())
