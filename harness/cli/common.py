"""What every command group of the CLI shares: one-line argparse errors, the count type, the --dist and
--params/--set options, the engine options, and the FMU folder of the paper's two FMUs (built on demand in a
checkout)."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from harness import paths
from harness.errors import InputError

DEFAULT_OUT = Path("out")
FMU_FILES = ("fsmc.fmu", "hydraulic_axis.fmu")


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors that carry the usage of the (sub)command they belong to."""

    def error(self, message: str) -> None:  # type: ignore[override]
        usage = " ".join(self.format_usage().split())
        self.exit(2, f"error: {message} ({usage})\n")

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[override]
        """argparse's, then every AllByDefault option not given set to all its names."""
        namespace, rest = super().parse_known_args(args, namespace)
        for action in self._actions:
            if isinstance(action, AllByDefault) and getattr(namespace, action.dest, None) is None:
                setattr(namespace, action.dest, ",".join(action.every()))
        return namespace, rest

    def format_help(self) -> str:
        """argparse's, with the names of every AllByDefault option in its help."""
        for action in self._actions:
            if isinstance(action, AllByDefault):
                action.fill_help()
        return super().format_help()


class AllByDefault(argparse.Action):
    """`--option A,B,...`: a comma-separated subset of the names `names()` gives, all of them (","-joined) when the
    option is not given. names() is called only when needed, after its command parsed without the option or when
    its help is printed (the help's %(names)s: the names, ", "-joined), never when the parser is built: so building
    every command's parser (each call, --help, a rejected option) stays free of the import the names need (the
    study's variants come from harness.study.space, which imports scipy), and a new name needs no change here."""

    def __init__(self, option_strings: list[str], dest: str, names: Callable[[], list[str]], help: str,
                 **kwargs) -> None:
        super().__init__(option_strings, dest, default=None, help=help.replace("%(names)s", "its names"), **kwargs)
        self.every, self.template = names, help

    def fill_help(self) -> None:
        """The help with the names in it (Parser.format_help calls this first)."""
        self.help = self.template.replace("%(names)s", ", ".join(self.every()))

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values,
                 option_string: str | None = None) -> None:
        setattr(namespace, self.dest, values)


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def dist_option() -> argparse.ArgumentParser:
    """The parent parser of --dist DIR (every command that loads FMUs)."""
    common = Parser(add_help=False)
    common.add_argument("--dist", type=Path, default=None, metavar="DIR",
                        help=f"folder of the FMUs (default: ${paths.DIST_ENV}, else dist/ of the checkout, else the "
                             "installed package's prebuilt FMUs)")
    return common


def choice_options() -> argparse.ArgumentParser:
    """The parent parser of --params NAME and --set NAME=VALUE (run and sweep)."""
    choice = Parser(add_help=False)
    choice.add_argument("--params", default=None, metavar="NAME",
                        help="named controller parameter set of reference_data/parameter_sets.toml "
                             "(default: literal; `list` shows them)")
    choice.add_argument("--set", action="append", metavar="NAME=VALUE",
                        help="start value on top of the set; NAME or plant.NAME / controller.NAME (repeatable)")
    return choice


def add_engine_options(p: argparse.ArgumentParser) -> None:
    """--engine and --scheduler of the commands that run sweeps."""
    p.add_argument("--engine", choices=["native", "python"], default="native",
                   help="sweep runs by the C batch runner (default) or the reference Python master loop")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the native sweeps on this Dask scheduler (default: a local process pool)")


def ensure_fmus(dist: Path | None = None) -> Path:
    """The FMU folder, with fsmc.fmu and hydraulic_axis.fmu in it. In the checkout's own dist/ a missing FMU is
    built with build_fmu.py (saying so on stderr); elsewhere (another folder, an installed package) a missing FMU
    is bad input."""
    dist = Path(dist) if dist is not None else paths.dist_dir()
    missing = [name for name in FMU_FILES if not (dist / name).is_file()]
    if not missing:
        return dist
    if dist != paths.DEFAULT_DIST or paths.INSTALLED or not paths.BUILDER.is_file():
        raise InputError(f"FMU not found: {dist / missing[0]} (name the folder holding {' and '.join(FMU_FILES)} "
                         f"with --dist DIR or {paths.DIST_ENV}; `fsmc-harness build --out DIR` builds them)")
    print(f"note: {', '.join(f'dist/{name}' for name in missing)} missing: building the FMUs with build_fmu.py",
          file=sys.stderr, flush=True)
    from harness import fmu_build

    fmu_build.build(dist)
    return dist


def format_metrics(metrics: dict[str, float]) -> str:
    from harness.analysis.metrics import METRIC_UNITS

    return "\n".join(f"  {name:20s} {value:12.6g} {METRIC_UNITS[name]}" for name, value in metrics.items())
