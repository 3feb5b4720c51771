"""Terminal output of the long-running commands: progress and tables, by `rich`.

On a terminal a live progress bar (stderr) and a boxed table (stdout); when
the output is a file or a pipe, no bar and a plain-text table, so logs stay
readable.
"""

from __future__ import annotations

import argparse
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


@contextmanager
def progress(total: int, description: str, enabled: bool = True):
    """``with progress(n, "study") as bar: ... bar.advance(note="...")`` (one
    unit done; ``bar()`` is the same).

    Drawn on stderr when it is a terminal and ``enabled``; otherwise
    nothing is drawn.
    """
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
