"""Regenerate ``tests/pinned/paper.toml`` from a fresh `robotmpc reproduce`, and print the diff.

Usage (``make pin`` runs the first)::

    python tests/pinned/regenerate.py            # rewrite paper.toml, print what changed
    python tests/pinned/regenerate.py --check    # change nothing; exit 1 if the results moved

An intended change of the published results is then a reviewed edit of
``paper.toml`` in the same commit as the code that causes it, never a silent
one: ``tests/test_pinned_results.py`` fails until the file is regenerated.
"""

from __future__ import annotations

import argparse
import difflib
import sys
import tempfile
from pathlib import Path

import tomli_w

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for `pinned`

from pinned.extract import PINNED_FILE, TOLERANCES, compare, load_pinned, pinned_view  # noqa: E402
from robotmpc.experiments.reproduce import reproduce  # noqa: E402

HEADER = """\
# The published results of the paper reproduction, pinned (schema robotmpc.pinned/1).
#
# Written by `make pin` (python tests/pinned/regenerate.py) from a fresh
# `robotmpc reproduce` with the sweep; checked by tests/test_pinned_results.py
# under the tolerances in tests/pinned/extract.py (TOLERANCES: J {J_rel:g} relative,
# tracking errors {error_abs:g} rad, other floats {value_abs:g}; verdicts, counts and
# claim truth values exact). README.md quotes these numbers (rounded), and a
# test checks that it does. Review every change of this file like code.

"""


def render(view: dict) -> str:
    return HEADER.format(**TOLERANCES) + tomli_w.dumps(view)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="do not write; exit 1 if the fresh results differ")
    ap.add_argument("--file", type=Path, default=PINNED_FILE)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as out:
        view = pinned_view(reproduce(out, with_sweep=True, progress=False, with_robustness=False))
    new = render(view)
    old = args.file.read_text() if args.file.exists() else ""
    if args.file.exists():
        for line in compare(view, load_pinned(args.file)):
            print(f"outside tolerance: {line}")
    diff = list(difflib.unified_diff(old.splitlines(), new.splitlines(), str(args.file), "fresh run", lineterm=""))
    print("\n".join(diff) if diff else f"{args.file}: unchanged")
    if args.check:
        return 1 if diff else 0
    if diff:
        args.file.write_text(new)
        print(f"wrote {args.file}: review the diff above and commit it with the change that caused it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
