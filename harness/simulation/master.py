"""The sampled-data co-simulation master: runs any System (harness.simulation.system) on FMI 2.0 or 3.0 CS FMUs.

Time grid t_k = k h (h = the system's step, k = 0..N). A component with ratio r is *due* at t_k when k % r == 0;
it communicates only then (its outputs are held in between) and steps by r h. At each t_k, with the components in
the system's order:

  1. for each due component: set its *early* inputs (exogenous signals at t_k, and outputs of components earlier
     in the order, at their latest values) in one fmi2SetReal -- when they are all exogenous, only if one of them
     changed since its last due point -- then read its outputs (one fmi2GetReal); a component without late inputs
     is stepped right away (for k < N);
  2. for each due component with *late* inputs (fed by components later in the order, e.g. the plant's u from the
     controller), set them if one of their sources was due since the component's previous due point;
  3. record every column at t_k (held outputs for components not due);
  4. step the due components that have late inputs (for k < N).

Before initialization each component gets its start values, then every exogenous input its value at t_0.
The master names no variable of any FMU: everything comes from the System. The FMI calls go through raw
entry points (Fmu.fast) with ctypes arrays built once per run, so a step costs little more than the FMUs.

A component is addressed through a small interface (harness.simulation.fmu.Fmu implements it): vr(name), fast(function),
handle, error(what), initialize(start_values), reset(); optional: variables and model_description, used to
check causalities, units and the evaluation order against direct feedthrough.
"""
from __future__ import annotations

import ctypes
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from harness.errors import InputError
from harness.simulation.fmi3_elements import scalar_outputs
from harness.simulation.fmu import FIRST_FAILING_STATUS, Fmu
from harness.simulation.system import TIME, Component, Connection, Port, System

__all__ = ["Master", "Recording", "FmuLike", "component_ratios", "check_bindings", "feedthrough_order",
           "recorded_units"]


class FmuLike(Protocol):
    """What the master needs of one instantiated FMU."""

    handle: Any

    def vr(self, name: str) -> int: ...
    def fast(self, function: str) -> Any: ...
    def error(self, what: str) -> Exception: ...
    def initialize(self, start_values: Mapping[str, float | int], start_time: float = 0.0) -> None: ...
    def reset(self) -> None: ...


@dataclass
class Recording:
    """The recorded columns of one run (all of equal length `rows`), their units, and how the run ended."""

    columns: dict[str, np.ndarray]
    units: dict[str, str]
    rows: int
    error: str | None = None

    @property
    def complete(self) -> bool:
        """True if every communication point was recorded and every step succeeded."""
        return self.error is None


def component_ratios(system: System, step: float, periods: Mapping[str, float] | None = None) -> dict[str, int]:
    """Each component's ratio: its period in the system's file, or periods[name] / step (must be an integer
    multiple of step; InputError otherwise)."""
    ratios = {c.name: c.ratio for c in system.components}
    for name, period in (periods or {}).items():
        system.component(name)
        ratio = period / step
        if not (np.isfinite(ratio) and round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-9 * ratio):
            raise InputError(f"system {system.name}: period of {name} = {period} s is not an integer multiple "
                             f"of the step {step} s")
        ratios[name] = int(round(ratio))
    return ratios


def _variables(fmu: object) -> dict | None:
    return getattr(fmu, "variables", None)


