"""Command line of the harness (`fsmc-harness ...` or `python -m harness ...`): validate, run, sweep, accept,
digitized import, quotes, schema, list, crosscheck, bench.

Exit codes: 0 success; 1 an acceptance check failed or an FMU failed mid-run; 2 bad input (scenario file,
parameter set, variable name, value, option, unreadable FMU), reported as one line naming what was wrong.

The FMUs are found in the folder given by `--dist DIR`, else by the environment variable FSMC_DIST, else in
`dist/` of the checkout (harness/paths.py); a missing dist/*.fmu of the checkout is built first, with a note.
This module imports the simulation modules only inside the commands, after `--dist` has been applied.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from . import paths
from .design import command as design_command
from .study import parser as study_command
from .errors import HarnessError, InputError
from .fmu import use_fmi_version

DEFAULT_OUT = Path("out")
FMU_FILES = ("fsmc.fmu", "hydraulic_axis.fmu")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors that carry the usage of the (sub)command they belong to."""

    def error(self, message: str) -> None:  # type: ignore[override]
        usage = " ".join(self.format_usage().split())
        self.exit(2, f"error: {message} ({usage})\n")


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def ensure_fmus(dist: Path | None = None) -> Path:
    """The FMU folder, with fsmc.fmu and hydraulic_axis.fmu in it. In the checkout's own dist/ a missing FMU is
    built with build_fmu.py (saying so on stderr); elsewhere a missing FMU is bad input."""
    dist = Path(dist) if dist is not None else paths.dist_dir()
    missing = [name for name in FMU_FILES if not (dist / name).is_file()]
    if not missing:
        return dist
    builder = paths.ROOT / "build_fmu.py"
    if dist != paths.DEFAULT_DIST or not builder.is_file():
        raise InputError(f"FMU not found: {dist / missing[0]} (name the folder holding {' and '.join(FMU_FILES)} "
                         f"with --dist DIR or {paths.DIST_ENV})")
    print(f"note: {', '.join(f'dist/{name}' for name in missing)} missing: building the FMUs with build_fmu.py",
          file=sys.stderr, flush=True)
    sys.path.insert(0, str(paths.ROOT))
    import build_fmu

    try:
        build_fmu.build(dist, paths.ROOT / "build")
    except (build_fmu.BuildError, build_fmu.ModelDefinitionError) as exc:
        raise HarnessError(f"building the FMUs failed: {exc}") from None
    return dist


def _format_metrics(metrics: dict[str, float]) -> str:
    from .metrics import METRIC_UNITS

    return "\n".join(f"  {name:20s} {value:12.6g} {METRIC_UNITS[name]}" for name, value in metrics.items())


