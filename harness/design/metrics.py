"""Metrics of a design scenario's run (a Recording of the design's closed loop), each defined exactly.

Notation: t_k the recorded times, t_N the last; y(t) = x_k(t) the output of interest (the scenario's
[scenario] output, a state of the design; default the first) and r(t) = x_ref,k(t) its reference; for a design
that tracks outputs ([tracking] mode 'output' or 'model') y(t) = (C_y x(t))_j and r(t) = r_j(t), the reference
the FMU takes (harness.design.scenario). A run is cut
into segments at the times where the scenario's reference or disturbance steps (a disturbance step starts a new
transient).

The output's step. The reference transient is the segment that starts at the last change of r (at t_0 if r
never changes); y_a is y at its start and r_N = r(t_N). The step is S = |r_N - y_a|, the change the run asks of
the output. A run whose reference asks for no change (S = 0: a disturbance-only run) takes instead
S = max_k |y(t_k) - y(t_N)|, its largest excursion, for the settling band, and has no overshoot (nan).

The all-states settling time compares the states (of different units) relative to the largest deviation of
each in a segment [t_a, t_b] with end value x(t_b):

    r_all(t) = max_i |x_i(t) - x_i(t_b)| / max_{t_a <= t_k <= t_b} |x_i(t_k) - x_i(t_b)|

over the states that move in the segment (unit-free, 1 at the worst point, 0 at the end).
"""
from __future__ import annotations

import math

import numpy as np

from harness.simulation.master import Recording

#: Settling band: |y - y(t_b)| within this fraction of the output's step S (all states: r_all within it).
SETTLING_FRACTION = 0.02
#: Steady-state window: the last FINAL_WINDOW of the run's duration.
FINAL_WINDOW = 0.1
#: Reaching band: |s|_inf within this fraction of its largest value in the segment.
REACHING_FRACTION = 0.01

METRIC_UNITS = {"settling_time": "s", "overshoot": "%", "steady_state_error": "output unit",
                "settling_time_all_states": "s", "reaching_time": "s", "max_abs_u": "input unit",
                "u_total_variation_per_s": "input unit/s", "s_sign_changes_per_s": "1/s"}
"""Every metric of design_metrics with its unit; metric_units gives the units of one design and output."""


def metric_units(output_unit: str, input_units: list[str]) -> dict[str, str]:
    """METRIC_UNITS with the output's unit and the inputs' unit (when all inputs share one; "-" = unit-less)."""
    shared = input_units[0] if len(set(input_units)) == 1 else None
    units = dict(METRIC_UNITS)
    units["steady_state_error"] = output_unit or "-"
    if shared is not None:
        units["max_abs_u"] = shared or "-"
        units["u_total_variation_per_s"] = f"{shared}/s" if shared else "1/s"
    return units


def _matrix(rec: Recording, name: str, count: int) -> np.ndarray:
    return np.column_stack([rec.columns[f"{name}[{i}]"][:rec.rows] for i in range(1, count + 1)])


def _first_time_staying_within(t: np.ndarray, values: np.ndarray, bound: float) -> float:
    """The first t_k from which values stays <= bound to the end; inf if the last value is outside."""
    outside = np.nonzero(values > bound)[0]
    if len(outside) == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return math.inf
    return float(t[outside[-1] + 1])


def _segments(t: np.ndarray, cuts: list[float]) -> list[slice]:
    starts = sorted({0, *(int(np.searchsorted(t, c - 1e-12)) for c in cuts if t[0] < c < t[-1])})
    ends = starts[1:] + [len(t)]
    return [slice(a, b) for a, b in zip(starts, ends) if b - a >= 2]


