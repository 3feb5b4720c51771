"""The native stage: generate, build and load the C (describe -> generate -> build -> load).

Holds the arm's and the linear algebra's code generation (`model_codegen`),
the control cycle's and the QPs' generators (`cycle_codegen`; `qp_describe`
for what a QP library is specialised on, `qp_codegen`, `qp_tracing`,
`qp_wrapper_c`), the C in ``csrc/``, the public header
`cycle_header`, the layout header `cycle_layout_header`), what defines a
build (`description`: the describing modules and the hashes), the manifest
and its load-time guard (`manifest`, `errors`, `shared_object` for the
checks before a shared object is mapped and ctypes calls over preallocated
buffers), where builds live and the build on first use (`paths`,
`locate`), every library at once (`catalogue`), and the compiled arm
itself (`arm.Arm`).

Its output goes to ``generated/`` (or the user cache); ``scripts/generate.py``
(``make codegen``) and ``robotmpc codegen`` drive it.

May import: `robotmpc.problem`, `robotmpc.model`, `robotmpc.runtime`.
"""
