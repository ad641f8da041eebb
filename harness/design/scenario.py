"""Scenarios for design files (designs/scenarios/NAME.toml): a design's controller and plant FMUs in closed loop.

A design scenario names the design, the run (duration, plant step, controller period), the initial state, the
reference (zero, or a step of x_ref with dx_ref = 0, as the excavator's steps carry no derivative), the disturbance
w(t) (none, or a step), optionally a perturbed plant (A, B given, or the nominal ones scaled entry by entry) and
controller start-value overrides. The system it runs is the design's loop, made from data by `design_system`:

    plant.x[i] -> controller.x[i],  controller.u[j] -> plant.u[j],
    x_ref[i] -> controller.x_ref[i],  dx_ref[i] -> controller.dx_ref[i],  w[i] -> plant.w[i],

with the plant first at each t_k (its x has no direct feedthrough), and x, the controller's outputs and the
exogenous signals recorded.

A design that tracks outputs ([tracking] mode "output" or "model") takes r (m values) instead: the FMU makes its
own x_ref, dx_ref from r (harness.design.tracking), so the loop wires `r[j] -> controller.r[j]` in place of x_ref,
dx_ref; `[reference] r` gives the step of r (`value`, n values of x_ref, is then refused, and `r` in mode "state").
The run records r[j] and adds the columns y[j] = (C_y x)_j, computed from the recorded x after the run (unit-less:
a row of C_y may weigh states of different units; numbered, as the design file names no outputs). The output of
interest is then y_j (`[scenario] output = "yJ"`, default y1) with its reference r_j: settling, overshoot and
steady-state error are those of y_j against the step of r_j.

`[plant] fmu` puts a plant FMU of the user's (any FMI 2.0 or 3.0 Co-Simulation FMU) in place of the design's
linear plant: its outputs `states` are x[1..n], its inputs `inputs` take u[1..m], `start` gives its start values
(checked by harness.design.plant_fmu); w is then not connected (`[disturbance]` must be none), the columns are the
same but for w[i], and the recorded x at t_0 must be `[initial] x0`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from harness import paths
from harness.errors import InputError
from harness.analysis.criteria import AcceptTable
from harness.inputs.schema import Strict, load_toml
from harness.simulation.master import Master, Recording
from harness.simulation import design_system as designs
from harness.simulation.system import System
from harness.design import naming
from harness.design.metrics import design_metrics, metric_units
from harness.design.plant_fmu import PlantFmu, check_plant_fmu
from harness.design.synthesis import Design, load_design

ROOT = paths.ROOT
DESIGNS = paths.DESIGNS_DIR
SCENARIOS = paths.DESIGN_SCENARIOS_DIR


class RunTable(Strict):
    """[scenario]: what runs, for how long, at which rates."""

    name: str = Field(pattern=r"^[A-Za-z0-9_]+$", description="scenario name (the file's stem)")
    title: str = Field(min_length=1, description="one line for figures and the report")
    source: str = Field(min_length=1, description="where the scenario comes from; our choices said so")
    design: str = Field(min_length=1, description="the design: the name of a design file shipped in designs/ "
                        "(designs/<design>.toml), or the path of a design file, relative to this scenario file "
                        "or absolute")
    duration: float = Field(gt=0, allow_inf_nan=False, description="s")
    plant_step: float = Field(gt=0, allow_inf_nan=False, description="s, the plant's communication step")
    controller_period: float = Field(gt=0, allow_inf_nan=False,
                                     description="s, an integer multiple of plant_step")
    output: str | None = Field(None, description="the output of interest: the name of a state of the design "
                               "([plant] states; default: the first state), or for a design whose [tracking] mode "
                               "is 'output' or 'model' one of y1..ym, y = C_y x (default y1); settling time, "
                               "overshoot and steady-state error are those of this output against its reference "
                               "(harness/design/metrics.py)")


class InitialTable(Strict):
    """[initial]: the plant's initial state."""

    x0: list[float] = Field(description="n values")


class ReferenceTable(Strict):
    """[reference]: x_ref(t) with dx_ref = 0 (a step carries no derivative); for a design whose [tracking] mode is
    'output' or 'model', r(t) for y = C_y x instead."""

    kind: Literal["zero", "step"] = Field(description="'zero': x_ref = 0 (r = 0); 'step': x_ref = value (r = r) from "
                                          "`time` on")
    value: list[float] | None = Field(None, description="n values of the step of x_ref ([tracking] mode 'state')")
    r: list[float] | None = Field(None, description="m values of the step of r, the reference of y = C_y x "
                                  "([tracking] mode 'output' or 'model')")
    time: float = Field(0.0, ge=0, allow_inf_nan=False, description="s, when the step happens")


