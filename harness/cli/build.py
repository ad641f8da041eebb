"""The `build` command: build the FMUs from the sources the package carries, into a folder of the user's.

    fsmc-harness build [--out DIR]                  every FMU (models, shipped designs, SSP, container)
    fsmc-harness build --design FILE [--out DIR]    one design's controller and plant FMUs (FMI 2.0 + fmi3/)

The same code as `python build_fmu.py` of a checkout (harness.fmu_build loads it). A C compiler is needed (cc, gcc,
clang or $CC; win64 binaries also need MinGW-w64); without one the command says so in one line and exits 2.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from harness import paths


def default_out() -> Path:
    """The default output folder: the checkout's dist/ in a checkout, else dist/ of the working directory."""
    return paths.DEFAULT_DIST if not paths.INSTALLED else Path("dist")


def cmd_build(args: argparse.Namespace) -> int:
    from harness import fmu_build
    from harness.cli.design import design_file

    designs = [design_file(d) for d in args.design] if args.design else None
    out = (args.out if args.out is not None else default_out()).expanduser().resolve()
    for product in fmu_build.build(out, designs):
        print(f"built {product}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `build [--design FILE ...] [--out DIR]`."""
    p = sub.add_parser("build", help="build the FMUs (all, or one design's two) into a folder; needs a C compiler")
    p.add_argument("--design", action="append", metavar="FILE",
                   help="build only this design's controller and plant FMUs (a path, or the name of a shipped "
                        "design; repeatable)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: dist/ of the checkout; installed: dist/ of the working directory)")
    p.set_defaults(func=cmd_build)
