"""Scenario files (TOML under harness/scenarios/): what to run, and the reference and load signals they define.

A scenario fixes the duration, the plant's communication step, the controller's sample period (an integer
multiple of the plant step), the reference x_ref(t) (with v_ref = a_ref = 0), the external force F_ext(t), start
values for either FMU, and optionally a robustness sweep. The file format is declared once, as the pydantic
models below (unknown or misspelt tables and keys are errors); `python -m harness schema` prints the format
documentation generated from them (docs/scenario-format.md). Every problem is reported as one InputError line
naming the file, the table and the key.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from harness.analysis.criteria import AcceptTable, Criterion, criteria_of
from harness.errors import InputError
from harness.paths import SCENARIOS_DIR, SYSTEMS_DIR, input_file, is_path
from harness.inputs.schema import Strict, describe_schema, load_toml

SCENARIO_DIR = SCENARIOS_DIR
#: The scenarios `python -m harness validate` runs for both controllers.
SIMULATION_SCENARIOS = ("free_motion", "digging", "free_motion_10ms", "digging_10ms", "free_motion_fine")
#: The experiment of Section III-D: 10 ms with measured and estimated signals (system excavator_axis_sensed).
EXPERIMENT_SCENARIOS = ("experiment_free_motion", "experiment_digging")
PAPER_SCENARIOS = SIMULATION_SCENARIOS + EXPERIMENT_SCENARIOS

#: The output the [accept] criteria of a paper scenario read (the piston position) and the inputs (the valve
#: voltage), with their units.
OUTPUT, OUTPUT_UNIT = "x", "m"
INPUTS = {"u": "V"}

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]


def _keys_of_kind(table: Strict, keys: dict[str, tuple[set[str], set[str]]]) -> None:
    """Raise ValueError unless the table sets every required key of its kind and no key of another kind."""
    required, optional = keys[table.kind]
    given = {name for name in type(table).model_fields if name != "kind" and getattr(table, name) is not None}
    missing = sorted(required - given)
    if missing:
        raise ValueError(f"kind '{table.kind}' needs key '{missing[0]}'")
    extra = sorted(given - required - optional)
    if extra:
        raise ValueError(f"key '{extra[0]}' does not apply to kind '{table.kind}' (its keys: "
                         f"{', '.join(sorted(required | optional)) or 'none'})")


class ScenarioTable(Strict):
    """What the scenario is, where it comes from, and its time grid."""

    name: str = Field(description="short name, used in output file names")
    title: str = Field(description="one-line title for figures and the report")
    source: str = Field(description="the paper's sentence (section, figure) the scenario implements")
    interpretation: str = Field("", description="what the paper does not say and had to be decided")
    duration: Positive = Field(description="simulated time [s]")
    plant_step: Positive = Field(description="communication step of the plant FMU [s]")
    controller_period: Positive = Field(description="controller sample period [s], an integer multiple of "
                                                    "plant_step")
    system: str = Field("excavator_axis", min_length=1,
                        description="the system that runs it: the name of a wiring file shipped in "
                                    "harness/systems/ (excavator_axis: plant and controller; excavator_axis_sensed: "
                                    "plant, sensor block and controller), or the path of a wiring file, relative to "
                                    "this scenario file or absolute")

    @model_validator(mode="after")
    def _integer_ratio(self) -> "ScenarioTable":
        ratio = self.controller_period / self.plant_step
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ValueError(f"controller_period = {self.controller_period} is not an integer multiple of "
                             f"plant_step = {self.plant_step}")
        return self


class ReferenceTable(Strict):
    """The reference x_ref(t); v_ref = a_ref = 0 (steps and square edges carry no derivative)."""

    kind: Literal["step", "square"] = Field(description="`step`: x_ref = final for t >= 0; `square`: x_ref "
                                                        "alternates between high and low every period/2")
    final: Finite | None = Field(None, description="kind = step (required): the set point [m]")
    low: Finite | None = Field(None, description="kind = square (required): lower level [m]")
    high: Finite | None = Field(None, description="kind = square (required): upper level [m]")
    period: Positive | None = Field(None, description="kind = square (required): period of the square wave [s]")
    start_high: bool | None = Field(None, description="kind = square: the first half-period is at `high` "
                                                      "(default true)")

    @model_validator(mode="after")
    def _check_kind(self) -> "ReferenceTable":
        _keys_of_kind(self, {"step": ({"final"}, set()), "square": ({"low", "high", "period"}, {"start_high"})})
        return self


class LoadTable(Strict):
    """The external force F_ext(t) on the piston [N]."""

    kind: Literal["none", "cutting_stroke"] = Field(description="`none`: F_ext = 0; `cutting_stroke`: F_ext = "
                                                                "force while a square reference is at `high`")
    force: Finite | None = Field(None, description="kind = cutting_stroke (required): the digging force [N]")

    @model_validator(mode="after")
    def _check_kind(self) -> "LoadTable":
        _keys_of_kind(self, {"none": (set(), set()), "cutting_stroke": ({"force"}, set())})
        return self


class SweepTable(Strict):
    """A robustness sweep: each run draws every listed plant parameter uniformly in nominal*(1 +- variation)."""

    runs: int = Field(ge=1, description="number of drawn plants")
    seed: int = Field(description="seed of numpy's default_rng")
    variation: float = Field(gt=0, lt=1, description="relative half-width of the uniform draws, 0 < variation < 1")
    parameters: list[str] = Field(min_length=1, description="plant parameter names to draw (e.g. M, B_v, F_c)")


class ScenarioFile(Strict):
    """A scenario file: one `[scenario]` table, the signals, start values of either FMU, optionally a sweep.
    Unknown or misspelt tables and keys are errors."""

    scenario: ScenarioTable
    reference: ReferenceTable
    load: LoadTable = Field(LoadTable(kind="none"), description="default: no load")
    plant: dict[str, Finite] = Field(default_factory=dict, description="start values of the plant FMU "
                                     "(hydraulic_axis.fmu) by variable name, e.g. x0 = 0.144")
    controller: dict[str, Finite] = Field(default_factory=dict, description="start values of the controller FMU "
                                          "(fsmc.fmu) by variable name; fuzzy_mode is set by the controller choice")
    sensors: dict[str, Finite] = Field(default_factory=dict, description="start values of the sensor block "
                                       "(axis_sensors.fmu) by variable name, for a system that has one")
    sweep: SweepTable | None = Field(None, description="a robustness sweep of the plant parameters")
    accept: AcceptTable | None = Field(None, description="acceptance criteria on the output x and the input u, "
                                       "checked by `accept --scenario` on the nominal plant and every plant of "
                                       "[sweep] (harness/analysis/criteria.py)")

    @model_validator(mode="after")
    def _load_needs_square(self) -> "ScenarioFile":
        if self.load.kind == "cutting_stroke" and self.reference.kind != "square":
            raise ValueError("[load] kind 'cutting_stroke' needs a square reference")
        if "fuzzy_mode" in self.controller:
            raise ValueError("[controller] fuzzy_mode is set by the controller choice (--controller smc|fsmc), "
                             "not by the scenario")
        return self


@dataclass(frozen=True)
class Sweep:
    """A robustness sweep: each run draws every listed plant parameter uniformly in nominal*(1 +- variation)."""

    runs: int
    seed: int
    variation: float
    parameters: tuple[str, ...]


@dataclass(frozen=True)
class Scenario:
    """One parsed scenario file."""

    name: str
    title: str
    source: str
    interpretation: str
    path: Path
    duration: float
    plant_step: float
    controller_period: float
    reference: dict
    load: dict
    plant: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    sweep: Sweep | None = None
    system: str = "excavator_axis"
    sensors: dict = field(default_factory=dict)
    accept: AcceptTable | None = None
    criteria: tuple[Criterion, ...] = ()

    @property
    def n_steps(self) -> int:
        """Number of plant communication steps."""
        return int(round(self.duration / self.plant_step))

    @property
    def ratio(self) -> int:
        """Controller sample period in plant steps."""
        return int(round(self.controller_period / self.plant_step))

    def times(self) -> np.ndarray:
        """Communication points t_k = k*h, k = 0..n_steps."""
        return np.arange(self.n_steps + 1) * self.plant_step

    def reference_signals(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x_ref, v_ref, a_ref at the given times. Steps and square edges carry no derivative (v_ref = a_ref = 0)."""
        ref = self.reference
        if ref["kind"] == "step":
            x_ref = np.full_like(times, float(ref["final"]))
        else:
            half = float(ref["period"]) / 2.0
            first, second = (ref["high"], ref["low"]) if ref.get("start_high", True) else (ref["low"], ref["high"])
            phase = np.floor(times / half + 1e-9).astype(np.int64) % 2
            x_ref = np.where(phase == 0, float(first), float(second))
        return x_ref, np.zeros_like(times), np.zeros_like(times)

    def load_signal(self, times: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """F_ext at the given times: 0, or the digging force while the reference is at its high level."""
        if self.load["kind"] == "none":
            return np.zeros_like(times)
        return np.where(x_ref == float(self.reference["high"]), float(self.load["force"]), 0.0)


def parse_scenario(path: Path) -> Scenario:
    """Parse and check one scenario file against ScenarioFile; raise InputError (one line) on any problem."""
    path = Path(path)
    data = load_toml(path, ScenarioFile)
    head = data.scenario
    system = head.system
    if is_path(system):  # a wiring file by path, relative to this file: kept as its absolute path
        system = str(input_file(system, SYSTEMS_DIR, "system", base=path.resolve().parent,
                                where=f"{path}: [scenario] system"))
    else:
        input_file(system, SYSTEMS_DIR, "system", where=f"{path}: [scenario] system")
    criteria: list[Criterion] = []
    if data.accept is not None:
        try:
            criteria = criteria_of(data.accept, OUTPUT, OUTPUT_UNIT, INPUTS, f"{path}: [accept]")
        except ValueError as exc:
            raise InputError(str(exc)) from None
    sweep = None
    if data.sweep is not None:
        sweep = Sweep(runs=data.sweep.runs, seed=data.sweep.seed, variation=data.sweep.variation,
                      parameters=tuple(data.sweep.parameters))
    return Scenario(
        name=head.name, title=head.title, source=head.source, interpretation=head.interpretation, path=path,
        duration=head.duration, plant_step=head.plant_step, controller_period=head.controller_period,
        reference=data.reference.model_dump(exclude_none=True), load=data.load.model_dump(exclude_none=True),
        plant=dict(data.plant), controller=dict(data.controller), sweep=sweep, system=system,
        sensors=dict(data.sensors), accept=data.accept, criteria=tuple(criteria),
    )


def format_documentation() -> str:
    """The scenario file format as Markdown, generated from the schema (docs/scenario-format.md)."""
    return describe_schema(ScenarioFile, "Scenario file format") + (
        "\nGenerated from `harness/inputs/scenarios.py` by `python -m harness schema scenario`; "
        "`tests/test_schema_docs.py` checks that this file is up to date.\n")


def available() -> list[str]:
    """Names of the scenario files shipped in harness/scenarios/."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A scenario by name (harness/scenarios/<name>.toml) or by path to a TOML file (harness.paths.input_file:
    a missing or unreadable file is one InputError line)."""
    return parse_scenario(input_file(name_or_path, SCENARIO_DIR, "scenario"))
