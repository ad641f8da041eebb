"""Metrics of a design scenario's run (a Recording of the design's closed loop), each defined exactly.

Notation: e(t) = x(t) - x_ref(t) over the n states, t_k the recorded times. A run is cut into segments at the
times where the scenario's reference or disturbance steps (a disturbance step starts a new transient). The states
of a design have different units (position, velocity, ...), so deviations are compared per state relative to the
largest one of the segment: for a segment [t_a, t_b] with end value x(t_b),

    r(t) = max_i |x_i(t) - x_i(t_b)| / max_{t_a <= t_k <= t_b} |x_i(t_k) - x_i(t_b)|

over the states that move in the segment (unit-free, 1 at the worst point, 0 at the end).
"""
from __future__ import annotations

import math

import numpy as np

from harness.simulation.master import Recording

#: Settling band: r(t) within this fraction.
SETTLING_FRACTION = 0.02
#: Reaching band: |s|_inf within this fraction of its largest value in the segment.
REACHING_FRACTION = 0.01

METRIC_UNITS = {"settling_time": "s", "final_error_x1": "x1 units", "reaching_time": "s",
                "max_abs_u": "input units", "u_total_variation_per_s": "input units/s", "s_sign_changes_per_s": "1/s"}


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


def design_metrics(rec: Recording, n: int, m: int, cuts: list[float] | None = None,
                   phi_bl: np.ndarray | None = None) -> dict[str, float]:
    """The metrics of one run, with segments cut at `cuts` (the step times of the reference and disturbance):

    - settling_time: the worst segment's time, from its start, until r(t) stays within SETTLING_FRACTION
      (inf if a segment ends outside);
    - final_error_x1: |e_1(t_N)|, the error of the first state (the controlled output of every shipped design) at
      the end: what an unmatched disturbance leaves;
    - reaching_time: the worst segment's time, from its start, until every |phi_j| (15) stays within the larger of
      the boundary layer phi_bl,j and REACHING_FRACTION of its largest value in the segment (0 if phi stays 0);
    - max_abs_u: max over k and j of |u_j(t_k)|;
    - u_total_variation_per_s: sum over k, j of |u_j(t_k+1) - u_j(t_k)| over the second half of the run, divided
      by its duration (chattering shows as a large value);
    - s_sign_changes_per_s: the number of sign changes of s_j (summed over j) in the second half, per second.
    """
    t = rec.columns["time"][:rec.rows]
    x = _matrix(rec, "x", n)
    e = x - _matrix(rec, "x_ref", n)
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
        "settling_time": float(settling), "final_error_x1": float(abs(e[-1, 0])), "reaching_time": float(reaching),
        "max_abs_u": float(np.abs(u).max()),
        "u_total_variation_per_s": float(np.abs(np.diff(u[half:], axis=0)).sum() / span) if span else math.nan,
        "s_sign_changes_per_s": changes / span if span else math.nan,
    }
