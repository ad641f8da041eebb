"""The command group of the paper's loop (Section III): validate, run, sweep, accept, crosscheck."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from harness import paths
from harness.cli.common import (DEFAULT_OUT, add_engine_options, choice_options, dist_option, ensure_fmus,
                                format_metrics, positive_int)
from harness.errors import InputError


def cmd_validate(args: argparse.Namespace) -> int:
    from harness.reproduction.validate import validate
    from harness.simulation.fmu import use_fmi_version

    use_fmi_version(args.fmi)
    if args.fmi == 3:  # the native batch runner loads the FMI 2.0 binaries: sweeps by the Python master instead
        args.engine = "python"
    ensure_fmus()
    return validate(args.out, runs=args.runs, jobs=args.jobs, engine=args.engine, scheduler=args.scheduler)


def cmd_run(args: argparse.Namespace) -> int:
    from harness.simulation.excavator import ClosedLoop
    from harness.analysis.metrics import compute_metrics
    from harness.inputs.run_settings import resolve_run
    from harness.output.results import write_run
    from harness.inputs.scenarios import load_scenario
    from harness.simulation.fmu import use_fmi_version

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
    print(format_metrics(metrics))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from harness.reproduction.figures import sweep_envelope
    from harness.output.results import write_json
    from harness.inputs.run_settings import resolve_run
    from harness.inputs.scenarios import load_scenario
    from harness.analysis.robust_set import format_parameters
    from harness.analysis.sweep import check_sweep_parameters, run_sweep, worst_plants, write_sweep

    scenario = load_scenario(args.scenario)
    if scenario.sweep is None:
        raise InputError(f"{scenario.path}: no [sweep] table (sweep needs one; see docs/scenario-format.md)")
    dist = ensure_fmus()
    controllers = ["smc", "fsmc"] if args.controller == "both" else [args.controller]
    setups = {c: resolve_run(scenario, c, args.params, args.set or [], dist) for c in controllers}
    if any(s.plant for s in setups.values()):
        raise InputError("sweep: --set plant.NAME is not supported (the sweep draws the plant parameters; "
                         "change them in the scenario's [plant] table or [sweep] parameters)")
    if args.vertices_only and args.runs is not None:
        raise InputError("sweep: --vertices-only runs no draws; it does not take --runs")
    if args.vertices_only and args.draws_only:
        raise InputError("sweep: give --vertices-only or --draws-only, not both")
    check_sweep_parameters(scenario, dist)
    runs = 0 if args.vertices_only else args.runs
    results = [run_sweep(scenario, c, runs=runs, seed=args.seed, jobs=args.jobs, dist=dist,
                         controller_params=setups[c].controller, label=args.params, engine=args.engine,
                         scheduler=args.scheduler, vertices=not args.draws_only) for c in controllers]
    for res in results:
        setup = setups[res.controller]
        stem = "sweep_" + setup.stem(res.scenario, res.controller)
        write_sweep(args.out, res, stem)
        write_json(args.out / f"{stem}.json", {
            "scenario": res.scenario, "controller": res.controller, "runs": len(res.runs),
            "seed": scenario.sweep.seed if args.seed is None else args.seed, "draws": res.draws,
            "nominal": res.nominal, "plants": res.runs["plant"].value_counts().to_dict(),
            "worst": worst_plants(res), **setup.metadata()})
        failed = int((~res.runs["complete"]).sum())
        counts = res.runs["plant"].value_counts()
        print(f"{stem}: {len(res.runs)} plants ({counts.get('vertex', 0)} vertices, {counts.get('draw', 0)} draws"
              f"{'' if args.draws_only else ', nominal'}; {failed} incomplete)")
        for metric, worst in worst_plants(res).items():
            print(f"  worst {metric:20s} {worst['value']:12.6g} {res.units.get(metric, '-'):5s} at "
                  f"{worst['plant']} ({format_parameters(worst['parameters'], res.nominal)})")
    label = setups[controllers[0]].label
    sweep_envelope(results, f"{scenario.title} ({label}): +-{scenario.sweep.variation:.0%} plant parameters",
                   args.out / f"sweep_{scenario.name}_{label.replace('+', '-')}.png")
    return 0


def cmd_accept_scenario(args: argparse.Namespace) -> int:
    from harness.reproduction.scenario_accept import accept_scenario, is_design_scenario

    given = [f"--{name}" for name, value in (("plant", args.plant), ("design", args.design)) if value is not None]
    if args.fmi != 2:
        given.append("--fmi")
    if given:
        raise InputError(f"accept --scenario: {given[0]} does not apply (the scenario names its plant; "
                         "controller options: --controller, --params, --set)")
    if is_design_scenario(args.scenario):
        from harness.cli.design import _overrides

        if args.controller is not None and args.controller not in ("design", "smc"):
            raise InputError(f"accept --scenario {args.scenario}: --controller must be design or smc for a design "
                             f"scenario, got '{args.controller}'")
        overrides = _overrides(args.set or [], args.controller or "design")
        return accept_scenario(args.scenario, args.controller, args.params, [], paths.dist_dir(), args.junit,
                               overrides)
    return accept_scenario(args.scenario, args.controller, args.params, args.set or [], ensure_fmus(), args.junit)


def cmd_accept(args: argparse.Namespace) -> int:
    from harness.reproduction.accept import accept

    if args.scenario is not None:
        return cmd_accept_scenario(args)
    if args.controller is None:
        raise InputError("accept: give --controller FMU (the acceptance suite) or --scenario FILE (its criteria)")
    if args.params is not None or args.set:
        raise InputError("accept --controller FMU: --params and --set apply with --scenario only")
    args.controller = Path(args.controller)
    if args.fmi == 3 and args.design is None:
        raise InputError("accept --fmi 3 needs --design FILE: the FMI 3.0 twins are checked for design FMUs only "
                         "(the fsmc interface's checks run on the FMI 2.0 FMUs)")
    if args.design is not None:
        from harness.cli.design import design_file
        from harness.design import load_design
        from harness.simulation.fmu import twin_path

        args.design = design_file(args.design)
        name = load_design(args.design).name
        plant = args.plant if args.plant is not None else paths.dist_dir() / f"{name}_plant.fmu"
        # --fmi 3: --controller and the plant name FMI 2.0 files; their FMI 3.0 twins are checked, loaded as named
        controller, plant = twin_path(args.controller, args.fmi), twin_path(plant, args.fmi)
        return accept(controller, plant, junit=args.junit, design=args.design)
    plant = args.plant if args.plant is not None else ensure_fmus() / "hydraulic_axis.fmu"
    return accept(args.controller, plant, junit=args.junit)


def cmd_crosscheck(args: argparse.Namespace) -> int:
    from harness.reproduction.crosscheck import crosscheck

    ensure_fmus()
    problems = crosscheck(args.out)
    for problem in problems:
        print(f"problem: {problem}")
    print(f"cross-check folder {args.out}: {len(problems)} problems")
    return 1 if problems else 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register validate, run, sweep, accept and crosscheck."""
    common, choice = dist_option(), choice_options()
    p = sub.add_parser("validate", parents=[common],
                       help="run every paper scenario, check, write out/ with report.md and report.html")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    p.add_argument("--runs", type=positive_int, default=None, help="robustness-sweep runs per controller "
                                                                     "(default: the scenario file's)")
    p.add_argument("--jobs", type=positive_int, default=None, help="worker processes (default: all cores)")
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
    p.add_argument("--runs", type=positive_int, default=None, help="runs per controller (default: the file's)")
    p.add_argument("--seed", type=int, default=None, help="seed of the draws (default: the file's)")
    p.add_argument("--controller", choices=["smc", "fsmc", "both"], default="both")
    p.add_argument("--jobs", type=positive_int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    p.add_argument("--vertices-only", action="store_true",
                   help="a quick check: the nominal plant and the vertices of the box only, no random draws")
    p.add_argument("--draws-only", action="store_true",
                   help="the random draws only, as validate runs them (the nominal plant not a row, no vertices)")
    add_engine_options(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("accept", parents=[common, choice],
                       help="acceptance suite on a controller FMU that claims the fsmc interface, or a scenario's "
                            "[accept] criteria on its robustness set (--scenario)")
    p.add_argument("--controller", default=None, metavar="FMU|LAW",
                   help="the controller FMU to check; with --scenario the law: smc|fsmc (paper scenario, default "
                        "fsmc) or design|smc (design scenario, default design)")
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="check this scenario's [accept] criteria on the nominal plant, the vertices and the draws "
                        "of its [sweep] (a path, or the name of a shipped scenario)")
    p.add_argument("--plant", type=Path, default=None, metavar="FMU",
                   help="the plant FMU of the closed-loop checks (default: hydraulic_axis.fmu of --dist)")
    p.add_argument("--junit", type=Path, default=None, metavar="FILE", help="also write the verdicts as JUnit XML")
    p.add_argument("--design", default=None, metavar="FILE",
                   help="check a design FMU against this design file (a path, or the name of a shipped design; "
                        "default plant: NAME_plant.fmu of --dist)")
    p.add_argument("--fmi", type=int, choices=[2, 3], default=2,
                   help="with --design: 3 checks the FMI 3.0 twins (fmi3/ next to --controller and the plant)")
    p.set_defaults(func=cmd_accept)

    p = sub.add_parser("crosscheck", parents=[common], help="write both FMUs in the FMI cross-check layout and "
                                                            "validate it")
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=cmd_crosscheck)
