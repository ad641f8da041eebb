"""The excavator closed loop (Section III): the scenario -> system adapter over the generic master.

The system -- which FMUs, how they connect, at what rates, which exogenous signals feed which inputs, what is
recorded -- is the wiring file harness/systems/excavator_axis.toml, run by harness.simulation.master.Master (see
there for the order of calls at each communication point). This module only maps a Scenario onto it:

  * times t_k = k * plant_step (the system's step), the controller's period = the scenario's controller_period;
  * exogenous signals x_ref, v_ref, a_ref (Scenario.reference_signals) and F_ext (Scenario.load_signal);
  * start values: each component's scenario table (the wiring's `start_values`), the chosen controller's parameter
    set (the wiring's [parameter_sets], e.g. fsmc -> fuzzy_mode = 1), then the caller's overrides.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from harness.errors import FmuCallError, InputError
from harness.paths import DIST, SYSTEMS_DIR  # the FMU folder: --dist, FSMC_DIST or dist/ (harness/paths.py)
from harness.inputs.scenarios import Scenario
from harness.simulation.master import Master
from harness.simulation.system import System, load_system, named_system

SYSTEM_FILE = SYSTEMS_DIR / "excavator_axis.toml"
SYSTEM = load_system(SYSTEM_FILE)
#: Controller choice -> start values per component: plain SMC (13)+(35), or FSMC with the tanh law (36).
CONTROLLERS = SYSTEM.parameter_sets
COLUMNS = tuple(c.name for c in SYSTEM.columns)
UNITS = SYSTEM.units
PLANT, CONTROLLER = "plant", "controller"
"""The components that --set plant.NAME / controller.NAME and the plant/controller parameters address."""


@dataclass
class RunResult:
    """One closed-loop run: the recorded signals and what produced them."""

    frame: pd.DataFrame
    scenario: str
    controller: str
    plant_params: dict = field(default_factory=dict)
    controller_params: dict = field(default_factory=dict)
    complete: bool = True
    error: str | None = None


def parameter_set(system: System, controller: str) -> dict[str, dict]:
    """The start values per component of the system's controller choice `controller` (its [parameter_sets]);
    InputError naming the system's choices for an unknown one."""
    if controller not in system.parameter_sets:
        raise InputError(f"unknown controller '{controller}' for system {system.name}; choose one of "
                         f"{', '.join(system.parameter_sets)}")
    return {name: dict(values) for name, values in system.parameter_sets[controller].items()}


def scenario_signals(scenario: Scenario) -> dict:
    """The exogenous signals of the excavator system over scenario.times(): x_ref, v_ref, a_ref, F_ext."""
    times = scenario.times()
    x_ref, v_ref, a_ref = scenario.reference_signals(times)
    return {"x_ref": x_ref, "v_ref": v_ref, "a_ref": a_ref, "F_ext": scenario.load_signal(times, x_ref)}


def scenario_start_values(scenario: Scenario, system: System = SYSTEM) -> dict[str, dict]:
    """Component -> the scenario table its `start_values` names (scenario.plant, scenario.controller, ...)."""
    out = {}
    for component in system.components:
        if component.start_values is not None:
            table = getattr(scenario, component.start_values, None)
            if not isinstance(table, Mapping):
                raise InputError(f"scenario {scenario.name}: no start-value table '{component.start_values}' "
                                 f"for component {component.name}")
            out[component.name] = dict(table)
    return out


#: Components that sample at the scenario's controller period (the others step at its plant step).
SAMPLED = ("controller", "sensors")


class ClosedLoop:
    """The FMUs of the excavator system (and of any other system a scenario names, loaded on first use), each set
    loaded once and reset between runs."""

    def __init__(self, dist: Path = DIST) -> None:
        self.dist = Path(dist)
        self.master = Master.load(SYSTEM, dist)
        self._masters = {SYSTEM.name: self.master}

    def master_for(self, scenario: Scenario) -> Master:
        """The loaded master of the system the scenario names (harness/systems/<scenario.system>.toml)."""
        if scenario.system not in self._masters:
            self._masters[scenario.system] = Master.load(named_system(scenario.system), self.dist)
        return self._masters[scenario.system]

    @property
    def plant(self):
        """The plant's FMU instance."""
        return self.master.fmus[PLANT]

    @property
    def controller(self):
        """The controller's FMU instance."""
        return self.master.fmus[CONTROLLER]

    def close(self) -> None:
        """Free every instance."""
        for master in self._masters.values():
            master.close()

    def __enter__(self) -> "ClosedLoop":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run(self, scenario: Scenario, controller: str = "fsmc", plant_params: Mapping[str, float] | None = None,
            controller_params: Mapping[str, float] | None = None) -> RunResult:
        """Run one scenario. Bad parameters raise InputError; an FMI failure mid-run returns the rows recorded so far
        with complete=False and the error."""
        master = self.master_for(scenario)
        chosen = parameter_set(master.system, controller)
        plant_params = dict(plant_params or {})
        controller_params = dict(controller_params or {})
        start = scenario_start_values(scenario, master.system)
        overrides = {PLANT: plant_params, CONTROLLER: controller_params}
        for name in master.system.names:
            start[name] = {**chosen.get(name, {}), **start.get(name, {}), **overrides.get(name, {})}
        periods = {name: scenario.controller_period for name in SAMPLED if name in master.system.names}
        recording = master.run(scenario.times(), scenario_signals(scenario), start, step=scenario.plant_step,
                               periods=periods)
        frame = pd.DataFrame(recording.columns)
        frame.attrs["units"] = dict(recording.units)
        return RunResult(frame=frame, scenario=scenario.name, controller=controller, plant_params=plant_params,
                         controller_params=controller_params, complete=recording.complete, error=recording.error)


def run_scenario(scenario: Scenario, controller: str = "fsmc", plant_params: Mapping[str, float] | None = None,
                 controller_params: Mapping[str, float] | None = None, dist: Path = DIST) -> RunResult:
    """Load both FMUs, run one scenario, free them."""
    with ClosedLoop(dist) as loop:
        return loop.run(scenario, controller, plant_params, controller_params)


__all__ = ["ClosedLoop", "RunResult", "run_scenario", "parameter_set", "COLUMNS", "UNITS", "CONTROLLERS", "SYSTEM", "FmuCallError"]
