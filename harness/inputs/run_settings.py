"""What one `run` or `sweep` of the CLI sets: the named parameter set, the --set overrides on top of it, and
the output file names and metadata that identify them (so runs with different settings never overwrite each
other, and each result says how to reproduce it)."""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

from harness.errors import InputError
from harness.inputs.parameter_sets import DEFAULT_SET, get_parameter_set, overrides_tag
from harness.inputs.assignments import TARGETS, parameters_of, parse_assignments
from harness.inputs.scenarios import Scenario

#: fuzzy_mode of fsmc.fmu for each --controller choice (as harness.simulation.excavator.CONTROLLERS).
LAW = {"smc": 0, "fsmc": 1}


@dataclass(frozen=True)
class RunSetup:
    """The parameter set and overrides of one run, and the start values they amount to."""

    params: str                 # name of the parameter set
    description: str
    plant_overrides: dict       # --set plant values
    controller_overrides: dict  # --set controller values
    plant: dict                 # plant start values the run gets (on top of the scenario's)
    controller: dict            # controller start values the run gets: the set, then the overrides

    @property
    def label(self) -> str:
        """The set's name, plus '+<hash>' of the overrides when there are any."""
        tag = overrides_tag(self.plant_overrides, self.controller_overrides)
        return f"{self.params}+{tag}" if tag else self.params

    def stem(self, scenario: str, controller: str) -> str:
        """Output file stem: <scenario>_<set>[-<hash of the overrides>]_<controller>."""
        return f"{scenario}_{self.label.replace('+', '-')}_{controller}"

    def metadata(self) -> dict:
        """What goes into the result's JSON: the set, its description and the overrides."""
        return {"parameter_set": self.params, "parameter_set_description": self.description,
                "overrides": {"plant": self.plant_overrides, "controller": self.controller_overrides}}


def check_start_values(scenario: Scenario, dist: Path) -> None:
    """Every [plant] / [controller] key of the scenario is a parameter of its FMU, else InputError naming the file,
    the table and the nearest parameter name."""
    known = parameters_of(dist)
    for target, values in (("plant", scenario.plant), ("controller", scenario.controller)):
        for key in values:
            if key not in known[target]:
                near = difflib.get_close_matches(key, known[target], n=1, cutoff=0.5)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                raise InputError(f"{scenario.path}: [{target}] unknown parameter '{key}' of {TARGETS[target]}{hint}")


def resolve_run(scenario: Scenario, controller: str, params: str | None, items: list[str], dist: Path) -> RunSetup:
    """The start values of a run from --params NAME and --set items; InputError for an unknown set, a bad --set,
    a scenario start value the FMU lacks, or a --set fuzzy_mode that contradicts --controller."""
    check_start_values(scenario, dist)
    pset = get_parameter_set(params or DEFAULT_SET)
    plant, overrides = parse_assignments(items, dist)
    if "fuzzy_mode" in overrides and overrides["fuzzy_mode"] != LAW[controller]:
        raise InputError(f"--set fuzzy_mode={overrides['fuzzy_mode']} contradicts --controller {controller} "
                         f"(fuzzy_mode {LAW[controller]}); choose the law with --controller smc|fsmc only")
    overrides.pop("fuzzy_mode", None)
    return RunSetup(params=pset.name, description=pset.description, plant_overrides=plant,
                    controller_overrides=overrides, plant=dict(plant), controller={**pset.controller, **overrides})
