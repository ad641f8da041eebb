"""Command line of the harness (`fsmc-harness ...` or `python -m harness ...`): validate, run, sweep, accept,
crosscheck (harness/cli/paper.py); design, run-design (harness/cli/design.py); study (harness/cli/study.py); list,
schema, quotes, digitized import, bench (harness/cli/tools.py); build (harness/cli/build.py); linearize
(harness/cli/linearize.py).

Exit codes: 0 success; 1 an acceptance check failed or an FMU failed mid-run; 2 bad input (scenario file,
parameter set, variable name, value, option, unreadable FMU), reported as one line naming what was wrong.

The FMUs are found in the folder given by `--dist DIR`, else by the environment variable FSMC_DIST, else in
`dist/` of the checkout or the prebuilt FMUs of the installed package (harness/paths.py); a missing dist/*.fmu of
the checkout is built first, with a note. Every scenario, design or wiring file is named by path (relative to the
working directory; inside a file, relative to that file) or by the name of a shipped one.
The command modules import the simulation modules only inside the commands, after `--dist` has been applied;
numpy, scipy, pandas, fmpy and pydantic too, so that building the parser (every call, --help, a rejected option)
imports none of them (tests/test_cli_startup.py).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from harness import paths
from harness.cli import build, design, linearize, paper, study, tools
from harness.cli.common import Parser, positive_int
from harness.errors import HarnessError, InputError


def build_parser(prog: str = "fsmc-harness") -> argparse.ArgumentParser:
    """The parser of every command, each group registered by its module."""
    parser = Parser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    paper.add_parsers(sub)
    tools.add_parsers(sub)
    design.add_parser(sub)
    design.add_run_parser(sub)
    study.add_parser(sub, positive_int)
    build.add_parser(sub)
    linearize.add_parser(sub)
    return parser


def _apply_dist(dist: Path | None) -> None:
    """Make --dist the FMU folder of everything loaded from here on (through FSMC_DIST, read by harness.paths)."""
    if dist is None:
        return
    resolved = dist.expanduser().resolve()
    if not resolved.is_dir():
        raise InputError(f"--dist {dist}: not a folder")
    os.environ[paths.DIST_ENV] = str(resolved)
    master = sys.modules.get("harness.simulation.excavator")
    if master is not None and Path(master.DIST) != resolved:
        raise InputError(f"--dist {dist}: the harness was already loaded with {master.DIST}; set {paths.DIST_ENV} "
                         "before importing it")
    paths.DIST = resolved


def main(argv: list[str] | None = None) -> int:
    """Run one command; return its exit code. No traceback reaches the user: bad input is exit 2 with one line,
    a failed check or run exit 1."""
    invoked = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    parser = build_parser("python -m harness" if invoked == "__main__.py" else "fsmc-harness")
    args = parser.parse_args(argv)
    try:
        _apply_dist(getattr(args, "dist", None))
        return args.func(args)
    except InputError as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except HarnessError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # the reader of stdout is gone (`fsmc-harness list | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the interpreter's final flush does not fail again
        return 141  # 128 + SIGPIPE, as a command killed by the signal
    except OSError as exc:  # a file or folder named by the user cannot be read or written
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a defect of the harness: still one line, never a traceback
        print(f"error: internal error ({type(exc).__name__}: {' '.join(str(exc).split())}); please report it with "
              "the command line", file=sys.stderr)
        return 1
