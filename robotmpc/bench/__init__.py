"""Measurements of the controllers: latency, the pure-C floor, the stress run.

Holds the latency benchmark (`latency`: ``robotmpc bench``; its printed
report, `report`), the pure-C
replay of the paper's cycles (`floor`) and the seeded stress run with
injected faults (`stress`: ``robotmpc stress``).

May import: `robotmpc.experiments` and everything below it.
"""
