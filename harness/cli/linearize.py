"""The `linearize` command: a plant FMU's A and B about an operating point, written as a design-file skeleton.

    fsmc-harness linearize PLANT.fmu --states a,b,c --inputs u [--at NAME=VALUE ...] [--vary NAME=LOW..HIGH ...]
                           [--state-start a=a0,...] [--out FILE]

The work is harness/design/linearize.py (the FMU, the differences, the matching check of --vary) and
harness/design/skeleton.py (the file); this module reads the options and writes the file. Bad input: one line,
exit 2, nothing written.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from harness.errors import InputError


def _names(text: str, option: str) -> list[str]:
    names = [name.strip() for name in text.split(",")]
    if not all(names):
        raise InputError(f"{option} {text!r}: expected comma-separated names")
    return names


def _write(path: Path, text: str) -> None:
    """The file through a temporary one in the same folder, renamed into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8", newline="") as stream:
            stream.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def cmd_linearize(args: argparse.Namespace) -> int:
    from harness.design.linearize import Request, linearize, parse_assignment, parse_number, parse_range
    from harness.design.skeleton import entry_table, render

    fmu = Path(args.fmu).expanduser()
    if not fmu.is_file():
        raise InputError(f"{args.fmu}: no such FMU")
    at, vary, state_start = {}, {}, {}
    for text in args.at:
        name, value = parse_assignment(text, "--at")
        at[name] = parse_number(value, f"--at {name}")
    for text in args.vary:
        name, value = parse_assignment(text, "--vary")
        vary[name] = parse_range(value, f"--vary {name}")
    for text in args.state_start or []:
        for item in text.split(","):
            name, value = parse_assignment(item, "--state-start")
            state_start[name] = value
    request = Request(fmu=fmu, states=_names(args.states, "--states"), inputs=_names(args.inputs, "--inputs"),
                      at=at, vary=vary, state_start=state_start)
    result = linearize(request)
    text = render(result, result.model_name)
    table = entry_table(result)
    if args.out is None:
        sys.stderr.write(table)
        sys.stdout.write(text)
    else:
        _write(args.out, text)
        sys.stdout.write(table)
        print(f"wrote {args.out}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `linearize PLANT.fmu --states ... --inputs ... [--at ...] [--vary ...] [--out FILE]`."""
    p = sub.add_parser("linearize", help="linearize a plant FMU about an operating point: a design-file skeleton")
    p.add_argument("fmu", help="the plant FMU (Model Exchange, FMI 2.0 or 3.0)")
    p.add_argument("--states", required=True, metavar="A,B,C",
                   help="the continuous states in the order of the design's x (every state of the FMU)")
    p.add_argument("--inputs", required=True, metavar="U,...", help="the inputs that are the design's u")
    p.add_argument("--at", action="append", default=[], metavar="NAME=VALUE",
                   help="operating point: a state, an input or a parameter (repeatable); a state not given takes "
                        "the value the FMU initializes it to, an input its start value")
    p.add_argument("--vary", action="append", default=[], metavar="NAME=LOW..HIGH",
                   help="a parameter's range: re-linearize at the box's vertices and fill [bounds] delta, epsilon "
                        "by the matching check (repeatable)")
    p.add_argument("--state-start", action="append", default=None, metavar="A=A0,...",
                   help="Co-Simulation-only FMU (FMI 2.0): the parameter or input that sets each state, e.g. "
                        "x[1]=x0[1],x[2]=x0[2] (linearized from 1 ms simulations; repeatable)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="write the skeleton here (default: standard output, the entry table on standard error)")
    p.set_defaults(func=cmd_linearize)
