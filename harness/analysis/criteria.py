"""Acceptance criteria of a scenario (its `[accept]` table): the schema and their evaluation on one run.

A criterion reads the scenario's output y (the piston position x of a paper scenario; the output of interest of a
design scenario) with its reference y_ref, the scenario's inputs u_j (by name) and the sliding variables s_j, as a
`Signals` record. Each limit is checked as value <= limit; a run that did not reach the scenario's end fails
every criterion (value inf). Segments are the maximal runs over which y_ref is constant (harness.analysis.metrics
.segments). What each criterion computes:

* settling_time_max [s]: harness.analysis.metrics.settling_time of y (2 % band of each segment's step);
* overshoot_max [%]: harness.analysis.metrics.overshoot of y;
* steady_state_error_max [output unit]: harness.analysis.metrics.steady_state_error of y (mean |y - y_ref| over
  the last 10 % of each segment, the worst segment);
* tracking_error_max [output unit]: max |y(t_k) - y_ref(t_k)| over the samples with t_k >= tracking_error_after;
* u_abs_max [input unit], per input: max_k |u_j(t_k)|;
* u_total_variation_max [input unit / s], per input: the total-variation rate
  TV_j = sum_{k=0}^{N-1} |u_j(t_{k+1}) - u_j(t_k)| / (t_N - t_0) over the whole record
  (harness.analysis.metrics.u_total_variation);
* reaching_time_max [s]: the largest over the sliding variables s_j of harness.analysis.metrics.reaching_time
  (the first sample of each segment with |s_j| <= 2 % of |s_j| at the segment's start).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import Field

from harness.analysis import metrics
from harness.inputs.schema import Strict

PositiveFinite = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class AcceptTable(Strict):
    """[accept]: the specification the scenario's loop must meet on the nominal plant and on every plant of its
    [sweep] (vertices and draws); `fsmc-harness accept --scenario FILE` checks it. Every key is optional; every limit
    is a positive finite number; a value <= its limit meets it."""

    output: str | None = Field(None, min_length=1, description="the output the criteria read; must be the "
                               "scenario's output (default: it; paper scenarios: x)")
    settling_time_max: PositiveFinite | None = Field(None, description="s, of the output, 2 % band of each step")
    overshoot_max: PositiveFinite | None = Field(None, description="%, of each step of the output")
    steady_state_error_max: PositiveFinite | None = Field(None, description="output unit: mean |e| over the last "
                                                          "10 % of each constant-reference segment")
    tracking_error_max: PositiveFinite | None = Field(None, description="output unit: peak |e| from "
                                                      "tracking_error_after on")
    tracking_error_after: float = Field(0.0, ge=0, allow_inf_nan=False, description="s, the time from which "
                                        "tracking_error_max applies (default 0)")
    u_abs_max: dict[str, PositiveFinite] | None = Field(None, description="input unit, per input by name "
                                                        "(paper scenarios: u), e.g. {u = 10.0}")
    u_total_variation_max: dict[str, PositiveFinite] | None = Field(None, description="input unit per s, per input "
                                                                    "by name: sum |u(t_k+1) - u(t_k)| / duration")
    reaching_time_max: PositiveFinite | None = Field(None, description="s: the worst s_j's first entry into 2 % "
                                                     "of its start value, per segment")


#: The output criteria: (key, the metric's name in the verdicts, the unit: "output", "%" or "s").
OUTPUT_CRITERIA = (("settling_time_max", "settling_time", "s"), ("overshoot_max", "overshoot", "%"),
                   ("steady_state_error_max", "steady_state_error", "output"),
                   ("tracking_error_max", "tracking_error", "output"), ("reaching_time_max", "reaching_time", "s"))
INPUT_CRITERIA = (("u_abs_max", "u_abs", "input"), ("u_total_variation_max", "u_total_variation", "input/s"))


@dataclass(frozen=True)
class Signals:
    """What the criteria read from one run: time, the output and its reference, the inputs by name, the sliding
    variables (one column per channel), and the units."""

    t: np.ndarray
    y: np.ndarray
    y_ref: np.ndarray
    u: Mapping[str, np.ndarray]
    s: np.ndarray
    output: str
    output_unit: str
    input_units: Mapping[str, str]
    complete: bool = True


@dataclass(frozen=True)
class Criterion:
    """One checked criterion: its name (e.g. 'settling_time' or 'u_abs[u]'), the limit and its unit."""

    name: str
    key: str
    limit: float
    unit: str
    signal: str = ""   # the input's name for an input criterion


def criteria_of(table: AcceptTable, output: str, output_unit: str, inputs: Mapping[str, str],
                where: str) -> list[Criterion]:
    """The criteria the table sets, checked against the scenario's output and inputs (name -> unit); ValueError
    (one line, starting with `where`) for an output or input the scenario does not have."""
    if table.output is not None and table.output != output:
        raise ValueError(f"{where} key 'output' = {table.output!r}: the scenario's output is '{output}'")
    out = []
    for key, name, unit in OUTPUT_CRITERIA:
        limit = getattr(table, key)
        if limit is not None:
            out.append(Criterion(name, key, float(limit),
                                 output_unit if unit == "output" else unit))
    for key, name, unit in INPUT_CRITERIA:
        for signal, limit in (getattr(table, key) or {}).items():
            if signal not in inputs:
                raise ValueError(f"{where} key '{key}': '{signal}' is not an input of the scenario (its inputs: "
                                 f"{', '.join(inputs)})")
            base = inputs[signal] or "-"
            out.append(Criterion(f"{name}[{signal}]", key, float(limit), base if unit == "input" else f"{base}/s",
                                 signal))
    return out


def criterion_value(criterion: Criterion, sig: Signals, tracking_after: float = 0.0) -> float:
    """The number the criterion compares with its limit, on one run (inf if the run is incomplete)."""
    if not sig.complete or len(sig.t) < 2:
        return math.inf
    name = criterion.name
    if name == "settling_time":
        return metrics.settling_time(sig.t, sig.y, sig.y_ref)
    if name == "overshoot":
        return metrics.overshoot(sig.t, sig.y, sig.y_ref)
    if name == "steady_state_error":
        return metrics.steady_state_error(sig.t, sig.y, sig.y_ref)
    if name == "tracking_error":
        after = sig.t >= tracking_after - 1e-12
        return float(np.max(np.abs(sig.y[after] - sig.y_ref[after]))) if np.any(after) else 0.0
    if name == "reaching_time":
        s = sig.s.reshape(len(sig.t), -1)
        return max(metrics.reaching_time(sig.t, s[:, j], sig.y_ref) for j in range(s.shape[1]))
    u = sig.u[criterion.signal]
    if criterion.key == "u_abs_max":
        return metrics.max_abs_u(u)
    return metrics.u_total_variation(sig.t, u)


def evaluate(criteria: list[Criterion], sig: Signals, tracking_after: float = 0.0) -> list[tuple[Criterion, float]]:
    """Each criterion's value on one run."""
    return [(c, criterion_value(c, sig, tracking_after)) for c in criteria]


def met(value: float, limit: float) -> bool:
    """A criterion is met when its value is a number <= its limit (NaN and inf fail)."""
    return bool(np.isfinite(value) and value <= limit)
