"""What `accept --scenario` reads of a design scenario: its output of interest, its inputs, the criteria of its
[accept] table, the signals of one run, and the robustness set of its [sweep] over the plant FMU's parameters.

The output of interest is the one state `output_index` names (the first state; the single place that chooses it),
or for a design that tracks outputs ([tracking] mode 'output' or 'model') the output y_j = (C_y x)_j it names,
against r_j (DesignScenario.tracked).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.analysis.criteria import Criterion, Signals, criteria_of
from harness.analysis.robust_set import Plant, check_limits, relative_box, vertex_plants
from harness.design.scenario import DesignScenario
from harness.errors import InputError
from harness.simulation.master import Recording


def output_index(scenario: DesignScenario) -> int:
    """The index (0-based) of the state (or of y_j, for a design that tracks outputs) the criteria read: the
    scenario's output of interest ([scenario] output, default the first)."""
    return scenario.output


def output_name(scenario: DesignScenario) -> tuple[str, str]:
    """(name, unit) of the output of interest: the design's name of that state ([plant] states) and its unit, or
    yJ (unit-less) for a design that tracks y = C_y x (DesignScenario.output_label)."""
    return scenario.output_label()


def input_names(scenario: DesignScenario) -> dict[str, str]:
    """The inputs by the design's names ([plant] inputs, default u1..um) -> unit."""
    design = scenario.design
    names = design.input_names or [f"u{j + 1}" for j in range(design.m)]
    units = design.input_units or [""] * design.m
    return dict(zip(names, units))


def scenario_criteria(scenario: DesignScenario) -> list[Criterion]:
    """The criteria of the scenario's [accept] table (empty without one); InputError for an output or input the
    scenario does not have."""
    if scenario.raw.accept is None:
        return []
    output, unit = output_name(scenario)
    try:
        return criteria_of(scenario.raw.accept, output, unit, input_names(scenario), f"{scenario.path}: [accept]")
    except ValueError as exc:
        raise InputError(str(exc)) from None


def run_signals(scenario: DesignScenario, rec: Recording) -> Signals:
    """The Signals of one run of the design's closed loop (a Recording: x[i], x_ref[i], u[j], s[j])."""
    output, unit = output_name(scenario)
    y, y_ref = scenario.tracked(rec)
    inputs = input_names(scenario)
    col = {name: rec.columns[name][:rec.rows] for name in rec.columns}
    m = scenario.design.m
    return Signals(t=col["time"], y=y, y_ref=y_ref,
                   u={name: col[f"u[{j + 1}]"] for j, name in enumerate(inputs)},
                   s=np.column_stack([col[f"s[{j + 1}]"] for j in range(m)]), output=output, output_unit=unit,
                   input_units=inputs, complete=rec.complete)


def plant_limits(plant_fmu: Path) -> dict[str, tuple[float | None, float | None]]:
    """(min, max) of every parameter of the plant FMU (None where it declares none), from its model description."""
    from harness.simulation.fmu import read_fmu_description

    out = {}
    for var in read_fmu_description(plant_fmu).modelVariables:
        if var.causality == "parameter":
            out[var.name] = tuple(None if v in (None, "") else float(v) for v in (var.min, var.max))
    return out


def robustness_set(scenario: DesignScenario, plant_fmu: Path) -> tuple[list[Plant], dict[str, float]]:
    """The plants of the scenario's [sweep] (nominal first, then the vertices, then the draws) and the nominal values
    of its parameters; without a [sweep], the nominal plant only. InputError (one line) for a parameter the plant
    FMU does not have, a parameter with neither `variation` nor a range, an empty or reversed range, or a range
    leaving the FMU's min/max."""
    nominal_plant = Plant("nominal", 0, {})
    sweep = scenario.raw.sweep
    if sweep is None:
        return [nominal_plant], {}
    where = f"{scenario.path}: [sweep]"
    starts = scenario.start_values()["plant"]
    limits = plant_limits(plant_fmu)
    names = tuple(sweep.parameters)
    for name in list(names) + list(sweep.ranges):
        if name not in limits:
            raise InputError(f"{where} parameters: '{name}' is not a parameter of the plant FMU {plant_fmu.name}")
    extra = sorted(set(sweep.ranges) - set(names))
    if extra:
        raise InputError(f"{where} ranges: '{extra[0]}' is not one of [sweep] parameters")
    nominal = {n: float(starts[n]) if n in starts else float(_start(plant_fmu, n)) for n in names}
    low, high = relative_box(names, nominal, sweep.variation or 0.0)
    for name in names:
        if name in sweep.ranges:
            pair = sweep.ranges[name]
            if len(pair) != 2 or not np.all(np.isfinite(pair)) or pair[0] >= pair[1]:
                raise InputError(f"{where} ranges key '{name}': must be [low, high] with low < high, finite")
            low[name], high[name] = float(pair[0]), float(pair[1])
        elif sweep.variation is None:
            raise InputError(f"{where} parameters: '{name}' has no range (give `variation` or ranges.{name})")
        elif nominal[name] == 0.0:
            raise InputError(f"{where} parameters: '{name}' is 0 in the scenario's plant, so a relative range is "
                             f"empty: give ranges.{name} = [low, high]")
    try:
        check_limits(names, low, high, limits, f"{where} parameters")
    except ValueError as exc:
        raise InputError(str(exc)) from None
    rng = np.random.default_rng(sweep.seed)
    draws = [Plant("draw", i, {n: float(rng.uniform(low[n], high[n])) for n in names}) for i in range(sweep.runs)]
    return [nominal_plant, *vertex_plants(names, low, high), *draws], nominal


def _start(plant_fmu: Path, name: str) -> float:
    from harness.simulation.fmu import read_fmu_description

    var = next(v for v in read_fmu_description(plant_fmu).modelVariables if v.name == name)
    return float(var.start)
