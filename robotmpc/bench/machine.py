"""The machine a measurement ran on, as every record names it."""

from __future__ import annotations

import os
import platform

import numpy as np

from .._version import __version__


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    """This machine: the CPU model, its cores, the platform, Python and the
    package versions (the ``machine`` of a bench, table or machine record).

    Returns
    -------
    dict
    """
    import casadi
    import osqp
    import scipy

    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "packages": {
            "robotmpc": __version__,
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "osqp": osqp.__version__,
            "casadi": casadi.__version__,
        },
    }
