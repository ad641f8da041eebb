"""Every metric against signals with known answers."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from harness.analysis import metrics


def test_segments_split_on_reference_changes_and_drop_short_tail() -> None:
    x_ref = np.r_[np.zeros(20), np.ones(30), np.zeros(5)]
    assert metrics.segments(x_ref) == [slice(0, 20), slice(20, 50)]


def test_first_order_step_settling_and_no_overshoot() -> None:
    """x = 1 - exp(-t/tau): enters the 2% band at t = tau*ln(50)."""
    tau, t = 0.1, np.arange(0, 2.0, 1e-4)
    x, x_ref = 1 - np.exp(-t / tau), np.ones_like(t)
    x[0] = 0.0
    assert metrics.settling_time(t, x, x_ref) == pytest.approx(tau * math.log(50), abs=2e-4)
    assert metrics.overshoot(t, x, x_ref) == 0.0
    assert metrics.steady_state_error(t, x, x_ref) == pytest.approx(np.mean(np.exp(-t[-2000:] / tau)), rel=1e-9)


def test_second_order_overshoot() -> None:
    """Underdamped step, zeta = 0.2: overshoot = 100*exp(-pi*zeta/sqrt(1-zeta^2)) = 52.66 %."""
    zeta, wn = 0.2, 10.0
    t = np.arange(0, 5.0, 1e-4)
    wd = wn * math.sqrt(1 - zeta ** 2)
    x = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))
    assert metrics.overshoot(t, x, np.ones_like(t)) == pytest.approx(expected, rel=1e-4)
    # settling time for 2%: envelope estimate 4/(zeta*wn) = 2 s is an upper bound of the exact value
    ts = metrics.settling_time(t, x, np.ones_like(t))
    assert 1.0 < ts < 2.0


def test_settling_is_inf_when_never_inside() -> None:
    t = np.linspace(0, 1, 101)
    assert metrics.settling_time(t, np.zeros_like(t), np.ones_like(t)) == math.inf


def test_iae_and_rms_of_a_sine_error() -> None:
    """e = sin(2 pi t) over one period: IAE = 2/pi, RMS = 1/sqrt(2)."""
    t = np.linspace(0, 1, 100001)
    e = np.sin(2 * np.pi * t)
    assert metrics.iae(t, e, np.zeros_like(t)) == pytest.approx(2 / np.pi, rel=1e-6)
    assert metrics.rms_error(e, np.zeros_like(t)) == pytest.approx(1 / math.sqrt(2), rel=1e-4)


def test_total_variation_and_sign_changes_of_a_square_wave() -> None:
    """u = +-1 toggling every sample over 1 s at 1 kHz: TV = 2*(n-1) V/s; s sign changes = n-1 per s."""
    t = np.arange(1001) * 1e-3
    u = np.where(np.arange(1001) % 2 == 0, 1.0, -1.0)
    assert metrics.u_total_variation(t, u) == pytest.approx(2 * 1000)
    assert metrics.s_sign_changes(t, u) == pytest.approx(1000)
    assert metrics.u_hf_power_fraction(t, u) > 0.999


def test_hf_fraction_separates_low_and_high_frequency() -> None:
    """u = sin(2 pi 2 t) + 0.5 sin(2 pi 100 t): power above 20 Hz is 0.25/(1 + 0.25) = 0.2."""
    t = np.arange(0, 2.0, 1e-3)
    u = np.sin(2 * np.pi * 2 * t) + 0.5 * np.sin(2 * np.pi * 100 * t)
    assert metrics.u_hf_power_fraction(t, u) == pytest.approx(0.2, rel=1e-6)
    assert metrics.u_hf_power_fraction(t, np.full_like(t, 3.0)) == 0.0


def test_reaching_time_and_max_abs_u() -> None:
    t = np.arange(0, 1, 1e-3)
    s = 5.0 * np.exp(-t / 0.1)
    assert metrics.reaching_time(t, s, np.zeros_like(t)) == pytest.approx(0.1 * math.log(50), abs=1e-3)
    assert metrics.max_abs_u(np.array([0.1, -0.7, 0.3])) == 0.7


def test_square_wave_reference_takes_the_worst_segment() -> None:
    """Two segments; the second settles slower: the reported settling time is the second's."""
    t = np.arange(0, 2, 1e-3)
    x_ref = np.where(t < 1, 1.0, 0.0)
    x = np.where(t < 1, 1 - np.exp(-t / 0.05), np.exp(-(t - 1) / 0.1))
    x[0] = 0.0
    assert metrics.settling_time(t, x, x_ref) == pytest.approx(0.1 * math.log(50), abs=2e-3)


def test_compute_metrics_returns_every_named_metric() -> None:
    t = np.arange(0, 1, 1e-3)
    frame = pd.DataFrame({"time": t, "x": 1 - np.exp(-t / 0.05), "x_ref": np.ones_like(t), "u": np.sin(t),
                          "s": np.exp(-t)})
    result = metrics.compute_metrics(frame)
    assert set(result) == set(metrics.METRIC_UNITS)