def check_bindings(system: System, fmus: Mapping[str, object]) -> None:
    """InputError unless every port names a variable of the right causality (connection sources and recorded
    variables may be any readable variable; targets must be inputs), every recorded unit equals the FMU's declared
    unit (an empty unit takes the FMU's), and no component reads a late input (from a later component) that its read outputs depend on directly
    (the order would then record outputs computed from stale inputs). Checks needing a model description are
    skipped for components without one."""
    missing = [c.name for c in system.components if c.name not in fmus]
    if missing:
        raise InputError(f"system {system.name}: no FMU for {', '.join(missing)}")
    sources = [c.source for c in system.connections] + [c.port for c in system.columns if c.port]
    targets = [c.target for c in system.connections] + [i.target for i in system.inputs]
    for port in sources + targets:
        fmus[port.component].vr(port.variable)
        variables = _variables(fmus[port.component])
        if variables is not None and variables[port.variable].type not in ("Real", "Float64"):  # FMI 2.0, 3.0
            raise InputError(f"system {system.name}: {port} is {variables[port.variable].type}; the master "
                             "connects, feeds and records Real variables only")
    for port in targets:
        variables = _variables(fmus[port.component])
        if variables is not None and variables[port.variable].causality != "input":
            raise InputError(f"system {system.name}: {port} is not an input "
                             f"(causality {variables[port.variable].causality})")
    for column in system.columns:
        variables = _variables(fmus[column.port.component]) if column.port else None
        if variables is None:
            continue
        declared = getattr(variables[column.port.variable], "unit", None) or ""
        if declared and column.unit and declared != column.unit:
            raise InputError(f"system {system.name}: column '{column.name}' has unit '{column.unit}' but "
                             f"{column.port} is declared in '{declared}'")
    position = {name: i for i, name in enumerate(system.names)}
    for link in system.connections:
        if position[link.source.component] < position[link.target.component]:
            continue
        description = getattr(fmus[link.target.component], "model_description", None)
        if description is None:
            continue
        output = _feeds_through(system, link, description)
        if output is not None:
            raise InputError(f"system {system.name}: order {', '.join(system.names)} sets {link.target} after "
                             f"reading {link.target.component}.{output}, which depends on it directly: put "
                             f"{link.source.component} before {link.target.component}")


def recorded_units(system: System, fmus: Mapping[str, object]) -> dict[str, str]:
    """Column name -> unit: the wiring's, or where it gives none, the unit the FMU declares for the variable."""
    units = {}
    for column in system.columns:
        variables = _variables(fmus[column.port.component]) if column.port else None
        declared = (getattr(variables[column.port.variable], "unit", None) or "") if variables is not None else ""
        units[column.name] = column.unit or declared
    return units


def _feeds_through(system: System, link: Connection, description: object) -> str | None:
    """The first output of link's target component that the master reads and that depends directly on link's
    input (ModelStructure in FMI 2.0 names, harness.simulation.fmi3_elements.scalar_outputs; no dependencies attribute means
    all inputs, or none for a component whose outputs_are_states), or None."""
    read = set(_read_outputs(system, link.target.component))
    states = system.component(link.target.component).outputs_are_states
    for name, deps in scalar_outputs(description):
        if name in read and (deps is None and not states or deps is not None and link.target.variable in deps):
            return name
    return None


def feedthrough_order(system: System, descriptions: Mapping[str, object]) -> System:
    """The system with its components reordered so that every connection into a direct-feedthrough input comes
    from an earlier component (ModelStructure of the fmpy model descriptions; a component without one is taken to
    feed every input through); otherwise the given order is kept. InputError for an algebraic loop."""
    names = list(system.names)
    before: dict[str, set[str]] = {n: set() for n in names}
    for link in system.connections:
        description = descriptions.get(link.target.component)
        if description is None or _feeds_through(system, link, description) is not None:
            before[link.target.component].add(link.source.component)
    order: list[str] = []
    while len(order) < len(names):
        ready = [n for n in names if n not in order and before[n] <= set(order)]
        if not ready:
            rest = [n for n in names if n not in order]
            raise InputError(f"system {system.name}: algebraic loop through {', '.join(rest)} (every order sets an "
                             "input after reading an output that depends on it directly)")
        order.append(ready[0])
    return dataclasses.replace(system, components=tuple(system.component(n) for n in order))


def _read_outputs(system: System, name: str) -> list[str]:
    """The variables of component `name` the master reads: recorded ones in column order, then connection sources."""
    names = [c.port.variable for c in system.columns if c.port and c.port.component == name]
    names += [c.source.variable for c in system.connections if c.source.component == name]
    return list(dict.fromkeys(names))


def _runs(pairs: list[tuple[int, int]]) -> list[tuple[int, int, int, int]]:
    """(destination index, source index) pairs -> maximal runs (dst_lo, dst_hi, src_lo, src_hi) of consecutive
    indices, so that each run is one slice copy."""
    runs: list[list[int]] = []
    for dst, src in pairs:
        if runs and runs[-1][1] == dst and runs[-1][3] == src:
            runs[-1][1] += 1
            runs[-1][3] += 1
        else:
            runs.append([dst, dst + 1, src, src + 1])
    return [tuple(r) for r in runs]  # type: ignore[misc]


def _array(ctype: type, values: list) -> ctypes.Array:
    return (ctype * len(values))(*values)


