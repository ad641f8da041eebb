"""The closed-loop system of a design file's two FMUs (issue: `python build_fmu.py --design designs/NAME.toml`).

A design of size (n, m) gives a controller FMU dist/NAME.fmu (inputs x[i], x_ref[i], dx_ref[i], r[j]; outputs u[j],
u_eq[j], u_sw[j], u_fuzzy[j], s[j], phi[j]) and a plant FMU dist/NAME_plant.fmu (inputs u[j], w[i]; outputs x[i],
dx[i]), FMI 2.0 structured names, 1-based. `design_system` wires them:

    plant.x[i] -> controller.x[i]           controller.u[j] -> plant.u[j]
    x_ref[i] -> controller.x_ref[i]         dx_ref[i] -> controller.dx_ref[i]         w[i] -> plant.w[i]

or, for a design that tracks outputs ([tracking] mode "output" or "model": the FMU makes its own x_ref from r and
does not read x_ref, dx_ref), `r[j] -> controller.r[j]` in place of the x_ref and dx_ref inputs; evaluated plant
first (x is the plant's state: no direct feedthrough), then the controller, whose u reaches the plant before it
steps. The plant communicates every `plant_period`, the controller every `controller_period` (an integer
multiple). Recorded: time, the exogenous signals, x[i] and every controller output. The plant's dx[i]
depends on u directly and u arrives after the plant's outputs are read, so it is not recorded (it would be the
derivative at the previous sample's u).

`plant_fmu_system` puts a plant FMU of the user's in place of NAME_plant.fmu: its outputs `states` take the place
of x[i], its inputs `inputs` that of u[j]; w is not connected (the user's plant has its own disturbances), the
columns are the same but for w[i].
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path

from harness.simulation.ssd import render_ssd
from harness.simulation.system import Column, Component, Connection, Input, Port, System, to_toml

__all__ = ["CONTROLLER", "PLANT", "CONTROLLER_OUTPUTS", "design_system", "plant_fmu_system", "write_system"]

CONTROLLER, PLANT = "controller", "plant"
CONTROLLER_OUTPUTS = ("u", "u_eq", "u_sw", "u_fuzzy", "s", "phi")
"""The controller FMU's outputs, each indexed j = 1..m."""


def _indexed(name: str, count: int) -> list[str]:
    return [f"{name}[{i}]" for i in range(1, count + 1)]


def design_system(name: str, n: int, m: int, plant_period: float, controller_period: float | None = None,
                  units: Mapping[str, str] | None = None, tracks_outputs: bool = False) -> System:
    """The system of design `name` with n states and m inputs (1 <= m < n). units: optional unit per element
    (x[1], u_eq[2], ...) or per base name (x, x_ref, dx_ref, w, u, u_eq, ...; an element's own comes first) for
    the recorded columns. tracks_outputs: the exogenous reference is r[j] -> controller.r[j] (tracking modes
    "output", "model") instead of x_ref[i], dx_ref[i]. ValueError for bad sizes or periods."""
    if not (isinstance(n, int) and isinstance(m, int) and 1 <= m < n):
        raise ValueError(f"design {name}: sizes n = {n}, m = {m} must satisfy 1 <= m < n")
    controller_period = plant_period if controller_period is None else controller_period
    ratio = controller_period / plant_period
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ValueError(f"design {name}: controller_period = {controller_period} is not an integer multiple of "
                         f"plant_period = {plant_period}")
    units = dict(units or {})
    states, channels = range(1, n + 1), range(1, m + 1)
    connections = [Connection(Port(PLANT, f"x[{i}]"), Port(CONTROLLER, f"x[{i}]")) for i in states]
    connections += [Connection(Port(CONTROLLER, f"u[{j}]"), Port(PLANT, f"u[{j}]")) for j in channels]
    references = [("r", CONTROLLER, channels)] if tracks_outputs else [("x_ref", CONTROLLER, states),
                                                                        ("dx_ref", CONTROLLER, states)]
    inputs = [Input(f"{signal}[{i}]", Port(component, f"{signal}[{i}]"))
              for signal, component, indices in references + [("w", PLANT, states)] for i in indices]
    columns = [Column("time", "time", "s")]
    columns += [Column(i.signal, i.signal, units.get(i.signal, units.get(i.signal.split("[")[0], "")))
                for i in inputs]
    columns += [Column(v, f"{PLANT}.{v}", units.get(v, units.get("x", ""))) for v in _indexed("x", n)]
    columns += [Column(v, f"{CONTROLLER}.{v}", units.get(v, units.get(base, "")))
                for base in CONTROLLER_OUTPUTS for v in _indexed(base, m)]
    return System(
        name=name, step=float(plant_period),
        description=(f"Closed loop of design {name} (n = {n}, m = {m}): plant x -> controller x, controller u -> "
                     f"plant u; {'r' if tracks_outputs else 'x_ref, dx_ref'} and w are exogenous"),
        components=(Component(PLANT, f"{name}_plant.fmu", 1, PLANT),
                    Component(CONTROLLER, f"{name}.fmu", int(round(ratio)), CONTROLLER)),
        connections=tuple(connections), inputs=tuple(inputs), columns=tuple(columns),
        outputs=tuple(_indexed("x", n) + _indexed("u", m)))


