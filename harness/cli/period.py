"""The sample-period options of `design FILE` (harness/cli/design.py registers them): --period T, --json FILE,
--suggest MARGIN, --s0 S1,S2,... The rule itself is harness.design.sampling (docs/sampling-rule.md, Part II).

Every option is checked before anything is printed or written: --period must be a positive finite number of
seconds, MARGIN in (0, 1], --s0 m finite numbers; --json, --suggest and --s0 need --period. A bad one is one line
and exit 2. With --period the command exits 1 when some channel drifts or oscillates on some plant (the JSON is
written all the same), 0 when every channel converges or alternates on every plant.
"""
from __future__ import annotations

import argparse
import math
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING

from harness.errors import InputError

if TYPE_CHECKING:  # numpy and the design module (scipy) are imported by the functions that use them
    import numpy as np

    from harness.design.synthesis import Design


def _positive_seconds(text: str) -> float:
    """argparse type of --period: a positive, finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number of seconds (e.g. 0.001)") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive, finite number of seconds, got {text}")
    return value


def _margin(text: str) -> float:
    """argparse type of --suggest: a fraction in (0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (math.isfinite(value) and 0 < value <= 1):
        raise argparse.ArgumentTypeError(f"MARGIN must lie in (0, 1] (a fraction of the bound), got {text}")
    return value


def add_options(p: argparse.ArgumentParser) -> None:
    """Register --period, --json, --suggest and --s0 on the `design` parser."""
    p.add_argument("--period", type=_positive_seconds, default=None, metavar="T",
                   help="sample period [s]: the sampling rule per channel at the vertices of [uncertainty] "
                        "(docs/sampling-rule.md, Part II); exit 1 if a channel drifts or oscillates")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="with --period: write the rule's numbers per channel as JSON")
    p.add_argument("--suggest", type=_margin, default=None, metavar="MARGIN",
                   help="with --period: print phi_bl (and sigma_phi or gamma_m) that put the worst plant at MARGIN "
                        "of the bound, 0 < MARGIN <= 1")
    p.add_argument("--s0", default=None, metavar="S1,S2,...",
                   help="with --period: s at the start, m values, for the reaching time (default: the initial "
                        "state of the design's scenario in designs/scenarios/, if there is one)")


def _s0(text: str, m: int) -> np.ndarray:
    import numpy as np

    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise InputError(f"--s0 {text!r}: expected {m} comma-separated numbers") from None
    if values.shape != (m,) or not np.all(np.isfinite(values)):
        raise InputError(f"--s0 {text!r}: expected {m} finite comma-separated numbers (one per input), got "
                         f"{values.size}")
    return values


def scenario_s0(design: Design) -> tuple[np.ndarray, str] | None:
    """s(0) = C (x0 - x_ref(0)) of the first design scenario (designs/scenarios/*.toml, by name) whose design file
    is this one; None if there is none. Scenario files that cannot be read are skipped (they are not this design's
    to check)."""
    import numpy as np

    from harness.design.scenario import DESIGNS, SCENARIOS, load_design_scenario

    for path in sorted(SCENARIOS.glob("*.toml")):
        try:
            name = tomllib.loads(path.read_text(encoding="utf-8"))["scenario"]["design"]
        except (OSError, tomllib.TOMLDecodeError, KeyError, TypeError):
            continue
        if not isinstance(name, str) or (DESIGNS / f"{name}.toml").resolve() != Path(design.path).resolve():
            continue
        scenario = load_design_scenario(path)
        x_ref = np.array([scenario.signals(np.zeros(1))[f"x_ref[{i + 1}]"][0] for i in range(design.n)])
        return design.C @ (scenario.x0 - x_ref), f"scenario {scenario.name}: s0 = C (x0 - x_ref(0))"
    return None


def check(args: argparse.Namespace, design: Design) -> tuple[np.ndarray, str] | None:
    """The options checked against the design (InputError on a bad one); returns s0 and where it comes from."""
    if args.period is None:
        given = [name for name, value in (("--json", args.json), ("--suggest", args.suggest), ("--s0", args.s0))
                 if value is not None]
        if given:
            raise InputError(f"{given[0]} needs --period T (the sample period in seconds)")
        return None
    if args.json is not None and args.json.is_dir():
        raise InputError(f"--json {args.json}: is a folder, not a file")
    if args.s0 is not None:
        return _s0(args.s0, design.m), "--s0"
    return scenario_s0(design)


def run(args: argparse.Namespace, design: Design, start: tuple[np.ndarray, str] | None) -> int:
    """Print the rule's section, write --json; 0 if every channel converges or alternates, else 1."""
    from harness.design import sampling

    if args.period is None:
        return 0
    s0, source = start if start is not None else (None, "")
    report = sampling.evaluate(design, args.period, s0, source, args.suggest)
    if args.json is not None:
        from harness.output.results import write_json

        write_json(args.json, sampling.document(report))
    print("\n" + sampling.text(report), end="")
    return 0 if report.ok else 1
