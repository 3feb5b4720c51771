"""The scenario file scenario_plant.toml from Python, with and without offset-free tracking.

From the command line the same run is ``robotmpc simulate examples/scenario_plant.toml``.
"""

import dataclasses
from pathlib import Path

import numpy as np

from robotmpc import load_scenario
from robotmpc.experiments.runs import run_scenario

scenario = load_scenario(Path(__file__).with_name("scenario_plant.toml"))
print(f"{scenario.name}: plant {scenario.plant.engine}, payload {scenario.plant.payload_kg} kg")

without = dataclasses.replace(  # the same file with [controller] offset_free = false
    scenario, controller_config=dataclasses.replace(scenario.controller_config, offset_free=False)
)
steady = {}
for label, sc in (("offset-free", scenario), ("plain LMT", without)):
    run = run_scenario(sc)
    t, x, x_nom = run.trace.t, run.trace.x, run.trace.x_nominal
    steady[label] = np.abs(x[t >= 5.5][:, 0::2] - x_nom[t >= 5.5][:, 0::2]).max()  # last 0.5 s [rad]
    s = run.summary
    print(f"{label:12s} {s.verdict:12s} J = {s.J:7.1f}, max error {s.max_tracking_error:.3f} rad", end="")
    print(f", steady error {steady[label]:.1e} rad")
    if run.trace.torque_offset is not None:  # the observer's d: the plant acts as the model driven by u + d
        print(f"{'':12s} torque error d estimated at the end: {np.round(run.trace.torque_offset[-1], 2)} N m")

assert steady["offset-free"] < 0.1 * steady["plain LMT"], "offset-free tracking did not remove the offset"
