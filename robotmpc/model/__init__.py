"""Describe: the arm and what every entry accepts, as data and symbols.

Holds the arm's parameters (`params.ArmParams`), its symbolic model in
CasADi (`symbolic`: forward dynamics, Newton-Euler, the discrete step), any
serial arm as data read from its URDF (`robot.Robot`, `urdf.read_urdf`, the
tree and its chain in `urdf_tree`) and
its rigid-body model (`rigid_body`: RNEA, the mass matrix, forward dynamics
and their Jacobians; `robot_functions`: the compiled function set; `payload`:
a mass on the last link lumped into its body), the
controllers' linear algebra as CasADi functions (`linalg_symbolic`; the
algorithms themselves, `linalg_algorithms`) and the
input contract (`contract`: the bounds and `InputError`).

May import: nothing of robotmpc but `robotmpc.runtime` (it needs none).
"""
