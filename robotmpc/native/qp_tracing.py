"""What the QP generator reads off OSQP and `SimplexQP` (`robotmpc.native.qp_codegen`).

The embedded QPs must do exactly what the Python ones do, so nothing here is
re-derived by hand; it is observed, at generation time:

* `trace_packing`: how `SimplexQP.solve` fills OSQP's arrays from (H, f, G,
  lo, hi), traced with tagged inputs and checked with a second set;
* `amd_order`: OSQP's own fill-reducing ordering of the polish step's KKT
  matrix for k active rows, read from the workspace OSQP writes for it;
* the workspace files OSQP's codegen writes: their timestamp dropped
  (`normalise`), and the save and load of their state appended
  (`append_state_functions`) so contexts can share an instance in turn.
"""

from __future__ import annotations

import re
import tempfile
from functools import cache
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import osqp
import scipy.sparse as sp

from ..problem.settings import OSQPSettings
from .qp_wrapper_c import _TARGETS

# OSQP's codegen options (part of the description).
EMBEDDED = {
    "parameters": "matrices",
    "use_float": False,
    "printing_enable": False,
    "profiling_enable": False,
    "interrupt_enable": False,
}


# ---------------------------------------------------------- trace packing
_SOURCES = ("H", "f", "G", "lo", "hi")


class _Recorder:
    """Stands in for `SimplexQP.solver`: records what `SimplexQP.solve` hands OSQP."""

    def __init__(self):
        self.data = None

    def update(self, **kwargs):
        self.data = {k: np.array(v, dtype=float).ravel() for k, v in kwargs.items()}

    def solve(self, raise_error=False):
        info = SimpleNamespace(status_val=int(osqp.SolverStatus.OSQP_SOLVED), iter=0)
        return SimpleNamespace(x=None, y=None, info=info)


def _tagged_inputs(n: int, rows: int, base: float):
    sizes = {"H": n * n, "f": n, "G": rows * n, "lo": rows, "hi": rows}
    tags, arrays, k = {}, {}, 0
    for name in _SOURCES:
        vals = base + 0.25 + np.arange(k, k + sizes[name], dtype=float)
        for i, v in enumerate(vals):
            tags[float(v)] = (name, i)
        arrays[name] = vals
        k += sizes[name]
    arrays["H"] = arrays["H"].reshape(n, n)
    arrays["G"] = arrays["G"].reshape(rows, n)
    return arrays, tags


def trace_packing(inst, settings: OSQPSettings) -> dict:
    """How `SimplexQP.solve` fills OSQP's arrays for ``inst``.

    Returns, per target array (Px, Ax, q, l, u), ``template`` (its values
    with the input-fed entries zeroed) and ``copies``: a list of (target
    index, source name, flat source index). H and G are read C-order
    (``H[i, j]`` is ``i * n + j``). Raises RuntimeError if the packing is not
    plain copies into fixed positions (then this generator cannot mirror it).
    """
    traces = []
    for base in (1.0e6, -3.0e7):
        qp = inst.simplex_qp(settings)
        rec = _Recorder()
        qp.solver = rec
        qp._acceptable = lambda *data: True  # the tags are no convex problem; only where they land matters
        arrays, tags = _tagged_inputs(inst.n, inst.rows, base)
        qp.solve(arrays["H"], arrays["f"], arrays["G"], arrays["lo"], arrays["hi"])
        if rec.data is None or set(rec.data) != set(_TARGETS):
            raise RuntimeError(
                f"SimplexQP.solve no longer updates exactly {_TARGETS}; update robotmpc.native.qp_codegen"
            )
        out = {}
        for t in _TARGETS:
            vals = rec.data[t]
            template = vals.copy()
            copies = []
            for i, v in enumerate(vals.tolist()):
                if v in tags:
                    copies.append((i, *tags[v]))
                    template[i] = 0.0
            out[t] = {"template": template, "copies": copies}
        traces.append(out)
    # A value computed from the inputs (rather than copied) differs between
    # the two tag sets, and so does a template value that happened to equal
    # a tag.
    a, b = traces
    for t in _TARGETS:
        if a[t]["copies"] != b[t]["copies"] or not np.array_equal(a[t]["template"], b[t]["template"]):
            raise RuntimeError(
                f"SimplexQP.solve does not fill OSQP's {t} by plain copies into fixed "
                "positions: robotmpc.native.qp_codegen cannot mirror it"
            )
    return a


# ------------------------------------------------------- AMD orderings
_INT_ARRAY = r"OSQPInt {name}\[(\d+)\] = \{{([^}}]*)\}}"


def _parse_int_array(text: str, name: str) -> list[int]:
    match = re.search(_INT_ARRAY.format(name=re.escape(name)), text)
    if match is None:
        raise RuntimeError(f"OSQP's generated workspace has no array {name}; update robotmpc.native.qp_codegen")
    values = [int(v) for v in match.group(2).replace("\n", " ").split(",") if v.strip()]
    if len(values) != int(match.group(1)):
        raise RuntimeError(f"could not parse {name} from OSQP's generated workspace")
    return values


