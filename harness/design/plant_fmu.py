"""A plant FMU of the user's in a design scenario (`[plant] fmu = "MyPlant.fmu"`): checked against the design.

The design's exact linear plant (NAME_plant.fmu) is replaced by any FMI 2.0 or 3.0 Co-Simulation FMU, whose output
variables `states` are x[1..n] (in order) and whose input variables `inputs` take u[1..m]. What can be checked from
its model description is, each problem one InputError line naming the scenario file, the key and what is wrong:

* the file: it exists, can be read, is a readable FMI 2.0 or 3.0 FMU with a Co-Simulation interface and a binary
  for this platform (harness.simulation.fmu.read_fmu_description);
* the names: n states and m inputs, each a variable of the FMU (FMI 2.0 names; an FMI 3.0 array element as
  `name[i]`), all different; every state of causality output, every input of causality input, all Real (FMI 2.0)
  or Float64 (FMI 3.0);
* the units: where the design declares a unit (`[plant] state_units`, `input_units`) and the FMU declares one for
  the variable (its `unit`, or the unit of its `declaredType`), the two unit names are equal;
* direct feedthrough: no state output depends directly on a named input (FMI 2.0 ModelStructure/Outputs
  `dependencies`, FMI 3.0 <Output dependencies>). The master reads x at t_k before it sets u(t_k), so a state that
  depended on u directly would be recorded and fed back from the previous u. An output without a dependency list
  may, by the standard, depend on every input: it is accepted as a state (the scenario says it is one, and
  exporters such as pythonfmu write no lists) and a note says so;
* `start`: each name a variable of the FMU that can be given a start value (not a constant, not a
  calculatedParameter, not initial = "calculated"), each value finite.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness.errors import InputError
from harness.simulation.fmi3_elements import element_table, scalar_outputs
from harness.simulation.fmu import read_fmu_description

__all__ = ["PlantFmu", "check_plant_fmu", "declared_unit"]

REAL_TYPES = ("Real", "Float64")
"""The variable types the master connects: FMI 2.0 Real, FMI 3.0 Float64."""


@dataclass(frozen=True)
class PlantFmu:
    """A checked plant FMU: its path, the variables that are x[1..n] and u[1..m], start values, and notes (what
    was assumed where the FMU says nothing)."""

    path: Path
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    start: dict[str, float]
    notes: tuple[str, ...] = ()


def declared_unit(variable: Any) -> str:
    """The unit a model description declares for a variable: its own `unit`, else its declaredType's; '' if none."""
    unit = getattr(variable, "unit", None)
    if not unit and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or ""


def _fmu_file(where: str, value: str, base: Path) -> Path:
    path = Path(value).expanduser()
    path = path if path.is_absolute() else base / path
    if not path.exists():
        raise InputError(f"{where}: {value}: no such file (looked in {base})" if not Path(value).is_absolute()
                         else f"{where}: {value}: no such file")
    if not path.is_file():
        raise InputError(f"{where}: {value}: not a file")
    if not os.access(path, os.R_OK):
        raise InputError(f"{where}: {value}: cannot be read (permission denied)")
    return path.resolve()


def _names(where: str, names: list[str] | None, count: int, what: str, key: str) -> tuple[str, ...]:
    if names is None:
        raise InputError(f"{where}: [plant] fmu needs `{key}`: the {count} {what}, in order")
    if len(names) != count:
        raise InputError(f"{where}: [plant] {key}: {len(names)} names, the design has {count} {what}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"{where}: [plant] {key}: {', '.join(twice)} named twice")
    return tuple(names)


def _default_initial(variable: Any) -> str | None:
    """The `initial` a variable without one has (FMI 2.0 and 3.0 alike): 'calculated' for an output, a local or a
    calculatedParameter that is not a constant, else None (exact, or no initial at all)."""
    if variable.variability != "constant" and variable.causality in ("output", "local", "calculatedParameter"):
        return "calculated"
    return None


def check_plant_fmu(scenario: Path, design: Any, fmu: str, states: list[str] | None, inputs: list[str] | None,
                    start: dict[str, float] | None) -> PlantFmu:
    """The plant FMU `fmu` (relative to the scenario file's folder, or absolute) checked against the design
    (n, m, state_units, input_units) as the module docstring says; InputError (one line) on the first problem."""
    where = str(scenario)
    path = _fmu_file(f"{where}: [plant] fmu", fmu, scenario.parent)
    try:
        description = read_fmu_description(path)
    except InputError as exc:
        raise InputError(f"{where}: [plant] fmu: {exc}") from None
    label = path.name
    table = element_table(description, label)
    variables = {name: element.variable for name, element in table.items()}
    states = _names(where, states, design.n, "states x[1..n]", "states")
    inputs = _names(where, inputs, design.m, "inputs u[1..m]", "inputs")
    for key, names, causality in (("states", states, "output"), ("inputs", inputs, "input")):
        for name in names:
            if name not in variables:
                known = ", ".join(sorted(n for n, v in variables.items() if v.causality == causality)) or "none"
                raise InputError(f"{where}: [plant] {key}: {label} has no variable '{name}' (its {causality}s: "
                                 f"{known})")
            variable = variables[name]
            if variable.causality != causality:
                raise InputError(f"{where}: [plant] {key}: {name} of {label} has causality {variable.causality}, "
                                 f"not {causality}")
            if variable.type not in REAL_TYPES:
                raise InputError(f"{where}: [plant] {key}: {name} of {label} is {variable.type}; the master "
                                 "connects Real (FMI 2.0) and Float64 (FMI 3.0) variables only")
    notes = []
    undeclared = []
    dependencies = dict(scalar_outputs(description))
    for name in states:
        deps = dependencies.get(name)
        if deps is None:
            undeclared.append(name)
            continue
        direct = [u for u in inputs if u in deps]
        if direct:
            raise InputError(f"{where}: [plant] states: {name} of {label} depends directly on the input "
                             f"{direct[0]} (its ModelStructure dependencies): a state has no direct feedthrough; "
                             "name the FMU's state outputs")
    for key, names, units in (("states", states, design.state_units), ("inputs", inputs, design.input_units)):
        for name, unit in zip(names, units):
            declared = declared_unit(variables[name])
            if unit and declared and unit != declared:
                raise InputError(f"{where}: [plant] {key}: {name} of {label} is in '{declared}', the design "
                                 f"{design.path.name} declares '{unit}'")
    if undeclared:
        notes.append(f"{label} declares no dependencies for {', '.join(undeclared)}: taken as states without "
                     "direct feedthrough, as [plant] states says they are")
    values: dict[str, float] = {}
    for name, value in (start or {}).items():
        if name not in variables:
            raise InputError(f"{where}: [plant] start: {label} has no variable '{name}'")
        variable = variables[name]
        initial = variable.initial or _default_initial(variable)
        if variable.variability == "constant" or variable.causality == "calculatedParameter" or initial == "calculated":
            kind = ("a constant" if variable.variability == "constant" else "a calculatedParameter"
                    if variable.causality == "calculatedParameter" else "calculated (initial = \"calculated\")")
            raise InputError(f"{where}: [plant] start: {name} of {label} is {kind}; it takes no start value")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{where}: [plant] start: {name} = {value!r} is not a finite number")
        values[name] = value
    return PlantFmu(path=path, states=states, inputs=inputs, start=values, notes=tuple(notes))
