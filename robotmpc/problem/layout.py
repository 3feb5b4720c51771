"""The controllers' layout constants, shared by the controllers and the C generators.

Sizes, the compact QP's row slots, the deadline's reserve and the tie
tolerances of the recovery: the controllers (`robotmpc.control`) read them
and the generators (`robotmpc.build.cycle_codegen`, `robotmpc.build.qp_codegen`)
compile them into the C cycle, so they live here, below both. This module
is a description of the generated code: its text is in the cycle's and the
QP libraries' description hash (`robotmpc.build.description`).
"""

NX, NU = 4, 2  # the paper arm's state [q1, dq1, q2, dq2] and input [u1, u2]
QP_ROW_SLOTS = 12  # rows of the compact OSQP instance
# The deadline's reserve for a cycle's work outside the QP solves (linearise,
# gains, cost matrix, rows): what ControllerConfig.deadline_us leaves them [ns].
DEADLINE_RESERVE_NS = 100_000
# Ties when a candidate is chosen (recovery and the saturate policy): costs
# within TIE_REL of the cheapest (relative), violations within TIE_VIOL of the
# smallest (absolute), are equal, and the earlier candidate in the fixed order
# wins. Equal costs are structural, not rare: when the tail is the zero state
# (the plan before was the LQ one at dx = 0), alpha and beta are the same
# direction and every point has a mirror of the same cost, whose rounding
# differs between numpy's BLAS kernels (Intel, AMD) and the C cycle.
TIE_REL = 1e-9
TIE_VIOL = 1e-9