def _output_metrics(t: np.ndarray, y: np.ndarray, r: np.ndarray, cuts: list[float]) -> dict[str, float]:
    """settling_time, overshoot and steady_state_error of the output y with reference r (see design_metrics)."""
    changes = np.nonzero(np.diff(r) != 0)[0]
    a = int(changes[-1]) + 1 if len(changes) else 0
    r_end = float(r[-1])
    step = abs(r_end - float(y[a]))
    band_base = step if step > 0 else float(np.abs(y - y[-1]).max())
    settling = 0.0
    if band_base > 0:
        for seg in _segments(t, cuts):
            ts, dev = t[seg], np.abs(y[seg] - y[seg][-1])
            settling = max(settling, _first_time_staying_within(ts, dev, SETTLING_FRACTION * band_base) - ts[0])
    overshoot = math.nan
    if step > 0:
        later = [int(np.searchsorted(t, c - 1e-12)) for c in cuts if t[a] < c < t[-1]]
        b = min([i for i in later if i > a], default=len(t))
        direction = math.copysign(1.0, r_end - float(y[a]))
        overshoot = 100.0 * max(0.0, float(np.max(direction * (y[a:b] - r_end)))) / step
    window = t >= t[-1] - FINAL_WINDOW * (t[-1] - t[0]) - 1e-12
    return {"settling_time": float(settling), "overshoot": float(overshoot),
            "steady_state_error": float(abs(np.mean(y[window] - r[window])))}


def design_metrics(rec: Recording, n: int, m: int, cuts: list[float] | None = None,
                   phi_bl: np.ndarray | None = None, output: int = 0,
                   tracked: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, float]:
    """The metrics of one run, with segments cut at `cuts` (the step times of the reference and disturbance) and
    y = x[output + 1] (0-based index `output`) the output of interest with reference x_ref[output + 1], or y and
    its reference given as `tracked` (module docstring):

    - settling_time: the worst segment's time, from its start, until |y(t) - y(t_b)| stays within
      SETTLING_FRACTION (2 %) of the output's step S, t_b the segment's last sample (0 if y never moves);
    - overshoot: in % of S, max(0, max sgn(r_N - y_a) (y(t) - r_N)) / S * 100 over the reference transient
      (from the last change of r to the next cut); nan when the reference asks no change of y (S = 0);
    - steady_state_error: |mean of y(t_k) - r(t_k)| over the samples of the last FINAL_WINDOW (10 %) of the run,
      in the output's unit: what an unmatched disturbance leaves;
    - settling_time_all_states: the worst segment's time, from its start, until r_all(t) stays within
      SETTLING_FRACTION (inf if a segment ends outside);
    - reaching_time: the worst segment's time, from its start, until every |phi_j| (15) stays within the larger of
      the boundary layer phi_bl,j and REACHING_FRACTION of its largest value in the segment (0 if phi stays 0);
    - max_abs_u: max over k and j of |u_j(t_k)|;
    - u_total_variation_per_s: sum over k, j of |u_j(t_k+1) - u_j(t_k)| over the second half of the run, divided
      by its duration (chattering shows as a large value);
    - s_sign_changes_per_s: the number of sign changes of s_j (summed over j) in the second half, per second.
    """
    t = rec.columns["time"][:rec.rows]
    x = _matrix(rec, "x", n)
    s = _matrix(rec, "s", m)
    phi = np.abs(_matrix(rec, "phi", m))
    layer = np.zeros(m) if phi_bl is None else np.asarray(phi_bl, dtype=float)
    u = _matrix(rec, "u", m)
    settling, reaching = 0.0, 0.0
    for seg in _segments(t, list(cuts or [])):
        ts, dev = t[seg], np.abs(x[seg] - x[seg][-1])
        peak = dev.max(axis=0)
        r = (dev[:, peak > 0] / peak[peak > 0]).max(axis=1) if np.any(peak > 0) else np.zeros(len(ts))
        settling = max(settling, _first_time_staying_within(ts, r, SETTLING_FRACTION) - ts[0])
        band = np.maximum(layer, REACHING_FRACTION * phi[seg].max(axis=0))
        if np.any(phi[seg] > 0):
            reaching = max(reaching, _first_time_staying_within(ts, (phi[seg] / np.where(band > 0, band, 1.0)).max(
                axis=1), 1.0) - ts[0])
    half = len(t) // 2
    span = float(t[-1] - t[half]) if len(t) > half + 1 else math.nan
    signs = np.sign(s[half:])
    changes = float(np.sum((signs[1:] * signs[:-1]) < 0))
    return {
        **_output_metrics(t, *(tracked if tracked is not None else
                               (x[:, output], _matrix(rec, "x_ref", n)[:, output])), list(cuts or [])),
        "settling_time_all_states": float(settling), "reaching_time": float(reaching),
        "max_abs_u": float(np.abs(u).max()),
        "u_total_variation_per_s": float(np.abs(np.diff(u[half:], axis=0)).sum() / span) if span else math.nan,
        "s_sign_changes_per_s": changes / span if span else math.nan,
    }
