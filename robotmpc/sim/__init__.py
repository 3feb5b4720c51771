"""The closed loop: a planned trajectory, disturbances, plants, and the loop that flies them.

Holds the quintic trajectory and its inverse-dynamics torques
(`trajectory`), the disturbances (`disturbance`), the loop (`simulation`:
`simulate`), its records, verdicts and measures (`outcome`), the measurement
supervisor (`supervisor`) and the plants (`plants`: the model's RK4 and
MuJoCo).

May import: `robotmpc.control`, `robotmpc.native`, `robotmpc.problem`,
`robotmpc.model`, `robotmpc.runtime`.
"""
