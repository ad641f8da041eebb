"""One comparison for every reference trace (oracle, ideal sliding, digitized): an FMI cross-check style band.

compare_signal(t, y, t_ref, y_ref) computes, on the result's time base:

1. y_ref resampled onto t by linear interpolation (at a duplicated reference time the last sample wins,
   i.e. the reference is taken right-continuous at jumps);
2. an envelope [lo_i, hi_i] = min / max of the reference over the window [t_i - w, t_i + w], taken over the
   reference samples inside the window and the interpolated reference at both window ends (so the envelope
   always contains the resampled reference and every reference peak within +-w);
3. a band [lo_i - d, hi_i + d] with d = band_fraction * (max - min of the reference over the compared span);
   for a constant reference d = band_fraction * |value| (zero-width for an all-zero reference unless
   min_halfwidth is given); d is never below min_halfwidth;
4. the verdict: FAIL if more than max_outside_fraction of the compared samples lie outside the band.

Defaults follow the FMI cross-check / fmpy.util.validate_signal convention: w = +-1% of the compared duration
(fmpy: a 20-sample filter on a 1000-sample grid), band_fraction = 0.1, max_outside_fraction = 0.1.
Compared samples are the result samples with t inside the reference's time span; the others are counted as
excluded. The error statistics (max abs error, its time, RMS error) use y - (resampled reference).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

DEFAULT_WINDOW_FRACTION = 0.01
DEFAULT_BAND_FRACTION = 0.1
DEFAULT_MAX_OUTSIDE_FRACTION = 0.1


@dataclass(frozen=True)
class BandComparison:
    """Result of compare_signal; all numbers in the signal's units (times in s)."""

    passed: bool
    n_samples: int  # result samples compared (t inside the reference's time span)
    n_excluded: int  # result samples outside the reference's time span (not compared)
    n_outside: int  # compared samples outside the band
    fraction_outside: float  # n_outside / n_samples
    max_outside_fraction: float  # the verdict threshold
    window: float  # half-width w of the envelope window [s]
    reference_range: float  # max - min of the reference over the compared span
    band_halfwidth: float  # d
    max_abs_error: float  # max |y - y_ref_resampled|
    t_max_abs_error: float  # time of that maximum
    rms_error: float  # sqrt(mean((y - y_ref_resampled)^2))

    def summary(self) -> str:
        """One line: verdict, outside fraction, max and RMS error."""
        verdict = "PASS" if self.passed else "FAIL"
        return (f"{verdict}: {self.n_outside}/{self.n_samples} outside ({100 * self.fraction_outside:.1f}% > "
                f"{100 * self.max_outside_fraction:.0f}% fails), max|err| {self.max_abs_error:.4g} at "
                f"t={self.t_max_abs_error:.4g}, rms {self.rms_error:.4g}, band +-{self.band_halfwidth:.4g}, "
                f"window +-{self.window:.4g} s")


def _as_1d(name: str, a: Iterable[float]) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _interp_right(t: np.ndarray, t_ref: np.ndarray, y_ref: np.ndarray) -> np.ndarray:
    """Linear interpolation of (t_ref, y_ref) at t; at duplicated reference times the last sample is used."""
    keep = np.ones(len(t_ref), dtype=bool)
    keep[:-1] = np.diff(t_ref) > 0.0
    return np.interp(t, t_ref[keep], y_ref[keep])


