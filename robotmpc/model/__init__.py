"""Describe: the arm and what every entry accepts, as data and symbols.

Holds the arm's parameters (`params.ArmParams`), its symbolic model in
CasADi (`symbolic`: forward dynamics, Newton-Euler, the discrete step), the
controllers' linear algebra as CasADi functions (`linalg_symbolic`) and the
input contract (`contract`: the bounds and `InputError`).

May import: nothing of robotmpc but `robotmpc.runtime` (it needs none).
"""
