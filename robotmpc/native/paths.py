"""Where the generated code lives (the resolution order: `robotmpc.native.locate`)."""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

from .description import _DESCRIPTION_MODULES, _EXTRA_MODULES, FORMAT_VERSION, PACKAGE_ROOT

REPO_ROOT = PACKAGE_ROOT.parent


def checkout_root() -> Path | None:
    """The source tree robotmpc runs from, or None (an installed package)."""
    if (REPO_ROOT / "pyproject.toml").is_file() and (REPO_ROOT / "scripts" / "generate.py").is_file():
        return REPO_ROOT
    return None


@functools.cache
def cache_key() -> str:
    """16 hex digits naming a cache subdirectory: every describing module's
    text, the generated API's format, the CasADi and OSQP versions."""
    import casadi
    import osqp

    here = PACKAGE_ROOT
    names = sorted(set(_DESCRIPTION_MODULES) | {m for ms in _EXTRA_MODULES.values() for m in ms})
    h = hashlib.sha256()
    for name in names:
        h.update(name.encode())
        h.update((here / name).read_bytes())
    h.update(f"format={FORMAT_VERSION};casadi={casadi.__version__};osqp={osqp.__version__}".encode())
    return h.hexdigest()[:16]


def cache_directory() -> Path:
    """This description's subdirectory of the per-user cache."""
    import platformdirs

    return Path(platformdirs.user_cache_dir("robotmpc")) / cache_key()


def generated_directory(directory: str | Path | None = None) -> tuple[Path, str]:
    """The generated-code directory and where it came from (``"argument"``,
    ``"environment"``, ``"checkout"`` or ``"user cache"``); see the module
    docstring.

    Parameters
    ----------
    directory : path, optional
        Wins when given.
    """
    if directory is not None:
        return Path(directory), "argument"
    env = os.environ.get("ROBOTMPC_GENERATED_DIR")
    if env:
        return Path(env), "environment"
    root = checkout_root()
    if root is not None:
        return root / "generated", "checkout"
    return cache_directory(), "user cache"


def default_directory() -> Path:
    """Where generated code lives when no directory is given:
    $ROBOTMPC_GENERATED_DIR, the checkout's ``generated/``, or the per-user
    cache (`generated_directory`)."""
    return generated_directory(None)[0]
