"""The sampling-aware design rule (harness/study/rule.py, docs/sampling-rule.md): the formulas, and the rule
against closed-loop runs of the FMUs."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.inputs.scenarios import load_scenario
from harness.study import rule
from harness.study.diagnosis import classify_outcome
from harness.study.evaluate import RunSpec, evaluate
from harness.study.summary import observed_oscillation


def test_effective_slope_of_each_law() -> None:
    gain0 = 0.11 / 0.7
    assert rule.switching_gain_at_rest() == pytest.approx(gain0)
    assert rule.effective_slope(rule.Gains(phi_bl=50.0)) == pytest.approx(gain0 / 50.0)
    assert math.isinf(rule.effective_slope(rule.Gains(phi_bl=0.0)))
    tanh = rule.Gains(fuzzy_mode=1, phi_bl=50.0, u_Fm=0.3, sigma_phi=50.0 * rule.B_HAT)
    assert rule.effective_slope(tanh) == pytest.approx(gain0 / 50.0 + 0.3 / 50.0)
    sector = rule.Gains(fuzzy_mode=3, phi_bl=100.0, gamma_m=1e-8)
    assert rule.effective_slope(sector) == pytest.approx(gain0 / 100.0 + 1e-8 * rule.B_HAT)


def test_first_order_rule_is_close_at_1ms_and_far_too_strict_at_10ms() -> None:
    """At 1 ms the exact bound is within 15 % of 2/(T b_hat); at 10 ms (beyond the hydraulic time constant 1/a3)
    the first-order rule is more than 10x too strict."""
    exact_1 = rule.stable_interval(1e-3)[1]
    exact_10 = rule.stable_interval(1e-2)[1]
    assert exact_1 == pytest.approx(rule.first_order_bound(1e-3), rel=0.15)
    assert exact_10 > 10 * rule.first_order_bound(1e-2)


def test_input_gain_error_lowers_the_bound_like_1_plus_E() -> None:
    for e in (-0.3, 0.3):
        ratio = rule.stable_interval(1e-3, e)[1] / rule.stable_interval(1e-3, 0.0)[1]
        assert ratio == pytest.approx(1.0 / (1.0 + e), rel=0.1)


def test_robustness_bound_matches_the_exact_map_for_fast_sampling() -> None:
    """As T -> 0 the exact sampled loop is stable just above the Routh bound k_lo(E) and unstable just below."""
    k_lo = rule.robustness_bound(0.3)
    assert k_lo == pytest.approx((0.3 * rule.A2_HAT / 1.3 - rule.C1) / (rule.C2 * rule.B_HAT))
    assert rule.spectral_radius(1e-5, 0.95 * k_lo, 0.3) > 1.0
    assert rule.spectral_radius(1e-5, 1.05 * k_lo, 0.3) < 1.0
    assert rule.robustness_bound(-0.3) == 0.0


def test_no_linear_boundary_layer_covers_E_of_one_at_1ms() -> None:
    assert rule.stable_interval(1e-3, 1.0) is None


def test_sgn_limit_cycle_amplitude() -> None:
    assert rule.sgn_limit_cycle_amplitude(1e-3, 0.157) == pytest.approx(1e-3 * rule.B_HAT * 0.157 / 2)
    exact = rule.relay_cycle_amplitude(1e-3, 0.157)
    assert exact == pytest.approx(rule.sgn_limit_cycle_amplitude(1e-3, 0.157), rel=0.15)
    assert rule.relay_cycle_amplitude(1e-2, 0.157) is None


def test_literal_smc_limit_cycle_matches_the_exact_amplitude() -> None:
    """The literal SMC (pure sgn) at 1 ms, nominal plant: the rms of s over the last second is within 15 % of the
    exact period-2T amplitude, and s flips sign at every sample."""
    from harness.simulation.excavator import ClosedLoop

    with ClosedLoop() as loop:
        frame = loop.run(load_scenario("free_motion"), "smc").frame
    s = frame["s"][frame["time"] > 1.0].to_numpy()
    assert np.sqrt(np.mean(s ** 2)) == pytest.approx(rule.relay_cycle_amplitude(1e-3, rule.switching_gain_at_rest()),
                                                     rel=0.15)
    assert np.all(np.sign(s[1:]) != np.sign(s[:-1]))


@pytest.mark.parametrize("scenario, period", [("free_motion", 1e-3), ("free_motion_10ms", 1e-2)])
def test_fmu_loop_oscillates_above_the_exact_bound_and_not_below(scenario: str, period: float) -> None:
    """SMC with a boundary layer on the FMUs, nominal plant: half the exact bound converges, twice it keeps
    oscillating to the end of the run. At 10 ms half the bound is still 7x the first-order bound."""
    k_hi = rule.stable_interval(period)[1]
    sc = load_scenario(scenario)
    specs = [RunSpec(sc, "smc", {}, {"phi_bl": rule.switching_gain_at_rest() / k}) for k in (0.5 * k_hi, 2 * k_hi)]
    table = evaluate(specs, jobs=2)
    table["outcome"] = [classify_outcome(r) for _, r in table.iterrows()]
    osc = observed_oscillation(table).to_numpy()
    assert list(table["outcome"]) == ["stable", "oscillating"]
    assert list(osc) == [False, True]
    assert np.isfinite(table["settling_time"][0])
