"""Where a controller's cycles run: the generated C cycle or the Python pipeline, and the fall-back.

`open_backend` chooses the backend of a `robotmpc.control.base.Controller`
(``"c"`` unless the arm or the linear algebra is the user's own), opens its
C cycle (`robotmpc.control.cycle_c.CCycle`) and, when none is built for the
arm and layout, warns and falls back to the Python pipeline. `compute_c`
runs one cycle in C and reports the C's errors as the Python pipeline does.
The pipeline itself is `robotmpc.control.base`.
"""

from __future__ import annotations

import warnings

from ..model.contract import InputError
from ..model.params import ArmParams
from ..native.arm import Arm
from ..native.manifest import NotBuiltError
from .cycle_c import CONTROLLER_IDS, ERR_RICCATI, ERR_STEIN, CCycle, CycleError
from .inputs import caller_level, model_pair
from .linalg import CycleLinearAlgebra, not_converged
from .result import ControlResult

NOT_CONVERGED = {ERR_RICCATI: "Riccati", ERR_STEIN: "cost matrix's Stein"}  # rmpc_error -> solver

BACKENDS = ("c", "python")  # where a cycle runs: the generated C, or this pipeline


def open_backend(name: str, config, arm, linalg, directory, backend: str | None) -> tuple[str, CCycle | None]:
    """``(backend, C cycle or None)`` of controller ``name`` (see the
    ``backend`` parameter of `robotmpc.control.base.Controller`)."""
    own_model = arm is not None and not isinstance(arm, Arm)
    if backend is None:
        own_linalg = linalg is not None and not isinstance(linalg, CycleLinearAlgebra)
        backend = "python" if own_model or own_linalg else "c"
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    cycle = None
    if backend == "c":
        if name not in CONTROLLER_IDS:
            raise ValueError(f"backend 'c': {name} has no C cycle")
        if own_model:
            raise ValueError(
                f"backend 'c' linearises the arm in C from its parameters: give a robotmpc.Arm, not "
                f"a {type(arm).__name__} (or backend='python', which calls its linearize)"
            )
        params = arm.params if arm is not None else ArmParams()
        # The arm's build directory holds its cycles too (the linear algebra stays where directory says).
        cycle_dir = directory if directory is not None or arm is None else getattr(arm, "directory", None)
        try:
            cycle = CCycle(params, name, config, cycle_dir, getattr(arm, "build", "auto"))
        except NotBuiltError:
            # Same answers (tests/test_cycle_c_equivalence.py), only slower: say so.
            warnings.warn(
                f"{name}: no C cycle is built for this arm and controller layout (horizon "
                f"{config.horizon}, policy {config.policy.value}, state bounds "
                f"{'on' if config.has_state_bounds else 'off'}); running the Python pipeline, "
                f"which gives the same answers. Build it with robotmpc.native.cycle_codegen.build_cycle("
                f"arm.params, config, directory)",
                RuntimeWarning,
                stacklevel=caller_level(),
            )
            backend = "python"
    return backend, cycle


def compute_c(
    cycle: CCycle, arm, nx: int, nu: int, period, dx, u_nominal, x, u_prev, model, x_nominal
) -> ControlResult:
    """The cycle in C. Its internal errors (no valid command): an unconverged
    solve as the Python pipeline's InputError naming the model, others as
    FloatingPointError."""
    try:
        if model is None:
            if arm is None:
                raise InputError(
                    "model", "=(A, B) is needed, or construct the controller with an arm and give x and u_prev"
                )
            if x is None or u_prev is None:
                raise InputError("x", "and u_prev are needed to linearise (or give model=(A, B))")
            return cycle.cycle(dx, x, u_prev, u_nominal, x_nominal)
        A, B = model_pair(model, nx, nu, period)
        return cycle.cycle_model(dx, A, B, u_nominal, x_nominal)
    except CycleError as exc:
        if exc.error in NOT_CONVERGED:  # the model's: as the Python pipeline says it
            raise not_converged(NOT_CONVERGED[exc.error]) from None
        raise FloatingPointError(str(exc)) from None