@dataclass(eq=False)
class _Inputs:
    """One group of a component's inputs set by one fmi2SetReal: the variables, their ctypes arguments, the slice
    copies that fill the buffer from source components' output buffers, and at which points it is set."""

    names: list[str]
    vr: ctypes.Array
    n: ctypes.c_size_t
    buf: ctypes.Array
    copies: list  # (dst_lo, dst_hi, source out_buf, src_lo, src_hi)
    mask: list | None  # mask[k]: set at point k; None: at every due point


@dataclass(eq=False)
class _Plan:
    """One component's prebuilt FMI arguments for one run."""

    component: Component
    fmu: Any
    ratio: int
    handle: Any
    set_real: Any
    get_real: Any
    do_step: Any
    step: ctypes.c_double
    out_names: list[str]
    out_vr: ctypes.Array
    out_n: ctypes.c_size_t
    out_buf: ctypes.Array
    early: _Inputs | None = None  # exogenous inputs (first n_exo) and inputs from earlier components
    late: _Inputs | None = None  # inputs from later components
    n_exo: int = 0
    exo_rows: list | None = None
    record: list = field(default_factory=list)


def _changed_mask(rows: np.ndarray, due: np.ndarray) -> list:
    """mask[k]: k is a due point at which a row differs from the previous due point's (or the first one)."""
    at_due = rows[due]
    changed = np.ones(len(at_due), dtype=bool)
    changed[1:] = np.any(at_due[1:] != at_due[:-1], axis=1)
    mask = np.zeros(len(due), dtype=bool)
    mask[due] = changed
    return mask.tolist()


def _since_mask(sources: np.ndarray, due: np.ndarray) -> list:
    """mask[k]: k is a due point and a source was due in (previous due point, k]."""
    count = np.concatenate([[0], np.cumsum(sources)])  # count[i] = sources due before point i
    points = np.flatnonzero(due)
    previous = np.concatenate([[-1], points[:-1]])
    mask = np.zeros(len(due), dtype=bool)
    mask[points] = count[points + 1] - count[previous + 1] > 0
    return mask.tolist()


def _inputs(fmu: Any, names: list[str], first_copied: int, links: dict[str, Port], plans: dict[str, _Plan],
            mask: list | None) -> _Inputs:
    """The _Inputs of `names`; names[first_copied:] are copied from the output buffers of `links[name]`."""
    grouped: dict[str, list[tuple[int, int]]] = {}
    for i, name in enumerate(names[first_copied:], start=first_copied):
        source = links[name]
        grouped.setdefault(source.component, []).append((i, plans[source.component].out_names.index(source.variable)))
    copies = [(d0, d1, plans[c].out_buf, s0, s1) for c, pairs in grouped.items() for d0, d1, s0, s1 in _runs(pairs)]
    return _Inputs(names=names, vr=_array(ctypes.c_uint, [fmu.vr(v) for v in names]), n=ctypes.c_size_t(len(names)),
                   buf=(ctypes.c_double * len(names))(), copies=copies, mask=mask)