def _range_extrema(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of values[lo_i:hi_i] for every i (sparse table, O(n log n)); +inf / -inf for empty ranges."""
    n = len(values)
    mins, maxs = [values.copy()], [values.copy()]
    j = 1
    while (1 << j) <= n:
        half = 1 << (j - 1)
        mins.append(np.minimum(mins[-1][:-half], mins[-1][half:]))
        maxs.append(np.maximum(maxs[-1][:-half], maxs[-1][half:]))
        j += 1
    out_min = np.full(len(lo), np.inf)
    out_max = np.full(len(lo), -np.inf)
    length = hi - lo
    ok = length > 0
    if np.any(ok):
        k = np.floor(np.log2(length[ok])).astype(int)
        for level in np.unique(k):
            sel = np.nonzero(ok)[0][k == level]
            a, b = lo[sel], hi[sel] - (1 << level)
            out_min[sel] = np.minimum(mins[level][a], mins[level][b])
            out_max[sel] = np.maximum(maxs[level][a], maxs[level][b])
    return out_min, out_max


def compare_signal(t: Iterable[float], y: Iterable[float], t_ref: Iterable[float], y_ref: Iterable[float], *,
                   window: float | None = None, window_fraction: float = DEFAULT_WINDOW_FRACTION,
                   band_fraction: float = DEFAULT_BAND_FRACTION,
                   max_outside_fraction: float = DEFAULT_MAX_OUTSIDE_FRACTION,
                   min_halfwidth: float = 0.0) -> BandComparison:
    """Compare a result signal y(t) with a reference y_ref(t_ref) by the band test of the module docstring.

    window: half-width w [s] of the envelope window; default window_fraction * (compared duration).
    Raises ValueError for malformed input (lengths, NaN, decreasing times, no overlap, negative settings).
    """
    t_a, y_a = _as_1d("t", t), _as_1d("y", y)
    tr, yr = _as_1d("t_ref", t_ref), _as_1d("y_ref", y_ref)
    if len(t_a) != len(y_a) or len(tr) != len(yr):
        raise ValueError("t/y and t_ref/y_ref must have equal lengths")
    if len(tr) == 0 or len(t_a) == 0:
        raise ValueError("empty signal")
    if np.any(np.diff(t_a) < 0.0) or np.any(np.diff(tr) < 0.0):
        raise ValueError("time vectors must be non-decreasing")
    if band_fraction < 0.0 or not 0.0 <= max_outside_fraction <= 1.0 or min_halfwidth < 0.0:
        raise ValueError("band_fraction, min_halfwidth must be >= 0 and max_outside_fraction in [0, 1]")
    inside = (t_a >= tr[0]) & (t_a <= tr[-1])
    if not np.any(inside):
        raise ValueError(f"no result samples inside the reference time span [{tr[0]}, {tr[-1]}]")
    tc, yc = t_a[inside], y_a[inside]
    span = float(tc[-1] - tc[0])
    w = window_fraction * span if window is None else float(window)
    if w < 0.0:
        raise ValueError("window must be >= 0")

    y_res = _interp_right(tc, tr, yr)
    # envelope: reference samples within [t_i - w, t_i + w] plus the interpolated ends of the window
    lo_idx = np.searchsorted(tr, tc - w, side="left")
    hi_idx = np.searchsorted(tr, tc + w, side="right")
    env_min, env_max = _range_extrema(yr, lo_idx, hi_idx)
    ends = np.vstack([_interp_right(np.clip(tc - w, tr[0], tr[-1]), tr, yr),
                      _interp_right(np.clip(tc + w, tr[0], tr[-1]), tr, yr), y_res])
    env_min = np.minimum(env_min, ends.min(axis=0))
    env_max = np.maximum(env_max, ends.max(axis=0))

    in_span = (tr >= tc[0]) & (tr <= tc[-1])
    span_vals = np.concatenate([yr[in_span], y_res[[0, -1]]])
    ref_range = float(span_vals.max() - span_vals.min())
    d = band_fraction * ref_range if ref_range > 0.0 else band_fraction * float(np.max(np.abs(span_vals)))
    d = max(d, min_halfwidth)

    outside = (yc < env_min - d) | (yc > env_max + d)
    n_out = int(np.count_nonzero(outside))
    err = yc - y_res
    i_max = int(np.argmax(np.abs(err)))
    frac = n_out / len(tc)
    return BandComparison(
        passed=frac <= max_outside_fraction, n_samples=int(len(tc)), n_excluded=int(len(t_a) - len(tc)),
        n_outside=n_out, fraction_outside=frac, max_outside_fraction=max_outside_fraction, window=w,
        reference_range=ref_range, band_halfwidth=d, max_abs_error=float(abs(err[i_max])),
        t_max_abs_error=float(tc[i_max]), rms_error=float(math.sqrt(np.mean(err * err))),
    )


def compare_traces(result: Mapping[str, Iterable[float]], reference: Mapping[str, Iterable[float]],
                   signals: Mapping[str, str] | Iterable[str], *, time: str = "time", ref_time: str = "time",
                   **options: float) -> dict[str, BandComparison]:
    """compare_signal for several columns. `signals` maps result column -> reference column (or lists names
    present in both). `result` and `reference` are column mappings such as pandas DataFrames."""
    pairs = dict(signals) if isinstance(signals, Mapping) else {s: s for s in signals}
    return {res_col: compare_signal(result[time], result[res_col], reference[ref_time], reference[ref_col],
                                    **options)  # type: ignore[arg-type]
            for res_col, ref_col in pairs.items()}


def read_reference_csv(path: str | Path) -> tuple[list[str], "pandas.DataFrame"]:  # noqa: F821
    """Read a reference CSV of reference_data/ (oracle/, ideal_sliding/): return (header comment lines without
    the leading '# ', the table as a pandas DataFrame)."""
    import pandas as pd

    header: list[str] = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if not line.startswith("#"):
                break
            header.append(line[1:].strip())
    return header, pd.read_csv(path, comment="#")
