"""The `design` sub-command of the harness CLI."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from harness import paths
from harness.cli import period
from harness.cli.common import dist_option
from harness.errors import InputError


def design_file(value: str | Path) -> Path:
    """A design file by path (relative to the working directory) or by the name of a shipped one
    (designs/<name>.toml); one InputError line if there is no such readable file."""
    return paths.input_file(value, paths.DESIGNS_DIR, "design")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `design FILE [--at E1,E2,...] [--period T [--json FILE] [--suggest MARGIN] [--s0 S1,S2,...]]`."""
    p = sub.add_parser("design", help="check a design file and print C, K_E, CB, eigenvalues, gains and bounds")
    p.add_argument("file", help="a design file's path, or the name of a shipped design (e.g. excavator)")
    p.add_argument("--at", default=None, metavar="E1,E2,...",
                   help="the error e = x - x_ref at which to print the switching gain (default: e = (1, 0, ...))")
    period.add_options(p)
    p.set_defaults(func=cmd_design)


def cmd_design(args: argparse.Namespace) -> int:
    import numpy as np

    from harness.design.summary import summary  # here, not at the top: scipy's import is for this command only
    from harness.design.synthesis import load_design

    design = load_design(design_file(args.file))
    at = None
    if args.at is not None:
        try:
            at = np.array([float(v) for v in args.at.split(",")])
        except ValueError:
            raise InputError(f"--at {args.at!r}: expected {design.n} comma-separated numbers") from None
        if at.shape != (design.n,) or not np.all(np.isfinite(at)):
            raise InputError(f"--at {args.at!r}: expected {design.n} finite comma-separated numbers")
    start = period.check(args, design)
    print(summary(design, at), end="")
    return period.run(args, design, start)


def add_run_parser(sub: argparse._SubParsersAction) -> None:
    """Register `run-design SCENARIO [--controller smc|design] [--set NAME=VALUE ...] [--out DIR] [--fmi 2|3]`."""
    p = sub.add_parser("run-design", parents=[dist_option()],
                       help="run a design scenario (designs/scenarios/) on the design's FMUs")
    p.add_argument("scenario", help="design scenario: the path of a file, or the name of a shipped one "
                                    "(designs/scenarios/NAME.toml)")
    p.add_argument("--controller", choices=["smc", "design"], default="design",
                   help="'smc': fuzzy_mode 0; 'design': the design file's fuzzy law (default)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="controller start value by FMI name, e.g. 'phi_bl[1]=0.1' (repeatable)")
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (default: out)")
    p.add_argument("--fmi", type=int, choices=[2, 3], default=2,
                   help="FMI version of the FMUs (3: the FMI 3.0 twins in fmi3/ of the FMU folder, array elements "
                        "addressed by their FMI 2.0 names)")
    p.set_defaults(func=cmd_run_design)


def _overrides(items: list[str], controller: str) -> dict[str, float | int]:
    from harness.inputs.assignments import assignment  # here: see harness/cli/main.py on --dist

    out: dict[str, float | int] = {"fuzzy_mode": 0} if controller == "smc" else {}
    for item in items:
        name, value = assignment(item)
        if name == "fuzzy_mode" and controller == "smc" and value != 0:
            raise InputError(f"--set {item!r} contradicts --controller smc (fuzzy_mode 0)")
        out[name] = int(value) if name in ("fuzzy_mode", "switching_mode", "tracking_mode") else value
    return out


def cmd_run_design(args: argparse.Namespace) -> int:
    import pandas as pd

    from harness.simulation.fmu import use_fmi_version, versioned_path
    from harness.paths import dist_dir
    from harness.output.results import atomic_write, write_csv_metadata
    from harness.design import naming
    from harness.design.figures import design_run_figures
    from harness.design.scenario import load_design_scenario, run_design_scenario

    use_fmi_version(args.fmi)
    scenario = load_design_scenario(args.scenario)
    dist = dist_dir()
    plant = scenario.plant_fmu  # a plant FMU of the user's, or None: the design's linear plant
    for note in plant.notes if plant is not None else ():
        print(f"note: {note}", file=sys.stderr)
    for name in (scenario.design.name,) + (() if plant is not None else (f"{scenario.design.name}_plant",)):
        path = versioned_path(dist / f"{name}.fmu")
        if not path.is_file():
            raise InputError(f"{path} is missing: build the design's FMUs with `fsmc-harness build --design "
                             f"{scenario.design.path} --out DIR` and name DIR with --dist")
    rec = run_design_scenario(scenario, dist, _overrides(args.set, args.controller))
    recorded = list(rec.columns)
    names = naming.column_names(scenario.design, recorded)
    frame = pd.DataFrame({names[k]: v[:rec.rows] for k, v in rec.columns.items()})
    suffix = "" if rec.complete else ".incomplete"
    stem = f"{scenario.name}_{args.controller}{suffix}"
    path = args.out / "design_runs" / f"{stem}.csv"
    atomic_write(path, lambda f: frame.to_csv(f, index=False, float_format="%.17g"))
    units = {names[k]: u or "-" for k, u in naming.column_units(scenario.design, recorded).items()}  # "-": unit-less
    write_csv_metadata(path, list(frame.columns), units, title=f"design scenario {scenario.name}",
                       descriptions={names[k]: f"FMI variable {k}" for k in recorded if names[k] != k})
    print(f"{scenario.name} / {args.controller}: {rec.rows} samples -> {path}")
    if rec.rows >= 2:
        design_run_figures(rec, scenario, path.parent, stem, f"{scenario.name} ({args.controller})")
        print(f"  figures -> {path.parent / stem}_{{states,control,phase}}.png")
    if not rec.complete:
        print(f"run incomplete: {rec.error}", file=sys.stderr)
        return 1
    metric_units = scenario.metric_units()
    print(f"  output of interest: {scenario.output_label()[0]}")
    for key, value in scenario.metrics(rec).items():
        print(f"  {key:26s} {value:12.6g} {metric_units[key]}")
    return 0
