"""The `study` command: its options, checked, then the part it names (harness/study/parts.py). Light: the
simulation modules are imported only once the command runs, after --dist is applied."""
from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from harness.cli.common import AllByDefault, dist_option, ensure_fmus
from harness.errors import InputError

DEFAULT_OUT = Path("out") / "study"
DEFAULT_SEED = 2001
DEFAULT_RUNS = 10_000


def cmd_study(args: argparse.Namespace) -> int:
    """Check the numeric options, then dispatch on --part."""
    from harness.study import parts

    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs {args.jobs}: must be >= 1")
    if args.points < 2:
        raise InputError(f"--points {args.points}: must be >= 2")
    ensure_fmus()
    if args.part == "rule-check":
        return parts.rule_check(args)
    if args.part == "diagnosis":
        return parts.diagnose(args)
    if args.part == "period-check":
        return parts.period_rule_check(args)
    return parts.explore(args)


def _variants() -> list[str]:
    """The names of --variants, from harness.study.space (imported only when `study` runs or its help is printed:
    it imports scipy)."""
    from harness.study import space

    return list(space.VARIANTS)


def add_parser(sub: argparse._SubParsersAction, positive_int: Callable[[str], int] = int) -> None:
    """Register the `study` sub-command (positive_int: the CLI's argparse type for counts >= 1)."""
    p = sub.add_parser("study", parents=[dist_option()],
                       help="design-space study of SMC and FSMC (Pareto fronts), the sampling rule's check, the +-30 %% "
                            "sweep diagnosis, the sampling rule of any design (period-check)")
    p.add_argument("--part", choices=["explore", "rule-check", "diagnosis", "period-check"], default="explore")
    p.add_argument("--runs", type=positive_int, default=DEFAULT_RUNS, help="the least total runs of the study "
                   f"(default {DEFAULT_RUNS}); the design points per variant follow from it")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED)
    p.add_argument("--draws", type=int, default=2, help="sweep draws per design point besides the nominal plant")
    p.add_argument("--vertices", action="store_true",
                   help="also run every design point on the vertices of digging's [sweep] box in K_v and C_d (the "
                        "input gain; the other parameters nominal) cut by the matching bound |E| <= epsilon of (3b) "
                        "(robust then means on these too) and on the box's 2 corners outside that bound (judged "
                        "apart: designs.csv robust_on_box_corners)")
    p.add_argument("--variants", action=AllByDefault, names=_variants, help="comma-separated subset of %(names)s")
    p.add_argument("--scenarios", default="free_motion,digging")
    p.add_argument("--periods", default="1ms,10ms")
    p.add_argument("--points", type=int, default=24, help="rule-check: slopes per (period, E)")
    p.add_argument("--jobs", type=int, default=None)
    p.add_argument("--engine", choices=["native", "python"], default="native",
                   help="the C batch runner (default) or the reference Python master loop")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    p.set_defaults(func=cmd_study)


