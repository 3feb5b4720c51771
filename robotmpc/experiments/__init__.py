"""What is run and reported: scenarios, the paper's reproduction, sweeps, maps, studies.

Holds the scenario files and their loader (`scenarios`; their keys and
errors, `scenario_schema`; the bundled files by name, `bundled_scenarios`), run records
(`runs`), the reproduction and its claims (`reproduce`, `beyond`), the
amplitude sweep (`sweep`), the robustness study (`robustness`), margin maps
(`margin_map`, and their tables, `map_tables`), the Monte-Carlo study
(`study`, `study_file`), what a worker runs (`tasks`) and the figures
(`figures`, with their palette and titles in `figure_style`).

May import: `robotmpc.sim`, `robotmpc.control`, `robotmpc.native`,
`robotmpc.problem`, `robotmpc.model`, `robotmpc.runtime`.
"""
