"""The control problem as both the controllers and the generators see it.

Holds the controllers' configuration (`config.ControllerConfig`; the
values it holds, `settings.OSQPSettings`, `settings.InfeasibilityPolicy`,
`settings.RolloutScope`), the layout constants that the C
compiles in (`layout`: sizes, the compact QP's row slots, the deadline's
reserve, the tie tolerances), the (alpha, beta) QP on OSQP (`qp.SimplexQP`
and the deadline's cost model) and the MPC peer's sparse QP (`mpc_qp`).
It sits below `robotmpc.native` and `robotmpc.control`, so the generators read
what the controllers use without importing them.

May import: `robotmpc.model`, `robotmpc.runtime`.
"""
