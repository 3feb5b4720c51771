"""`make codegen`: describe, generate and build every compiled library.

Usage: python scripts/generate.py [--out DIR] [--cc gcc]

Writes C sources, headers and manifest.json into DIR (default generated/) and
compiles one shared object per library. Re-runnable: each run regenerates
from the current description and replaces the manifest entries.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from robotmpc.native import model_codegen
from robotmpc.native.catalogue import build_all
from robotmpc.robots import describe, names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=model_codegen.default_directory(), help="generated-code directory")
    ap.add_argument("--cc", default="gcc", help="C compiler")
    args = ap.parse_args(argv)
    # The CasADi libraries, the embedded-OSQP QP libraries (robotmpc.native.qp_codegen)
    # and the control cycles in C (robotmpc.native.cycle_codegen): robotmpc.native.catalogue.build_all,
    # which `robotmpc codegen` runs too.
    # The bundled robots' models too (robotmpc.robots).
    build_all(
        args.out,
        args.cc,
        report=print,
        robots=[describe(n) for n in names()],
        robot_cycles=[describe(n) for n in names() if n != "paper"],
        announce=print,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
