"""`fsmc-harness accept --scenario FILE`: a scenario's [accept] criteria on its robustness set, for a user's CI.

The robustness set is the nominal plant, the vertices of the [sweep] box (harness/analysis/robust_set.py) and the
[sweep]'s random draws; without a [sweep], the nominal plant only. A paper scenario (harness/scenarios/, the
excavator's loop) runs on fsmc.fmu and hydraulic_axis.fmu of the FMU folder by the native batch runner, with the
controller options of `run` (--controller smc|fsmc, --params, --set); a design scenario (designs/scenarios/) runs
on the design's two FMUs of the FMU folder by the Python master (--controller design|smc, --set NAME=VALUE on the
controller), or on the design's controller and the scenario's own `[plant] fmu`, whose parameters its [sweep]
names. Every criterion is evaluated on every plant (harness/analysis/criteria.py); the verdicts are printed as a
table and optionally written as JUnit XML (harness/output/verdicts.py). Exit code 0 if every criterion is met
on every plant, 1 if one failed, 2 for bad input.
"""
from __future__ import annotations

import time
import tomllib
from pathlib import Path

from harness import paths
from harness.analysis.criteria import Criterion, Signals, evaluate
from harness.analysis.robust_set import Plant
from harness.errors import InputError
from harness.output.results import atomic_write
from harness.output.verdicts import Verdict, junit_xml, verdict_table


