"""The plan of the native batch runner (native/batch_runner.c), compiled from a System (harness.simulation.system).

The plan is what harness.simulation.master.Master does at each communication point, as a flat list of actions
(set these value references from these slots, get these into these slots, step this FMU, record), each run at
the points where k % period == 0 or where its precomputed mask is true. It is built here, from the system and the
FMUs' model descriptions, exactly as Master._plans builds its per-component arguments, so that the C loop makes
the same FMI calls with the same values in the same order:

  for each component in the system's order, when due (k % ratio == 0):
    SET its early inputs (exogenous signals, outputs of earlier components); exogenous-only: when one changed
    GET its read outputs (recorded variables in column order, then connection sources)
    STEP it (by ratio * step, k < N) if it has no late inputs
  for each component with late inputs: SET them when a source was due since the component's previous due point
  RECORD every column
  STEP each due component with late inputs

Slots: 0 = time, 1.. = the system's exogenous signals in order, then each component's read outputs.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from harness.errors import InputError
from harness.simulation.master import _read_outputs, component_ratios
from harness.simulation.system import TIME, System

SET, GET, STEP, RECORD = 1, 2, 3, 4
#: Fields of one action row: kind, fmu index, period, count, offset into vr/slot tables, mask index (-1: none).
ACTION_FIELDS = 6
#: Record columns the runner's metrics read, in the order native/batch_runner.c expects them.
METRIC_COLUMNS = ("time", "x", "x_ref", "u", "s")


@dataclass
class Plan:
    """The flat tables of one plan (numpy arrays ready for ctypes) and what they mean."""

    components: tuple[str, ...]
    slot_names: list[str]
    n_signals: int
    actions: np.ndarray            # int32 [n_actions, ACTION_FIELDS]
    action_vr: np.ndarray          # uint32, indexed by the offset field
    action_slot: np.ndarray        # int32, same indexing
    action_step: np.ndarray        # float64 per action (STEP only)
    action_label: list[str]
    masks: np.ndarray              # uint8 [n_masks, n_points]
    record_slot: np.ndarray        # int32 per recorded column
    columns: tuple[str, ...]
    metric_columns: np.ndarray | None  # int32 record-column indices of METRIC_COLUMNS, None if one is missing
    signals: np.ndarray            # float64 [n_signals, n_points], row 0 = time
    labels: list[str] = field(default_factory=list)


class _Builder:
    def __init__(self) -> None:
        self.rows: list[list[int]] = []
        self.vr: list[int] = []
        self.slot: list[int] = []
        self.step: list[float] = []
        self.label: list[str] = []
        self.masks: list[np.ndarray] = []

    def add(self, kind: int, fmu: int, period: int, vrs: list[int], slots: list[int], label: str,
            step: float = 0.0, mask: np.ndarray | None = None) -> None:
        mask_index = -1
        if mask is not None:
            mask_index = len(self.masks)
            self.masks.append(mask.astype(np.uint8))
        self.rows.append([kind, fmu, period, len(vrs), len(self.vr), mask_index])
        self.vr += vrs
        self.slot += slots
        self.step.append(step)
        self.label.append(label)


def build_plan(system: System, vrs: Mapping[str, Mapping[str, int]], times: np.ndarray,
               signals: Mapping[str, np.ndarray], step: float, periods: Mapping[str, float] | None = None) -> Plan:
    """The plan of `system` over `times` with the exogenous `signals`; vrs[component][variable] is the value
    reference of each variable (from the component's model description). InputError for a missing signal."""
    times = np.asarray(times, dtype=np.float64)
    missing = [s for s in system.signals if s not in signals]
    if missing:
        raise InputError(f"system {system.name}: exogenous signals missing: {', '.join(missing)}")
    n = len(times)
    ratios = component_ratios(system, step, periods)
    names = system.names
    position = {name: i for i, name in enumerate(names)}
    slot_names = [TIME, *system.signals]
    signal_slot = {name: i for i, name in enumerate(slot_names)}
    n_signals = len(slot_names)
    out_slot: dict[str, dict[str, int]] = {}
    for name in names:
        out_slot[name] = {}
        for variable in _read_outputs(system, name):
            out_slot[name][variable] = len(slot_names)
            slot_names.append(f"{name}.{variable}")
    due = {name: np.arange(n) % ratios[name] == 0 for name in names}
    values = {s: np.asarray(signals[s], dtype=np.float64) for s in system.signals}
    b = _Builder()
    late_of: dict[str, list] = {}
    for index, component in enumerate(system.components):
        name, ratio = component.name, ratios[component.name]
        exo = [i for i in system.inputs if i.target.component == name]
        incoming = [c for c in system.connections if c.target.component == name]
        early = [c for c in incoming if position[c.source.component] < index]
        late_of[name] = [c for c in incoming if position[c.source.component] > index]
        early_names = [i.target.variable for i in exo] + [c.target.variable for c in early]
        early_slots = ([signal_slot[i.signal] for i in exo]
                       + [out_slot[c.source.component][c.source.variable] for c in early])
        if early_names:
            mask = None
            if exo and not early:  # exogenous only: set when a value changed since the last due point
                at_due = np.column_stack([values[i.signal] for i in exo])[due[name]]
                changed = np.ones(len(at_due), dtype=bool)
                changed[1:] = np.any(at_due[1:] != at_due[:-1], axis=1)
                mask = np.zeros(n, dtype=bool)
                mask[due[name]] = changed
            b.add(SET, index, ratio, [vrs[name][v] for v in early_names], early_slots,
                  f"fmi2SetReal({', '.join(early_names)})", mask=mask)
        reads = _read_outputs(system, name)
        if reads:
            b.add(GET, index, ratio, [vrs[name][v] for v in reads], [out_slot[name][v] for v in reads],
                  "fmi2GetReal")
        if not late_of[name]:
            b.add(STEP, index, ratio, [], [], "fmi2DoStep", step=step * ratio)
    for index, component in enumerate(system.components):
        late = late_of[component.name]
        if not late:
            continue
        sources = np.zeros(n, dtype=bool)
        for c in late:
            sources |= due[c.source.component]
        count = np.concatenate([[0], np.cumsum(sources)])
        points = np.flatnonzero(due[component.name])
        previous = np.concatenate([[-1], points[:-1]])
        mask = np.zeros(n, dtype=bool)
        mask[points] = count[points + 1] - count[previous + 1] > 0
        late_names = [c.target.variable for c in late]
        b.add(SET, index, 1, [vrs[component.name][v] for v in late_names],
              [out_slot[c.source.component][c.source.variable] for c in late],
              f"fmi2SetReal({', '.join(late_names)})", mask=mask)
    b.add(RECORD, -1, 1, [], [], "record")
    for index, component in enumerate(system.components):
        if late_of[component.name]:
            ratio = ratios[component.name]
            b.add(STEP, index, ratio, [], [], "fmi2DoStep", step=step * ratio)
    record = []
    for column in system.columns:
        if column.source == TIME:
            record.append(0)
        elif column.port is None:
            record.append(signal_slot[column.source])
        else:
            record.append(out_slot[column.port.component][column.port.variable])
    columns = tuple(c.name for c in system.columns)
    metric = None
    if all(c in columns for c in METRIC_COLUMNS):
        metric = np.array([columns.index(c) for c in METRIC_COLUMNS], dtype=np.int32)
    table = np.vstack([times] + [values[s] for s in system.signals])
    return Plan(components=names, slot_names=slot_names, n_signals=n_signals,
                actions=np.array(b.rows, dtype=np.int32).reshape(-1, ACTION_FIELDS),
                action_vr=np.array(b.vr or [0], dtype=np.uint32), action_slot=np.array(b.slot or [0], dtype=np.int32),
                action_step=np.array(b.step, dtype=np.float64), action_label=b.label,
                masks=(np.vstack(b.masks) if b.masks else np.zeros((1, n), dtype=np.uint8)),
                record_slot=np.array(record, dtype=np.int32), columns=columns, metric_columns=metric,
                signals=np.ascontiguousarray(table))