class Master:
    """Runs one System on a set of instantiated FMUs (one per component), reset between runs."""

    def __init__(self, system: System, fmus: Mapping[str, FmuLike]) -> None:
        check_bindings(system, fmus)
        self.system = system
        self.fmus = dict(fmus)
        self.units = recorded_units(system, fmus)
        self._used = False

    @classmethod
    def load(cls, system: System, dist: Path) -> "Master":
        """Instantiate every component's FMU from dist/<fmu> (the FMI version's twin, harness.simulation.fmu), or
        from its path if the system names it by path (as it is); freed again if one fails."""
        fmus: dict[str, Fmu] = {}
        try:
            for component in system.components:
                path = Path(component.fmu).expanduser() if component.by_path else Path(dist) / component.fmu
                fmus[component.name] = Fmu(path, component.name, versioned=not component.by_path)
            return cls(system, fmus)
        except BaseException:
            for fmu in fmus.values():
                fmu.close()
            raise

    def close(self) -> None:
        """Free every instance that has a close()."""
        for fmu in self.fmus.values():
            close = getattr(fmu, "close", None)
            if close is not None:
                close()

    def __enter__(self) -> "Master":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -------------------------------------------------------------------------------------------- one run

    def run(self, times: np.ndarray, signals: Mapping[str, np.ndarray],
            start_values: Mapping[str, Mapping[str, float | int]] | None = None, step: float | None = None,
            periods: Mapping[str, float] | None = None) -> Recording:
        """Run the system over the communication points `times` (t_k = times[k], steps of `step`, default the
        system's) with the exogenous `signals` (name -> array over times) and per-component start values.
        `periods` overrides components' communication periods (s). Bad arguments raise InputError; an FMI failure
        mid-run returns the rows recorded so far with the error."""
        system = self.system
        step = float(system.step if step is None else step)
        times = np.asarray(times, dtype=np.float64)
        if times.ndim != 1 or len(times) < 1:
            raise InputError(f"system {system.name}: times must be a non-empty 1-D array")
        missing = [s for s in system.signals if s not in signals]
        unknown = [s for s in signals if s not in system.signals]
        if missing or unknown:
            raise InputError(f"system {system.name}: exogenous signals {', '.join(system.signals) or '(none)'} "
                             f"expected; missing: {', '.join(missing) or '-'}; unknown: {', '.join(unknown) or '-'}")
        values = {name: np.asarray(signals[name], dtype=np.float64) for name in system.signals}
        for name, array in values.items():
            if array.shape != times.shape:
                raise InputError(f"system {system.name}: signal {name} has shape {array.shape}, times {times.shape}")
        start_values = dict(start_values or {})
        for name in start_values:
            system.component(name)
        ratios = component_ratios(system, step, periods)
        if self._used:
            for fmu in self.fmus.values():
                fmu.reset()
        self._used = True
        for component in system.components:
            exogenous = {i.target.variable: float(values[i.signal][0]) for i in system.inputs
                         if i.target.component == component.name}
            self.fmus[component.name].initialize({**start_values.get(component.name, {}), **exogenous})
        plans = self._plans(ratios, step, values, len(times))
        rows, error = self._loop(plans, times)
        return self._recording(plans, times, values, rows, error)

    def _plans(self, ratios: dict[str, int], step: float, values: dict[str, np.ndarray], n: int) -> list[_Plan]:
        """Every component's ctypes arguments, copy runs and set masks for one run."""
        system = self.system
        due = {name: np.arange(n) % ratios[name] == 0 for name in system.names}
        plans: dict[str, _Plan] = {}
        for component in system.components:  # output buffers first: input copies read them
            fmu, ratio = self.fmus[component.name], ratios[component.name]
            out_names = _read_outputs(system, component.name)
            plans[component.name] = _Plan(
                component=component, fmu=fmu, ratio=ratio, handle=fmu.handle, set_real=fmu.fast("fmi2SetReal"),
                get_real=fmu.fast("fmi2GetReal"), do_step=fmu.fast("fmi2DoStep"), step=ctypes.c_double(step * ratio),
                out_names=out_names, out_vr=_array(ctypes.c_uint, [fmu.vr(v) for v in out_names]),
                out_n=ctypes.c_size_t(len(out_names)), out_buf=(ctypes.c_double * len(out_names))())
        position = {name: i for i, name in enumerate(system.names)}
        for index, component in enumerate(system.components):
            plan, mine = plans[component.name], due[component.name]
            exo = [i for i in system.inputs if i.target.component == component.name]
            incoming = [c for c in system.connections if c.target.component == component.name]
            links = {c.target.variable: c.source for c in incoming}
            early = [c.target.variable for c in incoming if position[c.source.component] < index]
            late = [c for c in incoming if position[c.source.component] > index]
            plan.n_exo = len(exo)
            mask = None
            if exo:
                exo_array = np.column_stack([values[i.signal] for i in exo])
                plan.exo_rows = exo_array.tolist()
                if not early:  # exogenous only: set when a value changed since the last due point
                    mask = _changed_mask(exo_array, mine)
            if exo or early:
                plan.early = _inputs(plan.fmu, [i.target.variable for i in exo] + early, len(exo), links, plans, mask)
            if late:  # set when a source was due since this component's previous due point (or now)
                sources = np.logical_or.reduce([due[c.source.component] for c in late])
                plan.late = _inputs(plan.fmu, [c.target.variable for c in late], 0, links, plans,
                                    _since_mask(sources, mine))
        return list(plans.values())

    @staticmethod
    def _loop(plans: list[_Plan], times: np.ndarray) -> tuple[int, str | None]:
        """The master loop; returns the number of recorded rows and an error message (None if it completed).
        Each plan is unpacked into a tuple of locals once, so a communication point costs no attribute lookups."""
        last, fail, no_rewind = len(times) - 1, FIRST_FAILING_STATUS, ctypes.c_int(1)
        none = _Inputs([], None, None, None, [], None)
        first = [(p.ratio, p.handle, p.set_real, p.get_real, p.do_step, p.step, p.early is not None,
                  *_unpacked(p.early or none), p.n_exo, p.exo_rows, bool(p.out_names), p.out_vr, p.out_n,
                  p.out_buf, p.late is None, p) for p in plans]
        second = [(p.late.mask, p.handle, p.set_real, p.late.vr, p.late.n, p.late.buf, p.late.copies, p)
                  for p in plans if p.late is not None]
        deferred = [(p.ratio, p.handle, p.do_step, p.step, p) for p in plans if p.late is not None]
        recorders = [(p.record.append, p.out_buf) for p in plans if p.out_names]  # bytes(buf): the doubles as-is
        for plan in plans:
            plan.record.clear()
        for k, t in enumerate(times.tolist()):
            now = ctypes.c_double(t)
            stepping = k < last
            for (ratio, handle, set_real, get_real, do_step, step, has_early, early_vr, early_n, early_buf,
                 early_copies, early_mask, n_exo, exo_rows, reads, out_vr, out_n, out_buf, immediate, p) in first:
                if ratio != 1 and k % ratio:
                    continue
                if has_early and (early_mask is None or early_mask[k]):
                    if n_exo:
                        early_buf[0:n_exo] = exo_rows[k]
                    for d0, d1, src, s0, s1 in early_copies:
                        early_buf[d0:d1] = src[s0:s1]
                    if set_real(handle, early_vr, early_n, early_buf) >= fail:
                        return k, _failed(p, f"fmi2SetReal({', '.join(p.early.names)})", t)
                if reads and get_real(handle, out_vr, out_n, out_buf) >= fail:
                    return k, _failed(p, "fmi2GetReal", t)
                if immediate and stepping and do_step(handle, now, step, no_rewind) >= fail:
                    return k, _failed(p, "fmi2DoStep", t)
            for late_mask, handle, set_real, late_vr, late_n, late_buf, late_copies, p in second:
                if late_mask[k]:
                    for d0, d1, src, s0, s1 in late_copies:
                        late_buf[d0:d1] = src[s0:s1]
                    if set_real(handle, late_vr, late_n, late_buf) >= fail:
                        return k, _failed(p, f"fmi2SetReal({', '.join(p.late.names)})", t)
            for append, buf in recorders:
                append(bytes(buf))
            if stepping:
                for ratio, handle, do_step, step, p in deferred:
                    if (ratio == 1 or k % ratio == 0) and do_step(handle, now, step, no_rewind) >= fail:
                        return k + 1, _failed(p, "fmi2DoStep", t)
        return len(times), None

    def _recording(self, plans: list[_Plan], times: np.ndarray, values: dict[str, np.ndarray], rows: int,
                   error: str | None) -> Recording:
        by_name = {p.component.name: p for p in plans}
        tables = {}
        for plan in plans:
            if plan.out_names:  # the loop records exactly `rows` rows, each the raw bytes of the output buffer
                raw = bytearray().join(plan.record[:rows])
                tables[plan.component.name] = np.frombuffer(raw, np.float64).reshape(rows, len(plan.out_names))
        columns: dict[str, np.ndarray] = {}
        for column in self.system.columns:
            if column.source == TIME:
                columns[column.name] = times[:rows].copy()
            elif column.port is None:
                columns[column.name] = values[column.source][:rows].copy()
            else:
                plan = by_name[column.port.component]
                columns[column.name] = tables[plan.component.name][:, plan.out_names.index(column.port.variable)]
        return Recording(columns=columns, units=dict(self.units), rows=rows, error=error)


def _unpacked(inputs: _Inputs) -> tuple:
    """(vr, n, buf, copies, mask) of an input group, in the order the loop unpacks them."""
    return inputs.vr, inputs.n, inputs.buf, inputs.copies, inputs.mask


def _failed(plan: _Plan, call: str, t: float) -> str:
    return str(plan.fmu.error(f"{call} failed at t = {t}"))
