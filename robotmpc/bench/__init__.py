"""Measurements of the controllers: latency, the pure-C floor, the stress run.

Holds the latency benchmark (`latency`: ``robotmpc bench``; its printed
report, `report`), the pure-C
replay of the paper's cycles (`floor`) and the seeded stress run with
injected faults (`stress`: ``robotmpc stress``; the faulty sensor and the
watched controller with its twin, `faults`).

May import: `robotmpc.experiments` and everything below it.
"""
