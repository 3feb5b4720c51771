"""How closely the C and Python backends agree on the six paper runs.

Usage: python benchmarks/backend_agreement.py

For each paper scenario, its controller and the full-MPC peer fly it on both
backends (fresh controllers); prints whether every cycle's status is equal,
the largest difference of the commanded torque [N m], of alpha and beta, and
the relative difference of J. tests/test_cycle_c_equivalence.py asserts the
bounds (1e-7 N m, 1e-6, 1e-8); this prints what is actually reached.
"""

from __future__ import annotations

import sys

import numpy as np

from robotmpc import Arm
from robotmpc.control import CycleLinearAlgebra
from robotmpc.control.interpolation import CONTROLLERS
from robotmpc.control.mpc import MPC
from robotmpc.experiments.scenarios import paper_scenarios
from robotmpc.sim.simulation import simulate


def main() -> int:
    scenarios = paper_scenarios()
    arm, la = Arm(scenarios[0].arm), CycleLinearAlgebra()
    print(f"{'scenario':<10} {'controller':<10} {'status':>7} {'max |du|':>10} {'max |alpha|,|beta|':>19} {'J rel':>9}")
    worst = 0.0
    for sc in scenarios:
        for name in (sc.controller, "mpc"):
            cls = MPC if name == "mpc" else CONTROLLERS[name]
            runs = [
                simulate(
                    arm,
                    cls(sc.controller_config, arm=arm, linalg=la, backend=b),
                    sc.trajectory,
                    sc.disturbance,
                    sc.duration,
                    sc.stability,
                )
                for b in ("python", "c")
            ]
            a, c = (r.trace for r in runs)
            du = float(np.abs(c.u_command - a.u_command).max())
            ab = float(max(np.abs(c.alpha - a.alpha).max(), np.abs(c.beta - a.beta).max()))
            rel = abs(runs[1].summary.J / runs[0].summary.J - 1.0)
            worst = max(worst, du)
            print(
                f"{sc.name:<10} {name:<10} {'same' if a.status == c.status else 'DIFFER':>7} {du:>10.2e} "
                f"{ab:>19.2e} {rel:>9.1e}"
            )
    return 0 if worst <= 1e-7 else 1


if __name__ == "__main__":
    sys.exit(main())
