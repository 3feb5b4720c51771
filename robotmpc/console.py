"""Terminal output of the long-running commands: progress and tables, by `rich`.

On a terminal a live progress bar (stderr) and a boxed table (stdout); when
the output is a file or a pipe, no bar and a plain-text table, so logs stay
readable.
"""

from __future__ import annotations

from contextlib import contextmanager

from rich import box
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table


@contextmanager
def progress(total: int, description: str, enabled: bool = True):
    """``with progress(n, "study") as advance: ... advance()`` (one task done).

    Drawn on stderr when it is a terminal and ``enabled``; otherwise
    ``advance`` does nothing.
    """
    console = Console(stderr=True)
    if not (enabled and console.is_terminal):
        yield lambda n=1: None
        return
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=False) as bar:
        tid = bar.add_task(description, total=total)
        yield lambda n=1: bar.advance(tid, n)


def print_table(title: str, columns: list[str], rows: list[list[str]]) -> None:
    """A table on stdout (boxed on a terminal, plain text otherwise)."""
    console = Console()
    table = Table(title=title, box=box.SIMPLE_HEAVY if console.is_terminal else box.ASCII)
    for c in columns:
        table.add_column(c)
    for r in rows:
        table.add_row(*r)
    console.print(table)