def is_design_scenario(name_or_path: str) -> bool:
    """True if the scenario is a design scenario (its [scenario] names a design), False for a paper scenario.
    A name is looked up among the paper scenarios first, then the design scenarios."""
    if not paths.is_path(name_or_path):
        return not (paths.SCENARIOS_DIR / f"{name_or_path}.toml").is_file() and \
            (paths.DESIGN_SCENARIOS_DIR / f"{name_or_path}.toml").is_file()
    try:
        data = tomllib.loads(Path(name_or_path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return False  # the paper scenario loader reports it, one line
    head = data.get("scenario")
    return isinstance(head, dict) and "design" in head


def paper_signals(frame, complete: bool) -> Signals:
    """The Signals of one run of the excavator's loop (columns time, x, x_ref, u, s)."""
    from harness.inputs.scenarios import INPUTS, OUTPUT, OUTPUT_UNIT

    col = {c: frame[c].to_numpy() for c in ("time", "x", "x_ref", "u", "s")}
    return Signals(t=col["time"], y=col["x"], y_ref=col["x_ref"], u={"u": col["u"]}, s=col["s"][:, None],
                   output=OUTPUT, output_unit=OUTPUT_UNIT, input_units=INPUTS, complete=complete)


def paper_verdicts(scenario_ref: str, controller: str, params: str | None, items: list[str],
                   dist: Path) -> tuple[list[Verdict], dict[str, float], dict[str, str]]:
    """The verdicts of a paper scenario, the nominal values of its swept parameters and the run's properties."""
    from harness.analysis.sweep import (TABLE_I, check_sweep_parameters, draw_parameters, nominal_parameters,
                                        sweep_vertices)
    from harness.inputs.run_settings import resolve_run
    from harness.inputs.scenarios import load_scenario
    from harness.simulation.batches import run_chunks

    scenario = load_scenario(scenario_ref)
    if not scenario.criteria:
        raise InputError(f"{scenario.path}: no [accept] table (accept --scenario needs one; see "
                         "docs/scenario-format.md)")
    if controller not in ("smc", "fsmc"):
        raise InputError(f"accept --scenario {scenario.path}: --controller must be smc or fsmc for a paper "
                         f"scenario, got '{controller}'")
    setup = resolve_run(scenario, controller, params, items, dist)
    plants, nominal = [Plant("nominal", 0, {})], {}
    if scenario.sweep is not None:
        check_sweep_parameters(scenario, dist)
        sweep = scenario.sweep
        if setup.plant and set(setup.plant) & set(sweep.parameters):
            raise InputError(f"accept: --set plant.{sorted(set(setup.plant) & set(sweep.parameters))[0]} is a "
                             "[sweep] parameter of the scenario")
        values = nominal_parameters(tuple(dict.fromkeys(TABLE_I + sweep.parameters)), dist)
        draws, _ = draw_parameters(sweep, values, sweep.runs, sweep.seed)
        plants += sweep_vertices(sweep, values, dist) + [Plant("draw", i, d) for i, d in enumerate(draws)]
        nominal = {p: values[p] for p in sweep.parameters}
    sets = [{"plant": {**setup.plant, **p.params}, "controller": dict(setup.controller)} for p in plants]
    table = run_chunks(scenario, controller, sets, traces=True, dist=dist)
    verdicts = []
    for plant, row in zip(plants, table.itertuples(index=False)):
        sig = paper_signals(row.trace, bool(row.complete))
        verdicts += [Verdict(c, plant, v) for c, v in evaluate(list(scenario.criteria), sig, _after(scenario.accept))]
    props = {"scenario": str(scenario.path), "controller": controller, "parameter set": setup.label,
             "plants": str(len(plants))}
    return verdicts, nominal, props


def design_verdicts(scenario_ref: str, controller: str, overrides: dict[str, float | int],
                    dist: Path) -> tuple[list[Verdict], dict[str, float], dict[str, str]]:
    """The verdicts of a design scenario, the nominal values of its swept parameters and the run's properties."""
    from harness.design.scenario import load_design_scenario, record_outputs, scenario_system
    from harness.design.scenario_accept import robustness_set, run_signals, scenario_criteria
    from harness.simulation.master import Master

    scenario = load_design_scenario(scenario_ref)
    criteria = scenario_criteria(scenario)
    if not criteria:
        raise InputError(f"{scenario.path}: no [accept] table (accept --scenario needs one; see "
                         "docs/design-file-format.md)")
    if controller not in ("design", "smc"):
        raise InputError(f"accept --scenario {scenario.path}: --controller must be design or smc for a design "
                         f"scenario, got '{controller}'")
    name = scenario.design.name
    own = scenario.plant_fmu  # [plant] fmu: the user's plant FMU takes the design's linear plant's place
    for fmu in (name,) if own is not None else (name, f"{name}_plant"):
        if not (dist / f"{fmu}.fmu").is_file():
            raise InputError(f"{dist / f'{fmu}.fmu'} is missing: build the design's FMUs with `fsmc-harness build "
                             f"--design {scenario.design.path} --out DIR` and name DIR with --dist")
    plants, nominal = robustness_set(scenario, own.path if own is not None else dist / f"{name}_plant.fmu")
    times = scenario.times()
    system = scenario_system(scenario)
    signals = {key: values for key, values in scenario.signals(times).items() if key in system.signals}
    verdicts = []
    with Master.load(system, dist) as master:
        for plant in plants:
            starts = scenario.start_values()
            starts["plant"].update(plant.params)
            starts["controller"].update(overrides)
            rec = master.run(times, signals, starts)
            record_outputs(scenario, rec)  # y = C_y x of a design that tracks outputs
            verdicts += [Verdict(c, plant, v) for c, v in
                         evaluate(criteria, run_signals(scenario, rec), _after(scenario.raw.accept))]
    props = {"scenario": str(scenario.path), "controller": controller, "plants": str(len(plants))}
    return verdicts, nominal, props


def _after(table) -> float:
    return float(table.tracking_error_after) if table is not None else 0.0


def accept_scenario(scenario: str, controller: str | None, params: str | None, items: list[str],
                    dist: Path, junit: Path | None = None,
                    design_overrides: dict[str, float | int] | None = None) -> int:
    """The `accept --scenario` command: run, print the table, write JUnit XML if asked; 0 if every criterion was met
    on every plant, else 1. `items` are the --set assignments of a paper scenario; `design_overrides` the parsed
    controller start values of a design scenario (harness.cli.design)."""
    start = time.perf_counter()
    if is_design_scenario(scenario):
        if params is not None:
            raise InputError("accept --scenario: --params applies to paper scenarios only (a design scenario's "
                             "controller comes from its design file)")
        verdicts, nominal, props = design_verdicts(scenario, controller or "design", design_overrides or {}, dist)
    else:
        verdicts, nominal, props = paper_verdicts(scenario, controller or "fsmc", params, items, dist)
    seconds = time.perf_counter() - start
    print(verdict_table(verdicts, nominal))
    failed = [v for v in verdicts if not v.met]
    if junit is not None:
        text = junit_xml(verdicts, props, nominal, seconds)
        atomic_write(Path(junit), lambda f: f.write(text))
    criteria: dict[str, Criterion] = {v.criterion.name: v.criterion for v in verdicts}
    bad = sorted({v.criterion.name for v in failed})
    print(f"accept --scenario: {len(criteria) - len(bad)} of {len(criteria)} criteria met on all "
          f"{props['plants']} plants" + (f"; failed: {', '.join(bad)}" if bad else "")
          + (f" (JUnit XML: {junit})" if junit is not None else ""))
    return 1 if failed else 0
