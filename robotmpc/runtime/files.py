"""Writing output files whole or not at all.

Every file robotmpc writes (run records, results, tables, figures, benchmark
reports) goes through here. What happens depends on what the target is:

* nothing, or a regular file: the content is written to a temporary file in
  the same directory, flushed to disk, and renamed over the target with
  `os.replace`, which is atomic on POSIX. A process killed at any moment
  leaves either the old file, or the new one complete, never a truncated one
  (a leftover ``.<name>.*.tmp`` at worst);
* a symbolic link: followed to its final target, which is then treated as
  above (replaced in the target's own directory; the link stays a link);
* a named pipe (FIFO) or a character device (``/dev/null``, ``/dev/stdout``
  on a terminal or a pipe, ``/dev/full``): written through, opened and
  written in place with no rename, as ``--out /dev/stdout`` means. A write
  error there (ENOSPC on ``/dev/full``) is an `OSError`. The same for a
  link through ``/proc/<pid>/fd`` (``/dev/stdout``, ``/dev/fd/1``) to a
  regular file: that file is another process's open descriptor (the shell's
  ``> file``), which a rename would detach;
* anything else (a directory, a socket, a block device): refused with an
  `OutputPathError`, an `OSError` with a one-line message.

`check_target` applies the same rules without writing, for commands to call
before a long run.

Permissions: a new file gets ``0o666`` less the process's umask, as
``open()`` would give it. The temporary file is created with
``os.open(..., O_CREAT | O_EXCL, 0o666)``, so the kernel applies the umask
in force at that moment: nothing reads the umask (``os.umask`` can only be
read by setting it, which races with other threads creating files, and a
value read at import goes stale when the program changes it). A regular file
that is replaced keeps its permission bits (without setuid, setgid and
sticky), as an editor saving a file does: a record a user made private stays
private.
"""

from __future__ import annotations

import os
import re
import secrets
import stat
from contextlib import contextmanager
from pathlib import Path

_FD_DIR = re.compile(r"^/proc/(self|thread-self|\d+)(/task/\d+)?/fd$")
_MAX_LINKS = 40  # as the kernel's limit on a path's symbolic links


class OutputPathError(OSError):
    """An output path that robotmpc refuses to write (a directory, a socket,
    a block device, a path under a file); the message is one line."""


def _through_fd_link(path: Path) -> bool:
    """Whether following ``path``'s links passes a ``/proc/<pid>/fd/N``
    entry (``/dev/stdout``, ``/dev/fd/1``): an open descriptor, not a
    directory entry."""
    p = os.path.abspath(path)
    for _ in range(_MAX_LINKS):
        parent = os.path.realpath(os.path.dirname(p))
        if _FD_DIR.match(parent):
            return True
        here = os.path.join(parent, os.path.basename(p))
        if not os.path.islink(here):
            return False
        p = os.path.join(parent, os.readlink(here))
    return False


def _plan(path: Path) -> tuple[str, Path]:
    """``("replace", where)`` or ``("through", where)``; raises
    `OutputPathError` for a target that is neither."""
    try:
        st = os.stat(path)  # follows links
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        raise OutputPathError(f"cannot write {path}: a part of its directory is a file, not a directory") from None
    if st is not None and (stat.S_ISFIFO(st.st_mode) or stat.S_ISCHR(st.st_mode)):
        return "through", path
    if st is not None and stat.S_ISREG(st.st_mode) and _through_fd_link(path):
        return "through", path
    real = Path(os.path.realpath(path))
    if st is None or stat.S_ISREG(st.st_mode):
        return "replace", real
    kind = (
        "a directory"
        if stat.S_ISDIR(st.st_mode)
        else "a socket"
        if stat.S_ISSOCK(st.st_mode)
        else "a block device"
        if stat.S_ISBLK(st.st_mode)
        else "not a regular file"
    )
    via = f" (a link to {real})" if real != Path(os.path.abspath(path)) else ""
    raise OutputPathError(f"cannot write {path}{via}: it is {kind}; name a file to write")


def check_target(path: str | Path) -> Path:
    """Check that ``path`` can be written as an output, before any work.

    The rules of this module (see its docstring): a missing path or a
    regular file is fine (a symbolic link is judged by its final target), a
    named pipe or character device is written through; anything else, or a
    path whose nearest existing directory is not a directory or cannot be
    written, is refused.

    Parameters
    ----------
    path : str or path
        The output file a command was given.

    Returns
    -------
    Path
        ``path`` as a `Path`.

    Raises
    ------
    OutputPathError
        An `OSError` whose message (one line) says why ``path`` cannot be
        written.
    """
    path = Path(path)
    how, where = _plan(path)
    if how == "through":
        return path
    parent = where.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputPathError(f"cannot write {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write {path}: no permission to create files in {parent}")
    return path


def _temporary(directory: Path, name: str, suffix: str) -> Path:
    """A new empty file in ``directory`` with mode ``0o666`` less the umask."""
    for _ in range(100):
        tmp = directory / f".{name}.{secrets.token_hex(4)}.tmp{suffix}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(f"no free temporary name in {directory}")


@contextmanager
def atomic_path(path: str | Path):
    """A path to write ``path``'s new content to, in full.

    Usually a temporary file beside the (final) target, with the same
    suffix so that tools inferring a format from it still can; renamed over
    the target when the block ends without an exception, removed otherwise.
    For a named pipe or a character device, ``path`` itself (written
    through; see the module docstring).

    Parameters
    ----------
    path : str or path
        The output file.

    Yields
    ------
    Path
        Where to write.

    Raises
    ------
    OutputPathError
        For a target that is neither a file nor writable through.
    """
    how, target = _plan(Path(path))
    if how == "through":
        yield target
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        old_mode = stat.S_IMODE(os.stat(target).st_mode) & 0o777
    except FileNotFoundError:
        old_mode = None
    tmp = _temporary(target.parent, target.name, target.suffix)
    try:
        yield tmp
        if old_mode is not None:
            os.chmod(tmp, old_mode)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path``, whole or not at all.

    Parameters
    ----------
    path : str or path
        The output file (see the module docstring for links, pipes and
        devices).
    text : str
        The content.

    Returns
    -------
    Path
        ``path``.
    """
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path``, whole or not at all.

    Parameters
    ----------
    path : str or path
        The output file (see the module docstring for links, pipes and
        devices).
    data : bytes
        The content.

    Returns
    -------
    Path
        ``path``.
    """
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)