def plant_fmu_system(system: System, fmu: str, states: Sequence[str], inputs: Sequence[str]) -> System:
    """A design's system (design_system) with the plant FMU `fmu` (a path: loaded as it is) in place of the
    design's plant: plant.x[i] becomes plant.<states[i-1]>, plant.u[j] plant.<inputs[j-1]>; the w[i] inputs and
    their columns are dropped; the plant's outputs are declared states (Component.outputs_are_states: an output
    without a dependency list is taken not to depend on u)."""
    rename = {f"x[{i}]": name for i, name in enumerate(states, start=1)}
    rename.update({f"u[{j}]": name for j, name in enumerate(inputs, start=1)})

    def port(p: Port) -> Port:
        return Port(p.component, rename.get(p.variable, p.variable)) if p.component == PLANT else p

    def source(text: str) -> str:
        return str(port(Port.parse(text))) if "." in text else text

    kept = tuple(i for i in system.inputs if i.target.component != PLANT)
    signals = {i.signal for i in kept}
    columns = tuple(dataclasses.replace(c, source=source(c.source)) for c in system.columns
                    if "." in c.source or c.source == "time" or c.source in signals)
    components = tuple(dataclasses.replace(c, fmu=str(fmu), outputs_are_states=True) if c.name == PLANT else c
                       for c in system.components)
    return dataclasses.replace(
        system, description=f"{system.description}; the plant is {Path(fmu).name}", components=components,
        connections=tuple(Connection(port(c.source), port(c.target)) for c in system.connections), inputs=kept,
        columns=columns, outputs=tuple(o for o in system.outputs if o in {c.name for c in columns}))


def write_system(system: System, toml_path: Path | None = None, ssd_path: Path | None = None,
                 descriptions: Mapping[str, object] | None = None, stop_time: float = 1.0) -> list[Path]:
    """Write the system's wiring file and/or SSD (descriptions: component -> fmpy ModelDescription, for connector
    types and units, when the FMUs exist); return the paths written. Each file is written whole or not at all."""
    written = []
    if toml_path is not None:
        _write(Path(toml_path), to_toml(system, header=f"Wiring of the system {system.name}, generated by "
                                                       "harness/simulation/design_system.py").encode())
        written.append(Path(toml_path))
    if ssd_path is not None:
        _write(Path(ssd_path), render_ssd(system, descriptions, stop_time=stop_time,
                                          resource=lambda c: c.fmu, generation_tool="harness/simulation/design_system.py"))
        written.append(Path(ssd_path))
    return written


def _write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)
