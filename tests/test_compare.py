"""harness/analysis/compare.py: the band comparison on synthetic signals with known answers."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from harness.analysis.compare import BandComparison, _range_extrema, compare_signal, compare_traces, read_reference_csv

T = np.linspace(0.0, 1.0, 1001)
Y = np.sin(2.0 * math.pi * T)  # range 2, max slope 2*pi


def test_identical_passes_with_zero_error() -> None:
    r = compare_signal(T, Y, T, Y)
    assert isinstance(r, BandComparison)
    assert r.passed and r.n_outside == 0 and r.fraction_outside == 0.0
    assert r.max_abs_error == 0.0 and r.rms_error == 0.0
    assert r.n_samples == 1001 and r.n_excluded == 0
    assert r.window == pytest.approx(0.01)  # +-1% of the 1 s duration
    assert r.reference_range == pytest.approx(2.0, abs=1e-5)
    assert r.band_halfwidth == pytest.approx(0.2, abs=1e-6)


def test_offset_by_20_percent_of_range_fails_everywhere() -> None:
    # the envelope over +-0.01 s adds at most 2*pi*0.01 = 0.063 to the band; 0.4 offset > 0.2 + 0.063
    r = compare_signal(T, Y + 0.4, T, Y)
    assert not r.passed
    assert r.n_outside == 1001 and r.fraction_outside == 1.0
    assert r.max_abs_error == pytest.approx(0.4) and r.rms_error == pytest.approx(0.4)


def test_offset_by_5_percent_of_range_passes_with_that_error() -> None:
    r = compare_signal(T, Y - 0.1, T, Y)
    assert r.passed and r.n_outside == 0
    assert r.max_abs_error == pytest.approx(0.1) and r.rms_error == pytest.approx(0.1)


def test_single_spike_passes_band_but_reports_large_max_error() -> None:
    y = Y.copy()
    y[300] += 20.0
    r = compare_signal(T, y, T, Y)
    assert r.passed and r.n_outside == 1
    assert r.max_abs_error == pytest.approx(20.0)
    assert r.t_max_abs_error == pytest.approx(T[300])
    assert r.rms_error == pytest.approx(math.sqrt(400.0 / 1001))


@pytest.mark.parametrize("n, n_bad, passed", [(1001, 100, True), (1001, 101, False), (1000, 100, True),
                                               (1000, 101, False), (1001, 150, False)])
def test_outside_fraction_threshold(n: int, n_bad: int, passed: bool) -> None:
    # FAIL only if MORE than 10% of the samples are outside: 100/1000 passes, 101/1000 fails
    t = np.linspace(0.0, 1.0, n)
    y_ref = np.sin(2.0 * math.pi * t)
    y = y_ref.copy()
    y[:n_bad] += 5.0
    r = compare_signal(t, y, t, y_ref)
    assert r.n_outside == n_bad
    assert r.passed is passed


def test_small_time_shift_is_absorbed_by_the_envelope_large_one_is_not() -> None:
    step = (T >= 0.5).astype(float)
    small = (T >= 0.505).astype(float)  # 5 ms late, inside the +-10 ms window
    r = compare_signal(T, small, T, step)
    assert r.passed and r.n_outside == 0
    assert r.max_abs_error == pytest.approx(1.0)  # the error is full size at the 5 transition samples
    late = (T >= 0.7).astype(float)  # 200 ms late: samples 0.51 ... 0.699 are outside
    r2 = compare_signal(T, late, T, step)
    assert not r2.passed
    assert r2.n_outside == pytest.approx(190, abs=2)


def test_reference_on_other_time_base_is_resampled() -> None:
    t_ref = np.linspace(0.0, 1.0, 101)
    r = compare_signal(T, np.sin(2.0 * math.pi * T), t_ref, np.sin(2.0 * math.pi * t_ref))
    assert r.passed and r.n_outside == 0
    # linear interpolation error of a sine on a 0.01 grid: <= (0.01^2/8) * (2 pi)^2
    assert r.max_abs_error <= (0.01 ** 2 / 8) * (2 * math.pi) ** 2 * 1.0001


def test_envelope_contains_reference_peaks_between_result_samples() -> None:
    t_ref = np.linspace(0.0, 1.0, 10001)
    y_ref = np.zeros_like(t_ref)
    y_ref[5005] = 1.0  # a peak at t = 0.5005, between the 1 ms result samples
    t = np.linspace(0.0, 1.0, 1001)
    y = np.zeros_like(t)
    y[500] = 1.0  # the result shows the peak one sample early
    r = compare_signal(t, y, t_ref, y_ref)
    assert r.n_outside == 0 and r.passed
    assert r.max_abs_error == pytest.approx(1.0)


def test_samples_outside_reference_span_are_excluded() -> None:
    t = np.linspace(-0.5, 1.5, 2001)
    r = compare_signal(t, np.sin(2 * math.pi * t), T, Y)
    assert r.n_samples == 1001 and r.n_excluded == 1000 and r.passed


def test_constant_reference_band() -> None:
    ones = np.ones_like(T)
    assert compare_signal(T, 1.05 * ones, T, ones).passed  # band +-0.1 * |1|
    assert not compare_signal(T, 1.2 * ones, T, ones).passed
    zeros = np.zeros_like(T)
    assert compare_signal(T, zeros, T, zeros).passed
    assert not compare_signal(T, zeros + 1e-9, T, zeros).passed  # zero-width band
    assert compare_signal(T, zeros + 1e-9, T, zeros, min_halfwidth=1e-6).passed


def test_explicit_window_and_fractions() -> None:
    late = (T >= 0.52).astype(float)
    step = (T >= 0.5).astype(float)
    assert compare_signal(T, late, T, step).n_outside == 10  # 0.51 ... 0.519 outside the +-0.01 window
    assert compare_signal(T, late, T, step, window=0.03).n_outside == 0
    r = compare_signal(T, Y + 0.4, T, Y, band_fraction=0.3)
    assert r.passed and r.band_halfwidth == pytest.approx(0.6, abs=1e-5)
    assert not compare_signal(T, late, T, step, max_outside_fraction=0.0).passed


def test_duplicate_reference_times_take_the_last_sample() -> None:
    t_ref = np.array([0.0, 0.5, 0.5, 1.0])
    y_ref = np.array([0.0, 0.0, 1.0, 1.0])
    r = compare_signal(np.array([0.5]), np.array([1.0]), t_ref, y_ref, window=0.0)
    assert r.max_abs_error == 0.0


@pytest.mark.parametrize("args", [
    (T, Y[:-1], T, Y),
    (T, Y, T[::-1], Y),
    (T, np.where(T > 0.5, np.nan, Y), T, Y),
    (T + 5.0, Y, T, Y),
    (np.zeros((2, 2)), np.zeros((2, 2)), T, Y),
])
def test_malformed_input_raises(args: tuple) -> None:
    with pytest.raises(ValueError):
        compare_signal(*args)


def test_range_extrema_matches_brute_force() -> None:
    rng = np.random.default_rng(1)
    vals = rng.normal(size=257)
    lo = rng.integers(0, 257, size=500)
    hi = np.minimum(lo + rng.integers(0, 80, size=500), 257)
    mn, mx = _range_extrema(vals, lo, hi)
    for i in range(500):
        if hi[i] > lo[i]:
            assert mn[i] == vals[lo[i]:hi[i]].min() and mx[i] == vals[lo[i]:hi[i]].max()
        else:
            assert mn[i] == math.inf and mx[i] == -math.inf


def test_compare_traces_on_frames(tmp_path) -> None:
    ref = pd.DataFrame({"time": T, "x": Y, "u": 2 * Y})
    res = pd.DataFrame({"time": T, "x": Y, "u_out": 2 * Y + 1.0})
    out = compare_traces(res, ref, {"x": "x", "u_out": "u"})
    assert out["x"].passed and not out["u_out"].passed
    path = tmp_path / "r.csv"
    path.write_text("# generated by test\n# second line\ntime,x\n0,1\n1,2\n")
    header, df = read_reference_csv(path)
    assert header == ["generated by test", "second line"]
    assert list(df.columns) == ["time", "x"] and df["x"].tolist() == [1, 2]