class DisturbanceTable(Strict):
    """[disturbance]: w(t) of (1)."""

    kind: Literal["none", "step"] = Field(description="'none', or 'step': w = value from `time` on")
    value: list[float] | None = Field(None, description="n values of w during the step")
    time: float = Field(0.0, ge=0, allow_inf_nan=False, description="s, when the step happens")


class PlantTable(Strict):
    """[plant]: the plant the controller meets (default: the nominal one of the design; or a plant FMU of yours)."""

    A: list[list[float]] | None = Field(None, description="n x n, instead of the nominal A")
    B: list[list[float]] | None = Field(None, description="n x m, instead of the nominal B")
    A_scale: list[list[float]] | None = Field(None, description="n x n factors applied to the nominal A entry-wise")
    B_scale: list[list[float]] | None = Field(None, description="n x m factors applied to the nominal B entry-wise")
    fmu: str | None = Field(None, min_length=1, description="a plant FMU of yours (FMI 2.0 or 3.0 Co-Simulation) "
                            "instead of the design's linear plant: its path, relative to this scenario file or "
                            "absolute; not with A, B, A_scale, B_scale, nor a [disturbance] (w reaches the design's "
                            "plant only)")
    states: list[str] | None = Field(None, description="with fmu: the FMU's n output variables that are x[1..n], "
                                     "in order (causality output, Real/Float64, no direct feedthrough from the "
                                     "inputs, units as the design's state_units where both declare one)")
    inputs: list[str] | None = Field(None, description="with fmu: the FMU's m input variables that take u[1..m], "
                                     "in order (causality input, Real/Float64, units as the design's input_units)")
    start: dict[str, float] | None = Field(None, description="with fmu: start values of the FMU's parameters, "
                                           "inputs or states by name, set before initialization")


class DesignSweepTable(Strict):
    """[sweep]: the robustness set of `accept --scenario` over parameters of the design's plant FMU (e.g. entries of
    A and B by their FMI names, "A[2,3]"): the nominal plant (the scenario's), the vertices of the box
    (harness/analysis/robust_set.py) and `runs` uniform random draws in it. A parameter's range is
    nominal * (1 -+ variation), or [low, high] from `ranges`; it must stay within the FMU's min/max."""

    parameters: list[str] = Field(min_length=1, description="names of plant FMU parameters, e.g. \"A[2,3]\"")
    variation: float | None = Field(None, gt=0, lt=1, description="relative half-width of every range without an "
                                    "entry in `ranges`")
    ranges: dict[str, list[float]] = Field({}, description="absolute [low, high] per parameter, e.g. "
                                           "{\"B[2,1]\" = [0.5, 2.0]}")
    runs: int = Field(0, ge=0, description="number of random draws (default 0: vertices and nominal only)")
    seed: int = Field(0, description="seed of numpy's default_rng for the draws")


class DesignScenarioFile(Strict):
    """A design scenario: one closed-loop run of a design's controller and plant FMUs."""

    scenario: RunTable
    initial: InitialTable
    reference: ReferenceTable = ReferenceTable(kind="zero")
    disturbance: DisturbanceTable = DisturbanceTable(kind="none")
    plant: PlantTable = PlantTable()
    controller: dict[str, float | int] = Field({}, description="controller start values by FMI name, e.g. "
                                               "'phi_bl[1]' = 0.1 or fuzzy_mode = 0")
    accept: AcceptTable | None = Field(None, description="acceptance criteria on the output and the inputs, "
                                       "checked by `accept --scenario` (harness/analysis/criteria.py)")
    sweep: DesignSweepTable | None = Field(None, description="the robustness set of `accept --scenario`")


