"""Per-run metrics of a closed-loop result. Each function computes exactly what its docstring says.

Tracking metrics work per segment: a maximal run of samples over which x_ref is constant (one step of the
reference; a square wave has one segment per half-period). Step-response metrics are computed per segment and
the worst (largest) value over segments is reported.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

#: Settling band: a fraction of the segment's step size.
SETTLING_BAND = 0.02
#: Reaching band: |s| at or below this fraction of |s| at the start of the segment counts as reached.
REACHING_BAND = 0.02
#: Cutoff of the chattering power share [Hz]: well above the designed sliding dynamics (eigenvalues -10 rad/s,
#: 1.6 Hz) and below the Nyquist frequency of the 10 ms experiment rate (50 Hz).
HF_CUTOFF_HZ = 20.0
#: Segments shorter than this many samples (e.g. a reference edge falling on the last sample) are ignored.
MIN_SEGMENT_SAMPLES = 10
#: Share of each segment, at its end, over which the steady-state error is averaged.
STEADY_STATE_SHARE = 0.1


def segments(x_ref: np.ndarray) -> list[slice]:
    """Maximal index ranges over which x_ref is constant, at least MIN_SEGMENT_SAMPLES long."""
    edges = np.flatnonzero(np.diff(x_ref) != 0) + 1
    bounds = np.concatenate([[0], edges, [len(x_ref)]])
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b - a >= MIN_SEGMENT_SAMPLES]


def _step_segments(t: np.ndarray, x: np.ndarray, x_ref: np.ndarray) -> list[tuple[slice, float, float]]:
    """(segment, target, signed step size) for every segment whose step is non-zero."""
    out = []
    for seg in segments(x_ref):
        target = float(x_ref[seg.start])
        step = target - float(x[seg.start])
        if step != 0.0:
            out.append((seg, target, step))
    return out


def settling_time(t: np.ndarray, x: np.ndarray, x_ref: np.ndarray) -> float:
    """Largest over segments of the time from the segment start until |x - x_ref| enters and stays within
    SETTLING_BAND * |step| up to the segment end [s]; inf if a segment ends outside the band."""
    worst = 0.0
    for seg, target, step in _step_segments(t, x, x_ref):
        outside = np.flatnonzero(np.abs(x[seg] - target) > SETTLING_BAND * abs(step))
        if outside.size == 0:
            continue
        if outside[-1] == seg.stop - seg.start - 1:
            return float("inf")
        worst = max(worst, float(t[seg.start + outside[-1] + 1] - t[seg.start]))
    return worst


def overshoot(t: np.ndarray, x: np.ndarray, x_ref: np.ndarray) -> float:
    """Largest over segments of the excursion of x beyond the target in the direction of the step, as a
    percentage of |step| (0 if x never passes the target) [%]."""
    worst = 0.0
    for seg, target, step in _step_segments(t, x, x_ref):
        beyond = np.max((x[seg] - target) * np.sign(step))
        worst = max(worst, 100.0 * float(beyond) / abs(step))
    return worst


def steady_state_error(t: np.ndarray, x: np.ndarray, x_ref: np.ndarray) -> float:
    """Largest over segments of the mean |x - x_ref| over the last STEADY_STATE_SHARE of the segment [m]."""
    worst = 0.0
    for seg in segments(x_ref):
        n = seg.stop - seg.start
        tail = slice(seg.stop - max(1, int(round(STEADY_STATE_SHARE * n))), seg.stop)
        worst = max(worst, float(np.mean(np.abs(x[tail] - x_ref[tail]))))
    return worst


def iae(t: np.ndarray, x: np.ndarray, x_ref: np.ndarray) -> float:
    """Integral of |x - x_ref| over the run, trapezoidal rule [m s]."""
    return float(np.trapezoid(np.abs(x - x_ref), t))


def rms_error(x: np.ndarray, x_ref: np.ndarray) -> float:
    """Root mean square of x - x_ref over all samples [m]."""
    return float(np.sqrt(np.mean((x - x_ref) ** 2)))


def reaching_time(t: np.ndarray, s: np.ndarray, x_ref: np.ndarray) -> float:
    """Largest over segments of the time from the segment start to the first sample with
    |s| <= REACHING_BAND * |s(segment start)| [s]; inf if a segment never gets there."""
    worst = 0.0
    for seg in segments(x_ref):
        s0 = abs(float(s[seg.start]))
        if s0 == 0.0:
            continue
        inside = np.flatnonzero(np.abs(s[seg]) <= REACHING_BAND * s0)
        if inside.size == 0:
            return float("inf")
        worst = max(worst, float(t[seg.start + inside[0]] - t[seg.start]))
    return worst


def max_abs_u(u: np.ndarray) -> float:
    """Largest |u| over the run [V]."""
    return float(np.max(np.abs(u)))


def u_total_variation(t: np.ndarray, u: np.ndarray) -> float:
    """Total variation of u, sum |u[k+1] - u[k]|, divided by the run's duration [V/s]."""
    return float(np.sum(np.abs(np.diff(u))) / (t[-1] - t[0]))


def u_hf_power_fraction(t: np.ndarray, u: np.ndarray, cutoff_hz: float = HF_CUTOFF_HZ) -> float:
    """Share of the power of u - mean(u) at frequencies above cutoff_hz, from the periodogram (rFFT of the
    uniformly sampled record) [-]; 0 for a constant u."""
    centred = u - np.mean(u)
    power = np.abs(np.fft.rfft(centred)) ** 2
    freqs = np.fft.rfftfreq(len(u), d=float(t[1] - t[0]))
    total = float(np.sum(power[1:]))
    return 0.0 if total == 0.0 else float(np.sum(power[freqs > cutoff_hz]) / total)


def s_sign_changes(t: np.ndarray, s: np.ndarray) -> float:
    """Number of sign changes of s between consecutive non-zero samples, divided by the run's duration [1/s]."""
    signs = np.sign(s[s != 0])
    return float(np.count_nonzero(np.diff(signs)) / (t[-1] - t[0]))


METRIC_UNITS = {"settling_time": "s", "overshoot": "%", "steady_state_error": "m", "iae": "m s", "rms_error": "m",
                "reaching_time": "s", "max_abs_u": "V", "u_total_variation": "V/s", "u_hf_power_fraction": "-",
                "s_sign_changes": "1/s"}


def compute_metrics(frame: pd.DataFrame) -> dict[str, float]:
    """Every metric of one run, keyed by the names in METRIC_UNITS."""
    t, x, x_ref = frame["time"].to_numpy(), frame["x"].to_numpy(), frame["x_ref"].to_numpy()
    u, s = frame["u"].to_numpy(), frame["s"].to_numpy()
    return {
        "settling_time": settling_time(t, x, x_ref),
        "overshoot": overshoot(t, x, x_ref),
        "steady_state_error": steady_state_error(t, x, x_ref),
        "iae": iae(t, x, x_ref),
        "rms_error": rms_error(x, x_ref),
        "reaching_time": reaching_time(t, s, x_ref),
        "max_abs_u": max_abs_u(u),
        "u_total_variation": u_total_variation(t, u),
        "u_hf_power_fraction": u_hf_power_fraction(t, u),
        "s_sign_changes": s_sign_changes(t, s),
    }
