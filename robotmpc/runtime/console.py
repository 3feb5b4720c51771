"""Terminal output of the long-running commands: progress and tables, by `rich`.

On a terminal a live progress bar (stderr) and a boxed table (stdout); when
the output is a file or a pipe, no bar and a plain-text table, so logs stay
readable.

`StageLines` is the commands' per-stage progress (``robotmpc reproduce``):
one line per stage on stderr, redrawn in place with ``\r`` on a terminal,
plain milestone lines (every 10 % and at the end, with the elapsed time) in a
log or a pipe, nothing when quiet. Library functions never print it: they
draw `progress` bars, which `reporting` routes to such a callback.
"""

from __future__ import annotations

import argparse
import contextvars
import logging
import shutil
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager

from rich import box
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table
from rich.text import Text


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and examples as written; option help wrapped at spaces
    only, so a comma-separated list or a file name is never cut at a hyphen."""

    def _split_lines(self, text, width):
        import textwrap

        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False, break_long_words=False)


class Parser(argparse.ArgumentParser):
    """An `argparse.ArgumentParser` whose usage errors are one line.

    argparse prints the usage and then the error, two lines or more; this
    parser prints ``<prog>: error: <message> (see <prog> --help)`` on stderr
    and exits with code 2, as every other user-facing error of robotmpc.
    Its subcommands' parsers are of this class too.
    """

    def error(self, message: str):
        """Print ``message`` as one line on stderr and exit with code 2.

        Parameters
        ----------
        message : str
            What argparse found wrong.
        """
        one_line = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {one_line} (see {self.prog} --help)\n")


class _Bar:
    """What `progress` yields: ``bar.advance(n=1, note="")`` (or ``bar()``)."""

    def __init__(self, progress=None, task=None, description: str = ""):
        self._p, self._t, self._d = progress, task, description

    def advance(self, n: int = 1, note: str = "") -> None:
        if self._p is not None:
            self._p.update(self._t, advance=n, description=f"{self._d} {note}".rstrip() if note else None)

    __call__ = advance


class _ReportedBar(_Bar):
    """A `progress` bar told to a `reporting` callback instead of drawn."""

    def __init__(self, report: Callable[..., None], label: str, total: int):
        self._report, self._label, self._total, self._done = report, label, total, 0
        report(label, 0, total, "")

    def advance(self, n: int = 1, note: str = "") -> None:
        self._done = min(self._total, self._done + n)
        self._report(self._label, self._done, self._total, note)

    __call__ = advance

    def finish(self) -> None:
        if self._done < self._total:  # a bar whose total was an upper bound
            self._done = self._total
            self._report(self._label, self._done, self._total, "")


# (callback, stage, labels used so far) of the innermost `reporting` block.
_REPORTING: contextvars.ContextVar = contextvars.ContextVar("robotmpc_reporting", default=None)


@contextmanager
def reporting(report: Callable[..., None] | None, stage: str | None = None):
    """Route the `progress` bars drawn inside the block to ``report``.

    Parameters
    ----------
    report : callable or None
        ``report(stage, done, total, note)`` (a `StageLines`); None leaves
        the bars as they are.
    stage : str, optional
        The stage the bars belong to: a bar described as the stage reports
        as ``stage``, another as ``"stage (description)"``, a label met again
        gets a number (``"robustness (sweep 2)"``). None: each bar's own
        description.
    """
    if report is None:
        yield
        return
    token = _REPORTING.set((report, stage, {}))
    try:
        yield
    finally:
        _REPORTING.reset(token)


def _label(stage: str | None, description: str, seen: dict) -> str:
    base = description if stage is None or description == stage else f"{stage} ({description})"
    seen[base] = seen.get(base, 0) + 1
    if seen[base] == 1:
        return base
    return f"{base[:-1]} {seen[base]})" if base.endswith(")") else f"{base} {seen[base]}"


@contextmanager
def progress(total: int, description: str, enabled: bool = True):
    """``with progress(n, "study") as bar: ... bar.advance(note="...")`` (one
    unit done; ``bar()`` is the same).

    Inside a `reporting` block (and ``enabled``) each step is told to its
    callback; otherwise drawn on stderr when it is a terminal and
    ``enabled``, and nothing is drawn when it is not.
    """
    routed = _REPORTING.get()
    if enabled and routed is not None:
        report, stage, seen = routed
        bar = _ReportedBar(report, _label(stage, description, seen), max(1, total))
        yield bar
        bar.finish()
        return
    console = Console(stderr=True)
    if not (enabled and console.is_terminal):
        yield _Bar()
        return
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, transient=False) as p:
        yield _Bar(p, p.add_task(description, total=max(1, total)), description)


def print_table(title: str, columns: list[str], rows: list[list[str]], one_line: bool = False) -> None:
    """A table on stdout (boxed on a terminal, plain text otherwise).

    Parameters
    ----------
    title : str
    columns : list of str
        Headers (all empty: no header row).
    rows : list of list
        Cells, shown as plain text (no rich markup: ``[rad]`` stays ``[rad]``).
    one_line : bool
        Keep each row on one line: the last column is cut with an ellipsis
        to the terminal's width (80 columns when not a terminal) instead of
        wrapped.
    """
    console = Console()
    table = Table(
        title=Text(title), box=box.SIMPLE_HEAVY if console.is_terminal else box.ASCII, show_header=any(columns)
    )
    widths = [max([len(c)] + [len(str(r[i])) for r in rows]) for i, c in enumerate(columns)]
    for i, c in enumerate(columns):
        last = i == len(columns) - 1
        if one_line:
            # One line per row: every column but the last keeps its width; the last gets the rest, cut.
            rest = console.width - sum(widths[:-1]) - 3 * len(columns) - 1
            w = max(8, rest) if last else widths[i]
            table.add_column(Text(c), no_wrap=True, min_width=None if last else w, max_width=w, overflow="ellipsis")
        else:
            table.add_column(Text(c))
    for r in rows:
        table.add_row(*(Text(str(v)) for v in r))
    console.print(table)


def _clock(seconds: float) -> str:
    m, s = divmod(int(seconds), 60)
    return f"{m}:{s:02d}" if m else f"{seconds:.1f} s"


class StageLines:
    """Per-stage progress on stderr: a callback ``lines(stage, done, total, note="")``.

    On a terminal the stage's line is redrawn in place (``\r``) and ended
    when the stage reaches its total or another stage starts; a log line of
    the ``robotmpc`` logger printed meanwhile first clears it. Otherwise
    (a file, a pipe, CI) one plain line when a stage starts, at every
    ``step`` percent it passes and at its end, each with the elapsed time.
    Quiet: nothing at all.

    Parameters
    ----------
    stream : file, optional
        Where to write (default: ``sys.stderr`` at the time of each write).
    quiet : bool
        Write nothing.
    tty : bool, optional
        Draw in place (default: whether ``stream`` is a terminal).
    prefix : str
        Put before each line (e.g. ``"reproduce: "``).
    step : int
        The milestones' spacing [%] when not drawn in place.
    clock : callable
        Seconds, for the elapsed times (default `time.monotonic`).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> lines = StageLines(out, tty=False, clock=lambda: 0.0)
    >>> for i in range(3):
    ...     lines("runs", i, 2)
    >>> print(out.getvalue(), end="")
    runs: 0/2 (0%) started
    runs: 1/2 (50%) after 0.0 s
    runs: 2/2 (100%) done in 0.0 s
    """

    def __init__(
        self,
        stream=None,
        quiet: bool = False,
        tty: bool | None = None,
        prefix: str = "",
        step: int = 10,
        clock: Callable[[], float] = time.monotonic,
    ):
        self._stream, self.quiet, self._tty, self.prefix = stream, quiet, tty, prefix
        self.step, self._clock = max(1, int(step)), clock
        self._stage: str | None = None
        self._t0 = 0.0
        self._milestone = -1
        self._open = False  # a terminal line drawn and not ended
        self._filter = None

    @property
    def stream(self):
        return self._stream if self._stream is not None else sys.stderr

    @property
    def tty(self) -> bool:
        if self._tty is not None:
            return self._tty
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def __call__(self, stage: str, done: int, total: int, note: str = "") -> None:
        """Tell that ``stage`` has ``done`` of ``total`` units done.

        Parameters
        ----------
        stage : str
            A new name starts a new line (the previous stage's is ended).
        done, total : int
        note : str
            What was done last (shown on a terminal only).
        """
        if self.quiet:
            return
        total = max(1, int(total))
        done = max(0, min(int(done), total))
        if stage != self._stage:
            self._end()
            self._stage, self._t0, self._milestone = stage, self._clock(), -1
        elapsed = self._clock() - self._t0
        pct = 100 * done // total
        if self.tty:
            self._draw(stage, done, total, pct, elapsed, note)
            if done == total:
                self._end()
            return
        milestone = pct // self.step
        if milestone > self._milestone or (done == total and self._milestone < 100):
            self._milestone = 100 if done == total else milestone
            when = (
                "started"
                if done == 0
                else (f"done in {_clock(elapsed)}" if done == total else f"after {_clock(elapsed)}")
            )
            self._write(f"{self.prefix}{stage}: {done}/{total} ({pct}%) {when}\n")

    def _draw(self, stage, done, total, pct, elapsed, note) -> None:
        width = shutil.get_terminal_size((80, 24)).columns - 1
        filled = 20 * done // total
        line = f"{self.prefix}{stage} [{'#' * filled}{'.' * (20 - filled)}] {done}/{total} {pct:3d}% {_clock(elapsed)}"
        line = f"{line}  {note}" if note else line
        self._write("\r" + line[:width] + "\x1b[K")
        if not self._open:
            self._open = True
            self._filter = self._clear_before_log
            logging.getLogger("robotmpc").addFilter(self._filter)

    def _clear_before_log(self, record) -> bool:
        # A log line while a line is drawn: clear it, so the log line starts at column 0.
        if self._open:
            self._write("\r\x1b[K")
        return True

    def _end(self) -> None:
        if self._open:
            self._write("\n")
            self._open = False
        if self._filter is not None:
            logging.getLogger("robotmpc").removeFilter(self._filter)
            self._filter = None

    def _write(self, text: str) -> None:
        self.stream.write(text)
        self.stream.flush()

    def close(self) -> None:
        """End the line drawn, if any (the stage was left unfinished)."""
        self._end()
        self._stage = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
