"""Writing output files whole or not at all.

Every file robotmpc writes (run records, results, tables, figures, benchmark
reports) goes through here: the content is written to a temporary file in
the same directory, flushed to disk, and renamed over the target with
`os.replace`, which is atomic on POSIX. A process killed at any moment
leaves either the old file, or the new one complete, never a truncated one
(a leftover ``.<name>.*.tmp`` at worst).
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | Path):
    """A temporary path beside ``path`` (same suffix, so tools that infer a
    format from it still can) to write to; renamed over ``path`` when the
    block ends without an exception, removed otherwise."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> Path:
    """``path`` with ``text`` (UTF-8), atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """``path`` with ``data``, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)
