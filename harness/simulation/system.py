"""A co-simulation system as data: which FMUs, how they are connected, at what rates, which exogenous signals feed
which inputs, and what is recorded.

One `System` is what the master (harness.simulation.master) runs and what the SSD writer (harness.simulation.ssd)
describes for external tools. It is read from a wiring file (TOML, schema below, e.g.
harness/systems/excavator_axis.toml) or from an SSP 1.0 SystemStructureDescription (harness.simulation.ssd):

    [system]
    name = "excavator_axis"
    description = "..."
    step = 0.001                 # s, the master's communication step h (the grid t_k = k h)
    order = ["plant", "controller"]  # evaluation order at each t_k (default: the order of [[component]])
    outputs = ["x", "u"]         # recorded columns exposed as system outputs in the SSD

    [[component]]
    name = "plant"
    fmu = "hydraulic_axis.fmu"   # file name in the dist folder
    ratio = 1                    # communication period in steps h (or: period = 0.001, a multiple of step)
    start_values = "plant"       # the scenario table that holds this component's start values

A component's `fmu` without a folder ("hydraulic_axis.fmu") is a file of the dist folder (and under --fmi 3 its
twin in dist/fmi3/); with one ("./MyPlant.fmu", "fmus/plant.fmu", "/abs/plant.fmu", "~/plant.fmu") it is that
file, relative to the wiring file, loaded as it is whatever the FMI version chosen. `outputs_are_states = true`
says that the outputs the master reads of that component are states: where its model description gives an output
no dependency list (FMI 2.0: then it may depend on every input), the master takes it to depend on no input (a
dependency list the FMU gives still counts).

    [wiring]
    connections = ["plant.x -> controller.x", "controller.u -> plant.u"]
    inputs = ["x_ref -> controller.x_ref"]   # exogenous signal -> component input

    [[record]]
    name = "x"                   # column name
    source = "plant.x"           # "time", an exogenous signal name, or component.variable
    unit = "m"

    [parameter_sets.fsmc]        # named start-value overrides per component (e.g. the paper's two controllers)
    controller = { fuzzy_mode = 1 }

Component and signal names contain no dot; a port is `component.variable`, split at the first dot (the variable
may be an FMI structured name such as `x[1]`). Every input has at most one source.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Union

from pydantic import Field

from harness.errors import InputError
from harness.paths import SYSTEMS_DIR, input_file
from harness.inputs.schema import Strict, load_toml

__all__ = ["Port", "Component", "Connection", "Input", "Column", "System", "load_system", "system_from_data",
           "to_toml", "named_system", "available_systems", "fmu_by_path", "TIME", "ARROW", "SYSTEMS_DIR"]

TIME = "time"
"""The record source (and column) holding the communication points t_k."""
ARROW = "->"
"""The shipped wiring files, harness/systems/<name>.toml."""


@dataclass(frozen=True)
class Port:
    """A variable of one component."""

    component: str
    variable: str

    def __str__(self) -> str:
        return f"{self.component}.{self.variable}"

    @classmethod
    def parse(cls, text: str) -> "Port":
        """`component.variable` -> Port; ValueError if there is no dot or a side is empty."""
        component, dot, variable = text.strip().partition(".")
        if not dot or not component or not variable:
            raise ValueError(f"'{text.strip()}' is not component.variable")
        return cls(component, variable)


@dataclass(frozen=True)
class Component:
    """One FMU instance of the system."""

    name: str
    fmu: str
    ratio: int = 1
    start_values: str | None = None
    outputs_are_states: bool = False

    @property
    def by_path(self) -> bool:
        """True if `fmu` names a file by path (absolute after load_system), not a file of the dist folder."""
        return fmu_by_path(self.fmu)


def fmu_by_path(fmu: str) -> bool:
    """Whether a component's fmu names a file by path (a folder separator or a leading '~') rather than a file of
    the dist folder."""
    return "/" in fmu or "\\" in fmu or fmu.startswith("~")


@dataclass(frozen=True)
class Connection:
    """An output of one component feeding an input of another."""

    source: Port
    target: Port

    def __str__(self) -> str:
        return f"{self.source} {ARROW} {self.target}"


@dataclass(frozen=True)
class Input:
    """An exogenous signal (given per communication point by the caller) feeding a component input."""

    signal: str
    target: Port

    def __str__(self) -> str:
        return f"{self.signal} {ARROW} {self.target}"


@dataclass(frozen=True)
class Column:
    """A recorded column: the time, an exogenous signal, or a component variable."""

    name: str
    source: str
    unit: str = ""

    @property
    def port(self) -> Port | None:
        """The component variable recorded, or None for the time or an exogenous signal."""
        return Port.parse(self.source) if "." in self.source else None


StartValues = dict[str, Union[float, int]]


@dataclass(frozen=True)
class System:
    """A checked system description (see the module docstring). `components` is in evaluation order."""

    name: str
    step: float
    components: tuple[Component, ...]
    connections: tuple[Connection, ...] = ()
    inputs: tuple[Input, ...] = ()
    columns: tuple[Column, ...] = ()
    outputs: tuple[str, ...] = ()
    description: str = ""
    parameter_sets: Mapping[str, Mapping[str, StartValues]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_system(self)

    def component(self, name: str) -> Component:
        """The component called `name`."""
        for component in self.components:
            if component.name == name:
                return component
        raise InputError(f"system {self.name}: no component '{name}' (components: {', '.join(self.names)})")

    @property
    def names(self) -> tuple[str, ...]:
        """Component names in evaluation order."""
        return tuple(c.name for c in self.components)

    @property
    def signals(self) -> tuple[str, ...]:
        """The exogenous signal names, in the order they first appear in the inputs."""
        return tuple(dict.fromkeys(i.signal for i in self.inputs))

    @property
    def units(self) -> dict[str, str]:
        """Column name -> unit."""
        return {c.name: c.unit for c in self.columns}

    def column(self, name: str) -> Column:
        """The recorded column called `name`."""
        for column in self.columns:
            if column.name == name:
                return column
        raise InputError(f"system {self.name}: no recorded column '{name}'")


def check_system(system: System) -> None:
    """Raise ValueError naming the first inconsistency: duplicate or dotted names, a port of an unknown component,
    an input with two sources, a bad ratio or step, a column source that is neither time, a signal nor a port, an
    output that is not a recorded component variable, a parameter set naming an unknown component."""
    if not (isinstance(system.step, float) and math.isfinite(system.step) and system.step > 0):
        raise ValueError(f"step = {system.step!r} must be a positive finite number of seconds")
    if not system.components:
        raise ValueError("a system needs at least one component")
    names = [c.name for c in system.components]
    for component in system.components:
        if not component.name or "." in component.name:
            raise ValueError(f"component name '{component.name}' must be non-empty and contain no dot")
        if names.count(component.name) > 1:
            raise ValueError(f"component '{component.name}' is declared twice")
        if not (isinstance(component.ratio, int) and component.ratio >= 1):
            raise ValueError(f"component '{component.name}': ratio = {component.ratio!r} must be an integer >= 1")
        if not component.fmu:
            raise ValueError(f"component '{component.name}': empty fmu file name")

    def known(port: Port, what: str) -> None:
        if port.component not in names:
            raise ValueError(f"{what}: unknown component '{port.component}' (components: {', '.join(names)})")

    fed: dict[Port, str] = {}
    for link in (*system.connections, *system.inputs):
        if isinstance(link, Connection):
            known(link.source, f"connection '{link}'")
            if link.source.component == link.target.component:
                raise ValueError(f"connection '{link}' connects a component to itself")
        elif not link.signal or "." in link.signal or link.signal == TIME:
            raise ValueError(f"input '{link}': the signal name must be non-empty, not '{TIME}', and contain no dot")
        known(link.target, f"'{link}'")
        if link.target in fed:
            raise ValueError(f"input {link.target} has two sources: '{fed[link.target]}' and '{link}'")
        fed[link.target] = str(link)
    signals = {i.signal for i in system.inputs}
    columns = [c.name for c in system.columns]
    for column in system.columns:
        if not column.name or columns.count(column.name) > 1:
            raise ValueError(f"recorded column '{column.name}' is empty or declared twice")
        if "." in column.source:
            known(column.port, f"recorded column '{column.name}'")
        elif column.source != TIME and column.source not in signals:
            raise ValueError(f"recorded column '{column.name}': source '{column.source}' is neither '{TIME}', an "
                             f"exogenous signal ({', '.join(sorted(signals)) or 'none'}) nor component.variable")
    for output in system.outputs:
        if output not in columns or system.column(output).port is None:
            raise ValueError(f"output '{output}' is not a recorded component variable")
    for set_name, values in system.parameter_sets.items():
        for component in values:
            if component not in names:
                raise ValueError(f"parameter set '{set_name}': unknown component '{component}'")


# ------------------------------------------------------------------------------------------------ TOML schema


class SystemTable(Strict):
    """[system]: the system's name, the master's communication step and evaluation order."""

    name: str = Field(description="name of the system (also the SSD's system name)")
    description: str = Field("", description="what the system is")
    step: float = Field(gt=0, allow_inf_nan=False, description="s, the master's communication step h")
    order: list[str] | None = Field(None, description="evaluation order of the components at each t_k "
                                                      "(default: the order of the [[component]] tables)")
    outputs: list[str] = Field([], description="recorded columns exposed as system outputs in the SSD")


class ComponentTable(Strict):
    """[[component]]: one FMU instance."""

    name: str = Field(description="instance name (no dot)")
    fmu: str = Field(description="FMU file name in the dist folder, or a path (with a folder: './plant.fmu'), "
                                 "relative to the wiring file or absolute")
    ratio: int | None = Field(None, ge=1, description="communication period in master steps (default 1)")
    period: float | None = Field(None, gt=0, allow_inf_nan=False,
                                 description="s, communication period (an integer multiple of step); "
                                             "instead of ratio")
    start_values: str | None = Field(None, description="the scenario table holding this component's start values")
    outputs_are_states: bool = Field(False, description="the outputs read of this component are states: an output "
                                     "without a dependency list is taken to depend on no input")


class WiringTable(Strict):
    """[wiring]: connections and exogenous inputs, each written `source -> target`."""

    connections: list[str] = Field([], description="'component.output -> component.input'")
    inputs: list[str] = Field([], description="'signal -> component.input' (signal given per t_k by the caller)")


class RecordTable(Strict):
    """[[record]]: one recorded column."""

    name: str = Field(description="column name")
    source: str = Field(description="'time', an exogenous signal, or 'component.variable'")
    unit: str = Field("", description="unit of the column")


class SystemFile(Strict):
    """A system wiring file: components, connections, exogenous inputs, rates and recorded columns."""

    system: SystemTable
    component: list[ComponentTable] = Field(min_length=1, description="the FMU instances")
    wiring: WiringTable = WiringTable()
    record: list[RecordTable] = []
    parameter_sets: dict[str, dict[str, dict[str, float | int]]] = Field(
        {}, description="named start-value overrides: set -> component -> variable -> value")


def _split_arrow(text: str, what: str) -> tuple[str, str]:
    left, arrow, right = text.partition(ARROW)
    if not arrow or not left.strip() or not right.strip() or ARROW in right:
        raise ValueError(f"{what} '{text}' must be written 'source {ARROW} target'")
    return left.strip(), right.strip()


def _ratio(entry: ComponentTable, step: float) -> int:
    if entry.ratio is not None and entry.period is not None:
        raise ValueError(f"component '{entry.name}': give ratio or period, not both")
    if entry.period is None:
        return entry.ratio or 1
    ratio = entry.period / step
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ValueError(f"component '{entry.name}': period = {entry.period} is not an integer multiple of "
                         f"step = {step}")
    return int(round(ratio))


def system_from_data(data: SystemFile) -> System:
    """The System a parsed wiring file describes; ValueError naming the first inconsistency."""
    head = data.system
    entries = {c.name: c for c in data.component}
    order = head.order if head.order is not None else [c.name for c in data.component]
    if sorted(order) != sorted(entries) or len(set(order)) != len(order):
        raise ValueError(f"[system] order = {order} must list every component exactly once "
                         f"({', '.join(entries)})")
    components = tuple(Component(name=n, fmu=entries[n].fmu, ratio=_ratio(entries[n], head.step),
                                 start_values=entries[n].start_values,
                                 outputs_are_states=entries[n].outputs_are_states) for n in order)
    connections, inputs = [], []
    for text in data.wiring.connections:
        source, target = _split_arrow(text, "connection")
        connections.append(Connection(Port.parse(source), Port.parse(target)))
    for text in data.wiring.inputs:
        signal, target = _split_arrow(text, "input")
        inputs.append(Input(signal, Port.parse(target)))
    columns = tuple(Column(r.name, r.source.strip(), r.unit) for r in data.record)
    return System(name=head.name, description=head.description, step=float(head.step), components=components,
                  connections=tuple(connections), inputs=tuple(inputs), columns=columns, outputs=tuple(head.outputs),
                  parameter_sets={k: {c: dict(v) for c, v in sets.items()} for k, sets in data.parameter_sets.items()})


def load_system(path: Path) -> System:
    """Read and check a wiring file; one InputError line naming the file and what is wrong."""
    data = load_toml(Path(path), SystemFile)
    try:
        system = system_from_data(data)
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
    base = Path(path).resolve().parent
    placed = tuple(dataclasses.replace(c, fmu=str((base / Path(c.fmu).expanduser()).resolve())) if c.by_path else c
                   for c in system.components)
    return dataclasses.replace(system, components=placed)


def available_systems() -> list[str]:
    """Names of the wiring files shipped in harness/systems/."""
    return sorted(p.stem for p in SYSTEMS_DIR.glob("*.toml"))


def named_system(name_or_path: str | Path) -> System:
    """A system by name (harness/systems/<name>.toml) or by path to a wiring file."""
    return load_system(input_file(name_or_path, SYSTEMS_DIR, "system"))


# ------------------------------------------------------------------------------------------------ TOML writer


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                          ("inf" if value > 0 else "-inf"))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {value!r} as TOML")


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() and key.isascii() else _toml_value(key)


def _toml_list(key: str, items: list[str]) -> list[str]:
    if not items:
        return [f"{key} = []"]
    return [f"{key} = ["] + [f"  {_toml_value(i)}," for i in items] + ["]"]


def to_toml(system: System, header: str = "") -> str:
    """The wiring file of `system` (load_system reads it back to an equal System)."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()] + ([""] if header else [])
    lines += ["[system]", f"name = {_toml_value(system.name)}", f"description = {_toml_value(system.description)}",
              f"step = {_toml_value(system.step)}", f"order = {_toml_value(list(system.names))}",
              f"outputs = {_toml_value(list(system.outputs))}", ""]
    for component in system.components:
        lines += ["[[component]]", f"name = {_toml_value(component.name)}", f"fmu = {_toml_value(component.fmu)}",
                  f"ratio = {component.ratio}"]
        if component.start_values is not None:
            lines.append(f"start_values = {_toml_value(component.start_values)}")
        if component.outputs_are_states:
            lines.append("outputs_are_states = true")
        lines.append("")
    lines += ["[wiring]", *_toml_list("connections", [str(c) for c in system.connections]),
              *_toml_list("inputs", [str(i) for i in system.inputs]), ""]
    for column in system.columns:
        lines += ["[[record]]", f"name = {_toml_value(column.name)}", f"source = {_toml_value(column.source)}",
                  f"unit = {_toml_value(column.unit)}", ""]
    for set_name, values in system.parameter_sets.items():
        lines.append(f"[parameter_sets.{_toml_key(set_name)}]")
        lines += [f"{_toml_key(c)} = {_toml_value(dict(v))}" for c, v in values.items()]
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"