def cmd_list(args: argparse.Namespace) -> int:
    from .parameter_sets import load_parameter_sets
    from .scenarios import available, load_scenario

    print("scenarios:")
    for name in available():
        print(f"  {name:18s} {load_scenario(name).title}")
    print("parameter sets (--params):")
    for name, pset in load_parameter_sets().items():
        print(f"  {name:18s} {pset.description}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from .master import ClosedLoop
    from .metrics import compute_metrics
    from .run_setup import resolve_run
    from .results import write_run
    from .scenarios import load_scenario

    use_fmi_version(args.fmi)
    scenario = load_scenario(args.scenario)
    dist = ensure_fmus()
    setup = resolve_run(scenario, args.controller, args.params, args.set or [], dist)
    with ClosedLoop(dist) as loop:
        result = loop.run(scenario, args.controller, setup.plant, setup.controller)
    metrics = compute_metrics(result.frame) if result.complete else {}
    path = write_run(args.out, result, metrics, stem=setup.stem(scenario.name, args.controller),
                     extra=setup.metadata())
    print(f"{scenario.name} / {args.controller} / {setup.label}: {len(result.frame)} samples -> {path}")
    if not result.complete:
        print(f"run incomplete: {result.error}", file=sys.stderr)
        return 1
    print(_format_metrics(metrics))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from .figures import sweep_envelope
    from .results import write_json, write_sweep
    from .run_setup import resolve_run
    from .scenarios import load_scenario
    from .sweep import run_sweep

    scenario = load_scenario(args.scenario)
    if scenario.sweep is None:
        raise InputError(f"{scenario.path}: no [sweep] table (sweep needs one; see docs/scenario-format.md)")
    dist = ensure_fmus()
    controllers = ["smc", "fsmc"] if args.controller == "both" else [args.controller]
    setups = {c: resolve_run(scenario, c, args.params, args.set or [], dist) for c in controllers}
    if any(s.plant for s in setups.values()):
        raise InputError("sweep: --set plant.NAME is not supported (the sweep draws the plant parameters; "
                         "change them in the scenario's [plant] table or [sweep] parameters)")
    results = [run_sweep(scenario, c, runs=args.runs, seed=args.seed, jobs=args.jobs, dist=dist,
                         controller_params=setups[c].controller, label=args.params, engine=args.engine,
                         scheduler=args.scheduler) for c in controllers]
    for res in results:
        setup = setups[res.controller]
        stem = "sweep_" + setup.stem(res.scenario, res.controller)
        write_sweep(args.out, res, stem)
        write_json(args.out / f"{stem}.json", {
            "scenario": res.scenario, "controller": res.controller, "runs": len(res.runs),
            "seed": scenario.sweep.seed if args.seed is None else args.seed, "draws": res.draws,
            "nominal": res.nominal, **setup.metadata()})
        failed = int((~res.runs["complete"]).sum())
        print(f"{stem}: {len(res.runs)} runs ({failed} incomplete); worst settling_time "
              f"{res.runs['settling_time'].max():.4g} s, worst rms_error {res.runs['rms_error'].max():.4g} m")
    label = setups[controllers[0]].label
    sweep_envelope(results, f"{scenario.title} ({label}): +-{scenario.sweep.variation:.0%} plant parameters",
                   args.out / f"sweep_{scenario.name}_{label.replace('+', '-')}.png")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from .validate import validate

    use_fmi_version(args.fmi)
    if args.fmi == 3:  # the native batch runner loads the FMI 2.0 binaries: sweeps by the Python master instead
        args.engine = "python"
    ensure_fmus()
    return validate(args.out, runs=args.runs, jobs=args.jobs, engine=args.engine, scheduler=args.scheduler)


def cmd_bench(args: argparse.Namespace) -> int:
    from .bench import run_bench

    ensure_fmus()
    run_bench(args.json, repeats=args.repeats, with_validate=not args.no_validate)
    return 0


def cmd_crosscheck(args: argparse.Namespace) -> int:
    from .crosscheck import crosscheck

    ensure_fmus()
    problems = crosscheck(args.out)
    for problem in problems:
        print(f"problem: {problem}")
    print(f"cross-check folder {args.out}: {len(problems)} problems")
    return 1 if problems else 0


def cmd_accept(args: argparse.Namespace) -> int:
    from .accept import accept

    if args.fmi == 3 and args.design is None:
        raise InputError("accept --fmi 3 needs --design FILE: the FMI 3.0 twins are checked for design FMUs only "
                         "(the fsmc interface's checks run on the FMI 2.0 FMUs)")
    if args.design is not None:
        from .design import load_design
        from .fmu import twin_path

        name = load_design(args.design).name
        plant = args.plant if args.plant is not None else paths.dist_dir() / f"{name}_plant.fmu"
        # --fmi 3: --controller and the plant name FMI 2.0 files; their FMI 3.0 twins are checked, loaded as named
        controller, plant = twin_path(args.controller, args.fmi), twin_path(plant, args.fmi)
        return accept(controller, plant, junit=args.junit, design=args.design)
    plant = args.plant if args.plant is not None else ensure_fmus() / "hydraulic_axis.fmu"
    return accept(args.controller, plant, junit=args.junit)


def cmd_digitized_import(args: argparse.Namespace) -> int:
    from .digitized_import import import_export

    written, count = import_export(args.file, figure=args.figure, panel=args.panel, signal=args.signal,
                                   unit=args.unit, dataset=args.dataset, out=args.out, tool=args.tool,
                                   time_unit=args.time_unit, force=args.force)
    print(f"{args.file}: {count} points of {args.figure} {args.panel} {args.signal} [{args.unit}] -> {written} "
          f"(checked against reference_data/digitized/README.md)")
    return 0


def cmd_quotes(args: argparse.Namespace) -> int:
    from .quotes import check_quotes

    return check_quotes(args.paper)


def cmd_schema(args: argparse.Namespace) -> int:
    from .schema_docs import DOCUMENTS, write_documents

    if args.write:
        for path in write_documents():
            print(f"wrote {path}")
        return 0
    unknown = [name for name in args.names if name not in DOCUMENTS]
    if unknown:
        raise InputError(f"schema: unknown format '{unknown[0]}'; choose from {', '.join(DOCUMENTS)}")
    for name in args.names or list(DOCUMENTS):
        sys.stdout.write(DOCUMENTS[name][1]())
    return 0


def add_engine_options(p: argparse.ArgumentParser) -> None:
    """--engine and --scheduler of the commands that run sweeps."""
    p.add_argument("--engine", choices=["native", "python"], default="native",
                   help="sweep runs by the C batch runner (default) or the reference Python master loop")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the native sweeps on this Dask scheduler (default: a local process pool)")


def build_parser(prog: str = "fsmc-harness") -> argparse.ArgumentParser:
    parser = _Parser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    common = _Parser(add_help=False)
    common.add_argument("--dist", type=Path, default=None, metavar="DIR",
                        help=f"folder with fsmc.fmu and hydraulic_axis.fmu (default: ${paths.DIST_ENV} or dist/)")
    choice = _Parser(add_help=False)
    choice.add_argument("--params", default=None, metavar="NAME",
                        help="named controller parameter set of reference_data/parameter_sets.toml "
                             "(default: literal; `list` shows them)")
    choice.add_argument("--set", action="append", metavar="NAME=VALUE",
                        help="start value on top of the set; NAME or plant.NAME / controller.NAME (repeatable)")

    p = sub.add_parser("validate", parents=[common], help="run every paper scenario, check, write out/ with report.md")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    p.add_argument("--runs", type=_positive_int, default=None, help="robustness-sweep runs per controller "
                                                                     "(default: the scenario file's)")
    p.add_argument("--jobs", type=_positive_int, default=None, help="worker processes (default: all cores)")
    add_engine_options(p)
    p.add_argument("--fmi", type=int, choices=[2, 3], default=2,
                   help="FMI version of the FMUs (3: the FMI 3.0 twins in fmi3/ of the FMU folder; sweeps then run "
                        "by the Python master)")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("run", parents=[common, choice], help="run one scenario")
    p.add_argument("scenario", help="scenario name (see `list`) or path to a scenario TOML file")
    p.add_argument("--controller", choices=["smc", "fsmc"], default="fsmc")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    p.add_argument("--fmi", type=int, choices=[2, 3], default=2,
                   help="FMI version of the FMUs (3: the FMI 3.0 twins in fmi3/ of the FMU folder)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sweep", parents=[common, choice], help="robustness sweep of a scenario with a [sweep] table")
    p.add_argument("scenario", help="scenario name (see `list`) or path to a scenario TOML file")
    p.add_argument("--runs", type=_positive_int, default=None, help="runs per controller (default: the file's)")
    p.add_argument("--seed", type=int, default=None, help="seed of the draws (default: the file's)")
    p.add_argument("--controller", choices=["smc", "fsmc", "both"], default="both")
    p.add_argument("--jobs", type=_positive_int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    add_engine_options(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("accept", parents=[common],
                       help="acceptance suite on a controller FMU that claims the fsmc interface")
    p.add_argument("--controller", type=Path, required=True, metavar="FMU", help="the controller FMU to check")
    p.add_argument("--plant", type=Path, default=None, metavar="FMU",
                   help="the plant FMU of the closed-loop checks (default: hydraulic_axis.fmu of --dist)")
    p.add_argument("--junit", type=Path, default=None, metavar="FILE", help="also write the verdicts as JUnit XML")
    p.add_argument("--design", type=Path, default=None, metavar="FILE",
                   help="check a design FMU against this design file (default plant: NAME_plant.fmu of --dist)")
    p.add_argument("--fmi", type=int, choices=[2, 3], default=2,
                   help="with --design: 3 checks the FMI 3.0 twins (fmi3/ next to --controller and the plant)")
    p.set_defaults(func=cmd_accept)

    p = sub.add_parser("digitized", help="digitized figure traces (reference_data/digitized/README.md)")
    dsub = p.add_subparsers(dest="digitized_command", required=True, parser_class=_Parser)
    q = dsub.add_parser("import", help="convert a WebPlotDigitizer export (CSV or JSON project) into the format")
    q.add_argument("file", type=Path, help="WebPlotDigitizer CSV export (x,y pairs) or JSON project file")
    q.add_argument("--figure", required=True, help='the paper\'s figure, e.g. "Fig. 4"')
    q.add_argument("--panel", required=True, help="which plot of the figure, e.g. position")
    q.add_argument("--signal", required=True, help="harness column: x, x_ref, e, v, u, p_L, F_ext, s")
    q.add_argument("--unit", required=True, help="unit of the y axis as calibrated, e.g. mm")
    q.add_argument("--dataset", default=None, help="dataset name (JSON project or multi-dataset CSV with several "
                                                    "datasets: required)")
    q.add_argument("--tool", default=None, help="digitizing tool and version (default: from the JSON project, "
                                                 "else 'WebPlotDigitizer')")
    q.add_argument("--time-unit", default="s", choices=["s", "ms"], help="unit of the x axis (default: s)")
    q.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="output CSV (default: reference_data/digitized/<figure>_<panel>_<signal>.csv)")
    q.add_argument("--force", action="store_true", help="replace the output file if it exists")
    q.set_defaults(func=cmd_digitized_import)

    p = sub.add_parser("quotes", help="check every quote of reference_data/ verbatim against the paper's text")
    p.add_argument("--paper", type=Path, default=None, metavar="FILE",
                   help=f"the paper's text (Markdown transcription); default ${paths.PAPER_ENV}")
    p.set_defaults(func=cmd_quotes)

    p = sub.add_parser("schema", help="print the file formats generated from their schemas (docs/*-format.md)")
    p.add_argument("names", nargs="*", metavar="NAME", help="scenario, parameter-sets (default: all)")
    p.add_argument("--write", action="store_true", help="rewrite the docs/*-format.md files")
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("bench", parents=[common], help="benchmarks of the FMUs and the harness (prints a table)")
    p.add_argument("--json", type=Path, default=None, help="also write the medians as JSON")
    p.add_argument("--repeats", type=_positive_int, default=5)
    p.add_argument("--no-validate", action="store_true", help="skip timing the validate suite")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("crosscheck", parents=[common], help="write both FMUs in the FMI cross-check layout and "
                                                            "validate it")
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=cmd_crosscheck)

    p = sub.add_parser("list", help="list the scenarios and the parameter sets")
    p.set_defaults(func=cmd_list)
    design_command.add_parser(sub)
    design_command.add_run_parser(sub)
    study_command.add_parser(sub, _positive_int)
    return parser


def _apply_dist(dist: Path | None) -> None:
    """Make --dist the FMU folder of everything loaded from here on (through FSMC_DIST, read by harness.paths)."""
    if dist is None:
        return
    resolved = dist.expanduser().resolve()
    if not resolved.is_dir():
        raise InputError(f"--dist {dist}: not a folder")
    os.environ[paths.DIST_ENV] = str(resolved)
    master = sys.modules.get("harness.master")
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