def _workspace_patterns(text: str, prefix: str) -> dict:
    names = ("P_csc_p", "P_csc_i", "A_csc_p", "A_csc_i")
    return {name: _parse_int_array(text, f"{prefix}data_{name}") for name in names}


@cache
def amd_order(P_indptr: tuple, P_indices: tuple, k: int) -> tuple[int, ...]:
    """OSQP's own AMD ordering of the KKT matrix ``[P + sigma I, A'; A,
    -D]`` for a P of this upper-triangular pattern and a structurally dense
    A of ``k`` rows: the matrix polish() factors when ``k`` constraints are
    active (the pattern of the reduced A does not depend on which ones).
    Read from the workspace OSQP writes for such a problem (the ordering is
    not otherwise exposed)."""
    nv = len(P_indptr) - 1
    cols = np.repeat(np.arange(nv), np.diff(P_indptr))
    values = np.where(np.asarray(P_indices) == cols, nv + 1.0, 0.5)  # diagonally dominant: positive definite
    P = sp.csc_matrix((values, list(P_indices), list(P_indptr)), shape=(nv, nv))
    A = sp.csc_matrix(np.ones((k, nv)))
    solver = osqp.OSQP()
    solver.setup(P, np.zeros(nv), A, -np.ones(k), np.ones(k), verbose=False)
    with tempfile.TemporaryDirectory(prefix="robotmpc-amd-") as tmp:
        solver.codegen(
            tmp,
            extension_name=None,
            include_codegen_src=False,
            force_rewrite=True,
            prefix="amd_",
            compile=False,
            **EMBEDDED,
        )
        text = (Path(tmp) / "amd_workspace.c").read_text()
    order = _parse_int_array(text, "amd_linsys_P")
    if sorted(order) != list(range(nv + k)):
        raise RuntimeError(f"OSQP's KKT ordering for k = {k} is not a permutation of {nv + k}")
    pattern = _workspace_patterns(text, "amd_")
    if pattern["P_csc_p"] != list(P_indptr) or pattern["P_csc_i"] != list(P_indices):
        raise RuntimeError("OSQP changed the pattern of P; update robotmpc.native.qp_codegen")
    return tuple(order)


def polish_orders(workspace_text: str, prefix: str, nv: int, m: int) -> dict:
    """The AMD orderings polish() would use, for k = 1 .. m active rows."""
    pat = _workspace_patterns(workspace_text, prefix)
    if pat["A_csc_p"] != list(range(0, m * nv + 1, m)) or pat["A_csc_i"] != list(range(m)) * nv:
        raise RuntimeError(
            "A is not structurally dense in OSQP's workspace: the polish orderings would depend "
            "on which rows are active; update robotmpc.native.qp_codegen"
        )
    key = (tuple(pat["P_csc_p"]), tuple(pat["P_csc_i"]))
    return {"key": key, "orders": [amd_order(*key, k) for k in range(1, m + 1)]}


STAMP = re.compile(r"This file was autogenerated by OSQP on .*")


def normalise(path: Path) -> None:
    """Drop OSQP's generation timestamp so identical problems give identical
    sources (and builds)."""
    text = path.read_text()
    path.write_text(
        STAMP.sub(f"This file was autogenerated by OSQP {osqp.__version__} (robotmpc.native.qp_codegen)", text)
    )


# Appended to each OSQP workspace file: the instance's whole mutable state
# (every object OSQP's codegen defines there) saved to and loaded from a
# caller's buffer, so several contexts can share one workspace in turn
# (robotmpc/native/csrc/cycle.c). Pointers inside the structs always point at the
# same globals, so a byte copy is exact.
_STATE_C = """
/* ---- robotmpc: save / load this instance's state (robotmpc.native.qp_codegen) ---- */
#include <string.h>
static const struct {{ void* at; size_t bytes; }} {p}state_objects[{count}] = {{
{entries}
}};
size_t {p}state_bytes(void) {{
  size_t total = 0;
  for (int i = 0; i < {count}; ++i) total += {p}state_objects[i].bytes;
  return total;
}}
void {p}state_save(unsigned char* out) {{
  for (int i = 0; i < {count}; ++i) {{
    memcpy(out, {p}state_objects[i].at, {p}state_objects[i].bytes);
    out += {p}state_objects[i].bytes;
  }}
}}
void {p}state_load(const unsigned char* in) {{
  for (int i = 0; i < {count}; ++i) {{
    memcpy({p}state_objects[i].at, in, {p}state_objects[i].bytes);
    in += {p}state_objects[i].bytes;
  }}
}}
"""
_GLOBAL = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\s+([A-Za-z_][A-Za-z0-9_]*)\s*(\[\d+\])?\s*[=;]", re.M)


def append_state_functions(path: Path, prefix: str) -> None:
    text = path.read_text()
    names = [m.group(1) for m in _GLOBAL.finditer(text) if m.group(1).startswith(prefix)]
    if f"{prefix}solver" not in names or len(names) != len(set(names)):
        raise RuntimeError(
            f"could not list the objects of OSQP's workspace {path.name}; update robotmpc.native.qp_codegen"
        )
    entries = ",\n".join(f"  {{(void*)&{n}, sizeof {n}}}" for n in names)
    path.write_text(text + _STATE_C.format(p=prefix, count=len(names), entries=entries))
