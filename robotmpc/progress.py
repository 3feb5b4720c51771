"""A dependency-free terminal progress bar (stderr)."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress(total, "label") as p: ... p.advance()``; draws on a
    terminal, prints one final line otherwise."""

    def __init__(self, total: int, label: str, stream=None, width: int = 30):
        self.total = max(1, total)
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.done = 0
        self.t0 = time.perf_counter()
        self.tty = getattr(self.stream, "isatty", lambda: False)()

    def advance(self, n: int = 1, note: str = "") -> None:
        self.done += n
        if self.tty:
            frac = min(1.0, self.done / self.total)
            bar = "#" * int(frac * self.width)
            self.stream.write(f"\r{self.label} [{bar:<{self.width}}] {self.done}/{self.total} {note:<30.30}")
            self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        end = "\n" if self.tty else ""
        self.stream.write(f"{end}{self.label}: {self.done}/{self.total} in {time.perf_counter() - self.t0:.1f} s\n")
        self.stream.flush()
