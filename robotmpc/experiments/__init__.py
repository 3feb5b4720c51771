"""What is run and reported: scenarios, the paper's reproduction, sweeps, maps, studies.

Holds the scenario files and their loader (`scenarios`), run records
(`runs`), the reproduction and its claims (`reproduce`, `beyond`), the
amplitude sweep (`sweep`), the robustness study (`robustness`), margin maps
(`margin_map`), the Monte-Carlo study (`study`, `study_file`), what a worker
runs (`tasks`) and the figures (`figures`).

May import: `robotmpc.sim`, `robotmpc.control`, `robotmpc.build`,
`robotmpc.problem`, `robotmpc.model`, `robotmpc.runtime`.
"""
