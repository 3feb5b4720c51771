"""What of `robotmpc reproduce`'s results is pinned in ``paper.toml``, and how it is compared.

`pinned_view` picks the published numbers out of a ``robotmpc.reproduce/1``
results dict (it computes nothing: every value is copied from the results).
`compare` lists the differences between a fresh view and the pinned one under
`TOLERANCES`. Both the test (`tests/test_pinned_results.py`) and the
regeneration command (`tests/pinned/regenerate.py`, ``make pin``) use them.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

PINNED_FILE = Path(__file__).resolve().parent / "paper.toml"
SCHEMA = "robotmpc.pinned/1"

# The runs are deterministic: on one machine they repeat bit for bit. The
# tolerances allow for another BLAS, compiler or CPU reordering floating-point
# sums (seen: nothing above 1e-12 relative), and are far below any change of
# behaviour: a one-period difference in any run moves J by more than 1e-4
# relative, and the sweep's bisection resolves 2e-5 in amplitude.
TOLERANCES = {
    "J_rel": 1e-6,  # J and every other cost, relative
    "error_abs": 1e-6,  # tracking errors [rad]
    "value_abs": 1e-6,  # any other float (times [s], alpha, percentages, amplitudes [rad/s per period])
}
RUN_KEYS = (
    "controller",
    "verdict",
    "saturated_steps",
    "infeasible_steps",
    "max_tracking_error",
    "final_tracking_error",
    "J",
)


def pinned_view(results: dict) -> dict:
    """The pinned subset of a ``robotmpc.reproduce/1`` results dict (with the sweep)."""
    view = {"schema": SCHEMA, "scenarios": {}, "claims": {}, "sweep": {}}
    for run in results["runs"]:
        s = run["summary"]
        view["scenarios"][run["scenario"]] = {"controller": run["controller"], **{k: s[k] for k in RUN_KEYS[1:]}}
    for claim in results["claims"]:
        numbers = {k: v for k, v in claim["numbers"].items() if v is not None}
        view["claims"][claim["id"]] = {"holds": claim["holds"], "numbers": numbers}
    sweep = results.get("sweep")
    if sweep is None:
        raise ValueError("the pinned results need the sweep: run reproduce with it")
    for wname, w in sweep["windows"].items():
        win = {"t_on": w["t_on"], "t_off": w["t_off"]}
        for ctrl, (lo, hi) in w["brackets"].items():
            grid = w["grid"][ctrl]
            win[ctrl] = {"limit": lo, "unstable_at": hi, "grid": _runs_of(grid["amplitude"], grid["verdict"])}
        view["sweep"][wname] = win
    return view


def _runs_of(amplitudes: list[float], verdicts: list[str]) -> str:
    """The sweep grid's verdicts as runs, "0.00-0.28 stable; 0.30 excursion; ..."
    (exact and short enough to read in a diff)."""
    parts, start = [], 0
    for i in range(1, len(verdicts) + 1):
        if i == len(verdicts) or verdicts[i] != verdicts[start]:
            a, b = amplitudes[start], amplitudes[i - 1]
            parts.append(f"{a:.2f}{'' if i - 1 == start else f'-{b:.2f}'} {verdicts[start]}")
            start = i
    return "; ".join(parts)


def _tolerance(key: str) -> tuple[float, float]:
    """(relative, absolute) tolerance for a float under ``key``."""
    if key.startswith("J") or key == "J":
        return TOLERANCES["J_rel"], 0.0
    if "tracking_error" in key:
        return 0.0, TOLERANCES["error_abs"]
    return 0.0, TOLERANCES["value_abs"]


def compare(fresh, pinned, where: str = "") -> list[str]:
    """Differences between ``fresh`` and ``pinned`` (nested dicts/lists), as lines.

    Strings, booleans and integers must be equal; floats within the
    tolerance of their key (`_tolerance`); a key present on one side only
    is a difference.
    """
    if isinstance(pinned, dict) and isinstance(fresh, dict):
        out = []
        for k in sorted(set(pinned) | set(fresh)):
            path = f"{where}.{k}" if where else k
            if k not in fresh:
                out.append(f"{path}: pinned {pinned[k]!r}, missing from the fresh run")
            elif k not in pinned:
                out.append(f"{path}: new in the fresh run ({fresh[k]!r}), not pinned")
            else:
                out += compare(fresh[k], pinned[k], path)
        return out
    if isinstance(pinned, list) and isinstance(fresh, list):
        if len(pinned) != len(fresh):
            return [f"{where}: {len(fresh)} entries, pinned {len(pinned)}"]
        return [line for i, (a, b) in enumerate(zip(fresh, pinned)) for line in compare(a, b, f"{where}[{i}]")]
    key = where.rsplit(".", 1)[-1].split("[")[0]
    both_float = isinstance(pinned, float) and isinstance(fresh, (int, float)) and not isinstance(fresh, bool)
    if both_float:
        rel, abs_ = _tolerance(key)
        if math.isclose(fresh, pinned, rel_tol=rel, abs_tol=abs_):
            return []
        return [f"{where}: {fresh!r}, pinned {pinned!r} (tolerance rel {rel:g}, abs {abs_:g})"]
    if type(fresh) is not type(pinned) or fresh != pinned:
        return [f"{where}: {fresh!r}, pinned {pinned!r}"]
    return []


def load_pinned(path: Path = PINNED_FILE) -> dict:
    data = tomllib.loads(path.read_text())
    if data.get("schema") != SCHEMA:
        raise ValueError(f"{path}: schema must be {SCHEMA!r}, got {data.get('schema')!r}")
    return data
