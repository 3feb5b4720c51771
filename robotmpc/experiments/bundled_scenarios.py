"""The bundled scenario files: where they are, their names, and finding one by name.

`PAPER_SCENARIO_DIR` holds the scenario files that ship with the package
(the paper's figures and the bundled robots' runs); `bundled_path` turns a
bare name into its file, `bundled_names` lists them and `unknown_scenario`
words the error for a name that is neither a file nor bundled, with the
closest names ("did you mean"). Reading and validating a scenario is
`robotmpc.experiments.scenarios`.
"""

from __future__ import annotations

from pathlib import Path

from .scenario_schema import ScenarioError

PAPER_SCENARIO_DIR = Path(__file__).resolve().parent / "scenario_files"


def bundled_path(name_or_path: str | Path) -> Path:
    """A scenario file's path: ``name_or_path`` itself, or, for a bare name
    (no suffix, no directory) that is no file here, the bundled scenario of
    that name.

    Parameters
    ----------
    name_or_path : path or str

    Returns
    -------
    Path

    Raises
    ------
    ScenarioError
        A bare name that is neither a file nor a bundled scenario.
    """
    path = Path(name_or_path)
    if not path.exists() and not path.suffix and len(path.parts) == 1:
        bundled = PAPER_SCENARIO_DIR / f"{path}.toml"
        if not bundled.is_file():
            raise ScenarioError(unknown_scenario(str(path)))
        return bundled
    return path


def bundled_names() -> list[str]:
    """The bundled scenarios' names (``robotmpc scenarios`` lists them)."""
    return sorted(p.stem for p in PAPER_SCENARIO_DIR.glob("*.toml"))


def unknown_scenario(name: str) -> str:
    """The message for a name that is neither a file nor a bundled scenario,
    with the closest bundled names."""
    import difflib

    known = bundled_names()
    close = difflib.get_close_matches(name.replace("_", "-"), known, n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else f" (bundled: {known})"
    return f"no scenario file or bundled scenario {name!r}{hint}"