@dataclass
class DesignScenario:
    """A checked design scenario with its design."""

    path: Path
    raw: DesignScenarioFile
    design: Design
    x0: np.ndarray
    A: np.ndarray
    B: np.ndarray
    plant_fmu: PlantFmu | None = None

    @property
    def name(self) -> str:
        """The scenario's name."""
        return self.raw.scenario.name

    @property
    def tracks_outputs(self) -> bool:
        """Whether the design tracks r for y = C_y x ([tracking] mode 'output' or 'model')."""
        return self.design.tracking_mode != "state"

    @property
    def output(self) -> int:
        """0-based index of the output of interest ([scenario] output; default 0): among the design's states, or
        among y_1..y_m when the design tracks outputs."""
        name = self.raw.scenario.output
        if name is None:
            return 0
        return output_names(self.design.m).index(name) if self.tracks_outputs else self.design.state_names.index(name)

    def output_label(self) -> tuple[str, str]:
        """(name, unit) of the output of interest: the state's name and unit, or yJ and "" (unit-less)."""
        if self.tracks_outputs:
            return output_names(self.design.m)[self.output], ""
        return self.design.state_names[self.output], self.design.state_units[self.output]

    def tracked(self, rec: Recording) -> tuple[np.ndarray, np.ndarray]:
        """(y, its reference) of the output of interest over the recorded rows: x_i and x_ref,i, or y_j = (C_y x)_j
        and r_j when the design tracks outputs."""
        k, rows = self.output + 1, rec.rows
        if self.tracks_outputs:
            return rec.columns[f"y[{k}]"][:rows], rec.columns[f"r[{k}]"][:rows]
        return rec.columns[f"x[{k}]"][:rows], rec.columns[f"x_ref[{k}]"][:rows]

    @property
    def ratio(self) -> int:
        """Controller period in plant steps."""
        return int(round(self.raw.scenario.controller_period / self.raw.scenario.plant_step))

    def metrics(self, rec: Recording) -> dict[str, float]:
        """The metrics of a complete run of this scenario (harness.design.metrics.design_metrics of its output)."""
        return design_metrics(rec, self.design.n, self.design.m, self.step_times(), self.design.phi_bl, self.output,
                              tracked=self.tracked(rec))

    def metric_units(self) -> dict[str, str]:
        """The unit of each metric for this scenario's output and the design's inputs."""
        return metric_units(self.output_label()[1], self.design.input_units)

    def times(self) -> np.ndarray:
        """Communication points t_k = k h, k = 0..N."""
        run = self.raw.scenario
        return np.arange(int(round(run.duration / run.plant_step)) + 1) * run.plant_step

    def step_times(self) -> list[float]:
        """The times at which the reference or the disturbance steps (where a new transient starts)."""
        return [table.time for table, kind in ((self.raw.reference, "step"), (self.raw.disturbance, "step"))
                if table.kind == kind]

    def signals(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """The exogenous signals x_ref[i], dx_ref[i], w[i] over the given times, and r[j] for a design that tracks
        outputs (x_ref, dx_ref are then zero: the loop does not wire them, run_design_scenario leaves them out)."""
        n = self.design.n
        out: dict[str, np.ndarray] = {}
        ref, dist = self.raw.reference, self.raw.disturbance
        for j in range(self.design.m if self.tracks_outputs else 0):
            out[f"r[{j + 1}]"] = (np.where(times >= ref.time - 1e-12, ref.r[j], 0.0)
                                  if ref.kind == "step" and ref.r is not None
                                  else np.zeros_like(times))
        for i in range(n):
            x_ref = np.zeros_like(times)
            if ref.kind == "step" and ref.value is not None:
                x_ref = np.where(times >= ref.time - 1e-12, ref.value[i], 0.0)
            w = np.zeros_like(times)
            if dist.kind == "step":
                w = np.where(times >= dist.time - 1e-12, dist.value[i], 0.0)
            out[f"x_ref[{i + 1}]"], out[f"dx_ref[{i + 1}]"], out[f"w[{i + 1}]"] = x_ref, np.zeros_like(times), w
        return out

    def start_values(self) -> dict[str, dict[str, float | int]]:
        """Start values per component: the plant's A, B, x0 (a plant FMU's: its `start`) and the controller's
        overrides."""
        if self.plant_fmu is not None:
            return {"plant": dict(self.plant_fmu.start), "controller": dict(self.raw.controller)}
        n, m = self.design.n, self.design.m
        plant = {f"x0[{i + 1}]": float(self.x0[i]) for i in range(n)}
        plant.update({f"A[{i + 1},{k + 1}]": float(self.A[i, k]) for i in range(n) for k in range(n)})
        plant.update({f"B[{i + 1},{j + 1}]": float(self.B[i, j]) for i in range(n) for j in range(m)})
        return {"plant": plant, "controller": dict(self.raw.controller)}


def scenario_system(scenario: DesignScenario) -> System:
    """The system a design scenario runs: the design's loop, with the plant FMU of `[plant] fmu` if it names one."""
    run = scenario.raw.scenario
    system = design_system(scenario.design, run.plant_step, run.controller_period)
    plant = scenario.plant_fmu
    return system if plant is None else designs.plant_fmu_system(system, str(plant.path), plant.states, plant.inputs)


def design_system(design: Design, plant_step: float, controller_period: float) -> System:
    """The closed loop of a design's two FMUs (harness.simulation.design_system, the wiring in this module's docstring),
    its columns in the design's units (harness.design.naming); InputError if the controller period is not an
    integer multiple of the plant step."""
    try:
        return designs.design_system(design.name, design.n, design.m, plant_step, controller_period,
                                     units=naming.element_units(design),
                                     tracks_outputs=design.tracking_mode != "state")
    except ValueError as exc:
        raise InputError(str(exc)) from None


def _vector(path: Path, where: str, values: list[float] | None, n: int) -> np.ndarray:
    if values is None or len(values) != n or not np.all(np.isfinite(values)):
        raise InputError(f"{path}: {where}: must be {n} finite numbers")
    return np.array(values, dtype=float)


def _matrix(path: Path, where: str, rows: list[list[float]], shape: tuple[int, int]) -> np.ndarray:
    array = np.array(rows, dtype=float) if rows and len({len(r) for r in rows}) == 1 else np.zeros((0, 0))
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise InputError(f"{path}: {where}: must be a {shape[0]} x {shape[1]} matrix of finite numbers")
    return array


def load_design_scenario(name_or_path: str | Path) -> DesignScenario:
    """A design scenario by name (designs/scenarios/<name>.toml) or path; its design by name (designs/<name>.toml)
    or by path relative to the scenario file; InputError (one line) on any problem."""
    path = paths.input_file(name_or_path, SCENARIOS, "design scenario")
    raw = load_toml(path, DesignScenarioFile)
    design_file = paths.input_file(raw.scenario.design, DESIGNS, "design", base=path.parent,
                                   where=f"{path}: [scenario] design")
    design = load_design(design_file)
    n, m = design.n, design.m
    tracks = design.tracking_mode != "state"
    if raw.scenario.output is not None and tracks and raw.scenario.output not in output_names(m):
        raise InputError(f"{path}: [scenario] output: '{raw.scenario.output}' is not an output of design "
                         f"{design.name}, which tracks y = C_y x ([tracking] mode '{design.tracking_mode}'; outputs: "
                         f"{', '.join(output_names(m))})")
    if raw.scenario.output is not None and not tracks and raw.scenario.output not in design.state_names:
        raise InputError(f"{path}: [scenario] output: '{raw.scenario.output}' is not a state of design "
                         f"{design.name} (states: {', '.join(design.state_names)})")
    x0 = _vector(path, "[initial] x0", raw.initial.x0, n)
    _check_reference(path, raw.reference, design)
    if raw.disturbance.kind == "step":
        _vector(path, "[disturbance] value", raw.disturbance.value, n)
    plant = raw.plant
    plant_fmu = _plant_fmu(path, design, raw) if plant.fmu is not None else None
    if plant_fmu is None and (plant.states, plant.inputs, plant.start) != (None, None, None):
        raise InputError(f"{path}: [plant] states, inputs and start name variables of a plant FMU: give "
                         "[plant] fmu, or leave them out")
    if plant.A is not None and plant.A_scale is not None or plant.B is not None and plant.B_scale is not None:
        raise InputError(f"{path}: [plant]: give A or A_scale (B or B_scale), not both")
    A = _matrix(path, "[plant] A", plant.A, (n, n)) if plant.A is not None else design.A.copy()
    B = _matrix(path, "[plant] B", plant.B, (n, m)) if plant.B is not None else design.B.copy()
    if plant.A_scale is not None:
        A = A * _matrix(path, "[plant] A_scale", plant.A_scale, (n, n))
    if plant.B_scale is not None:
        B = B * _matrix(path, "[plant] B_scale", plant.B_scale, (n, m))
    design_system(design, raw.scenario.plant_step, raw.scenario.controller_period)  # the rates must fit
    return DesignScenario(path=path, raw=raw, design=design, x0=x0, A=A, B=B, plant_fmu=plant_fmu)


def output_names(m: int) -> list[str]:
    """The names of the outputs y = C_y x of a design that tracks outputs: y1..ym."""
    return [f"y{j + 1}" for j in range(m)]


def _check_reference(path: Path, ref: ReferenceTable, design: Design) -> None:
    """InputError unless [reference] fits the design's tracking mode: a step gives `value` (n values of x_ref) in
    mode 'state', `r` (m values) in modes 'output' and 'model' (the other key is refused in either kind)."""
    mode = design.tracking_mode
    wanted, other = ("value", "r") if mode == "state" else ("r", "value")
    if getattr(ref, other) is not None:
        what = ("n values of x_ref, for a design in [tracking] mode 'state'" if other == "value" else
                "m values of the reference of y = C_y x, for a design in [tracking] mode 'output' or 'model'")
        raise InputError(f"{path}: [reference] {other}: design {design.name} is in [tracking] mode '{mode}'; {other} "
                         f"gives {what}: give {wanted}")
    if ref.kind == "step":
        _vector(path, f"[reference] {wanted}", getattr(ref, wanted), design.n if wanted == "value" else design.m)


def _plant_fmu(path: Path, design: Design, raw: DesignScenarioFile) -> PlantFmu:
    """The checked [plant] fmu (InputError if a linear-plant key or a disturbance comes with it)."""
    plant = raw.plant
    linear = [key for key in ("A", "B", "A_scale", "B_scale") if getattr(plant, key) is not None]
    if linear:
        raise InputError(f"{path}: [plant]: fmu replaces the design's linear plant; {', '.join(linear)} "
                         "(perturbations of that plant) cannot come with it")
    if raw.disturbance.kind != "none":
        raise InputError(f"{path}: [disturbance] kind = \"{raw.disturbance.kind}\": w enters the design's linear "
                         "plant only; with [plant] fmu the plant is yours (model its disturbance in the FMU), so "
                         "give kind = \"none\"")
    return check_plant_fmu(path, design, plant.fmu, plant.states, plant.inputs, plant.start)


def run_design_scenario(scenario: DesignScenario, dist: Path,
                        controller: dict[str, float | int] | None = None) -> Recording:
    """Run a design scenario on dist/<design>.fmu and dist/<design>_plant.fmu, or the scenario's plant FMU (extra
    controller overrides on top of the scenario's). An FMI failure mid-run returns the rows so far with the error;
    a plant FMU whose recorded states at t_0 are not [initial] x0 is an InputError."""
    system = scenario_system(scenario)
    starts = scenario.start_values()
    starts["controller"].update(controller or {})
    times = scenario.times()
    signals = {name: values for name, values in scenario.signals(times).items() if name in system.signals}
    with Master.load(system, dist) as master:
        rec = master.run(times, signals, starts)
    if scenario.plant_fmu is not None and rec.rows:
        _check_initial_state(scenario, system, rec)
    record_outputs(scenario, rec)
    return rec


def record_outputs(scenario: DesignScenario, rec: Recording) -> None:
    """Add the columns y[j] = (C_y x)_j (unit-less) to a run of a design that tracks outputs, from its recorded x
    (the FMUs have no output y); nothing for a design in mode 'state'."""
    if scenario.tracks_outputs:
        design = scenario.design
        x = np.column_stack([rec.columns[f"x[{i + 1}]"] for i in range(design.n)])
        for j in range(design.m):
            rec.columns[f"y[{j + 1}]"] = x @ design.C_y[j]
            rec.units[f"y[{j + 1}]"] = ""


def _check_initial_state(scenario: DesignScenario, system: System, rec: Recording) -> None:
    """InputError unless a plant FMU's recorded states at t_0 are the scenario's x0 (to 1e-9 relative): x0 is the
    design's initial state, a plant FMU's comes from its own start values."""
    plant = scenario.plant_fmu
    column = {c.source: c.name for c in system.columns}
    x = np.array([rec.columns[column[f"{designs.PLANT}.{name}"]][0] for name in plant.states])
    if not np.allclose(x, scenario.x0, rtol=1e-9, atol=1e-12):
        raise InputError(f"{scenario.path}: [initial] x0 = {scenario.x0.tolist()}, but {plant.path.name} starts at "
                         f"{', '.join(f'{n} = {v:.6g}' for n, v in zip(plant.states, x))}: set its initial state "
                         "with [plant] start, or x0 to match")
