"""The command group of the project's tools: list, schema, quotes, digitized import, bench."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from harness import paths
from harness.cli.common import Parser, dist_option, ensure_fmus, positive_int
from harness.errors import InputError


def _title(path: Path) -> str:
    """The one-line description of a shipped TOML file: [scenario] title, [design] description or [system]
    description (read without the full check, so that `list` stays fast)."""
    import tomllib

    data = tomllib.loads(path.read_text(encoding="utf-8"))
    for table, key in (("scenario", "title"), ("design", "description"), ("system", "description")):
        value = data.get(table, {}).get(key) if isinstance(data.get(table), dict) else None
        if isinstance(value, str):
            text = " ".join(value.split())
            return text if len(text) <= 90 else text[:87] + "..."
    return ""


def cmd_list(args: argparse.Namespace) -> int:
    """Print the shipped scenarios, design scenarios, designs, systems and parameter sets (any command that takes
    one of these also takes the path of a file of its own)."""
    from harness.inputs.parameter_sets import load_parameter_sets

    groups = (("scenarios (run, sweep)", paths.SCENARIOS_DIR),
              ("design scenarios (run-design)", paths.DESIGN_SCENARIOS_DIR),
              ("designs (design, build --design, accept --design)", paths.DESIGNS_DIR),
              ("systems (a scenario's [scenario] system)", paths.SYSTEMS_DIR))
    for heading, folder in groups:
        print(f"{heading}:")
        for name in paths.shipped_names(folder):
            print(f"  {name:26s} {_title(folder / f'{name}.toml')}".rstrip())
    print("parameter sets (--params):")
    for name, pset in load_parameter_sets().items():
        print(f"  {name:26s} {pset.description}")
    print(f"data: {paths.ROOT}{' (installed package)' if paths.INSTALLED else ''}; FMUs: {paths.dist_dir()}")
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    from harness.inputs.format_docs import DOCUMENTS, write_documents

    if args.write:
        if paths.INSTALLED:
            raise InputError("schema --write rewrites docs/*-format.md of a checkout; this is an installed package "
                             "(print the formats with `fsmc-harness schema` instead)")
        for path in write_documents():
            print(f"wrote {path}")
        return 0
    unknown = [name for name in args.names if name not in DOCUMENTS]
    if unknown:
        raise InputError(f"schema: unknown format '{unknown[0]}'; choose from {', '.join(DOCUMENTS)}")
    for name in args.names or list(DOCUMENTS):
        sys.stdout.write(DOCUMENTS[name][1]())
    return 0


def cmd_quotes(args: argparse.Namespace) -> int:
    from harness.reproduction.quotes import check_quotes

    return check_quotes(args.paper)


def cmd_digitized_import(args: argparse.Namespace) -> int:
    from harness.reproduction.digitized_import import import_export

    if args.out is None and paths.INSTALLED:
        raise InputError("digitized import: give --out FILE (the default, reference_data/digitized/ of a checkout, "
                         "is inside the installed package)")
    written, count = import_export(args.file, figure=args.figure, panel=args.panel, signal=args.signal,
                                   unit=args.unit, dataset=args.dataset, out=args.out, tool=args.tool,
                                   time_unit=args.time_unit, force=args.force)
    print(f"{args.file}: {count} points of {args.figure} {args.panel} {args.signal} [{args.unit}] -> {written} "
          f"(checked against reference_data/digitized/README.md)")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from harness.bench.timing import run_bench

    ensure_fmus()
    run_bench(args.json, repeats=args.repeats, with_validate=not args.no_validate)
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register list, schema, quotes, digitized import and bench."""
    common = dist_option()
    p = sub.add_parser("list", help="list the shipped scenarios, design scenarios, designs, systems and parameter "
                                    "sets")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("schema", help="print the file formats generated from their schemas (docs/*-format.md)")
    p.add_argument("names", nargs="*", metavar="NAME", help="scenario, parameter-sets (default: all)")
    p.add_argument("--write", action="store_true", help="rewrite the docs/*-format.md files")
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("quotes", help="check every quote of reference_data/ verbatim against the paper's text")
    p.add_argument("--paper", type=Path, default=None, metavar="FILE",
                   help=f"the paper's text (Markdown transcription); default ${paths.PAPER_ENV}")
    p.set_defaults(func=cmd_quotes)

    p = sub.add_parser("digitized", help="digitized figure traces (reference_data/digitized/README.md)")
    dsub = p.add_subparsers(dest="digitized_command", required=True, parser_class=Parser)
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

    p = sub.add_parser("bench", parents=[common], help="benchmarks of the FMUs and the harness (prints a table)")
    p.add_argument("--json", type=Path, default=None, help="also write the medians as JSON")
    p.add_argument("--repeats", type=positive_int, default=5)
    p.add_argument("--no-validate", action="store_true", help="skip timing the validate suite")
    p.set_defaults(func=cmd_bench)
