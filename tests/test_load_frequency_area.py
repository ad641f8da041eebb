"""The load-frequency plant FMU (fmu_src/load_frequency_area, issue 20 item 5) and its closed loop.

* Both nonlinearities off, it is the design's linear plant: against dist/load_frequency_plant.fmu (exact matrix
  exponential of designs/load_frequency.toml's A, B) for the same held inputs (a seeded piecewise-constant dP_ref
  and the load step, w = [-dP_L/(2H), 0, 0, 0]) over 30 s at 10 ms, every state within 1e-9 of its largest value.
* Generation-rate constraint on: the turbine output never moves faster than grc_rate (and does reach it); off, the
  same input moves it far faster.
* Backlash on: P_V_t stays within backlash/2 of dP_V, reaches that distance, and stands still after dP_V reverses
  until dP_V has crossed the play; off, P_V_t is dP_V.
* The system harness/systems/load_frequency_area.toml (the design's controller on this plant, the design scenario's
  0.2 pu load step), run from Python: the linear plant settles; the rate constraint deepens the frequency dip and
  keeps the area from recovering within 30 s; the backlash leaves the frequency in a small limit cycle.
"""
from __future__ import annotations

import numpy as np
import pytest

from fmu_helpers import DIST, FMUInstance, ROOT
from harness.design.scenario import load_design_scenario, run_design_scenario
from harness.study.load_frequency import run_variant, variant_metrics

H, STEP = 5.0, 0.01
STATES = ("d_omega", "dP_m", "dP_V", "int_d_omega")
OFF = {"grc_on": 0, "backlash_on": 0}


def test_linear_case_is_the_design_plant() -> None:
    rng = np.random.default_rng(20)
    steps = 3000
    levels = rng.normal(0.0, 0.1, size=steps // 50 + 1)  # dP_ref changes every 0.5 s
    with FMUInstance("load_frequency_area") as plant, FMUInstance("load_frequency_plant") as linear:
        plant.initialize(OFF)
        linear.initialize()
        ours, theirs = [], []
        for k in range(steps):
            u, load = float(levels[k // 50]), 0.2 if k * STEP >= 1.0 else 0.0
            plant.set(dP_ref=u, dP_L=load)
            linear.set(**{"u[1]": u, "w[1]": -load / (2 * H)})
            plant.do_step(STEP)
            linear.do_step(STEP)
            ours.append(plant.get_many(STATES))
            theirs.append(linear.get_many([f"x[{i}]" for i in range(1, 5)]))
    ours, theirs = np.array(ours), np.array(theirs)
    worst = float((np.abs(ours - theirs) / np.abs(theirs).max(axis=0)).max())
    print(f"largest difference relative to each state's largest value: {worst:.2e}")
    assert worst < 1e-9


def _turbine_rates(starts: dict[str, int]) -> np.ndarray:
    """|dP_m(t_k+1) - dP_m(t_k)| / h for a 0.05 pu step of dP_ref, 10 s at 10 ms."""
    with FMUInstance("load_frequency_area") as plant:
        plant.initialize(starts)
        plant.set(dP_ref=0.05)
        values = [plant.get("dP_m")]
        for _ in range(1000):
            plant.do_step(STEP)
            values.append(plant.get("dP_m"))
    return np.abs(np.diff(values)) / STEP


def test_generation_rate_constraint_bounds_the_turbine_rate() -> None:
    rate = 0.1 / 60.0  # the FMU's default grc_rate, 0.1 pu/min
    limited = _turbine_rates({"grc_on": 1, "backlash_on": 0})
    free = _turbine_rates(OFF)
    print(f"largest rate: {limited.max():.6g} pu/s with the constraint, {free.max():.4g} pu/s without")
    assert limited.max() <= rate * (1 + 1e-9) and limited.max() >= rate * (1 - 1e-6)
    assert free.max() > 10 * rate


def _valve(starts: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """dP_V and P_V_t under dP_ref = 0.01 sin(pi t) pu, 4 s at 10 ms."""
    with FMUInstance("load_frequency_area") as plant:
        plant.initialize(starts)
        governor, turbine = [], []
        for k in range(400):
            plant.set(dP_ref=0.01 * np.sin(np.pi * k * STEP))
            plant.do_step(STEP)
            governor.append(plant.get("dP_V"))
            turbine.append(plant.get("P_V_t"))
    return np.array(governor), np.array(turbine)


def test_backlash_holds_the_turbine_valve_inside_its_play() -> None:
    half = 0.0005 / 2  # the FMU's default backlash, total width 0.0005 pu
    governor, turbine = _valve({"grc_on": 0, "backlash_on": 1})
    gap = np.abs(governor - turbine)
    assert gap.max() <= half * (1 + 1e-12) and gap.max() >= half * (1 - 1e-9)
    # after dP_V reverses at its maximum (sampled at `top`; the true peak may fall within the next step) P_V_t
    # stands still until dP_V has come back by the full play
    top = int(np.argmax(governor)) + 1
    resumes = top + int(np.flatnonzero(turbine[top:] != turbine[top])[0])
    print(f"P_V_t held for {resumes - top} steps while dP_V fell by {governor[top] - governor[resumes - 1]:.3g} pu")
    assert resumes - top >= 3, "the dead band is not visible"
    assert 2 * half * 0.8 <= governor.max() - governor[resumes - 1] <= 2 * half * (1 + 1e-9)
    governor, turbine = _valve(OFF)
    assert np.array_equal(governor, turbine)


@pytest.fixture(scope="module")
def loop_metrics() -> dict[str, dict[str, float]]:
    """variant_metrics of the system's runs (30 s, the design scenario's load step) for the four plants."""
    if not (DIST / "load_frequency.fmu").is_file():
        pytest.fail("dist/load_frequency.fmu is missing: run `python build_fmu.py`")
    out = {}
    for variant in ("linear", "grc", "backlash", "both"):
        rec = run_variant(variant, DIST)
        assert rec.complete, rec.error
        out[variant] = variant_metrics(rec)
    return out


def test_the_nonlinearities_in_the_closed_loop(loop_metrics: dict[str, dict[str, float]]) -> None:
    linear, grc, backlash, both = (loop_metrics[v] for v in ("linear", "grc", "backlash", "both"))
    # the linear area recovers: frequency back to zero, the turbine carries the 0.2 pu load
    assert linear["final_d_omega"] < 1e-9 and linear["final_dP_m"] == pytest.approx(0.2, abs=1e-6)
    assert linear["s_sign_changes_per_s"] == 0.0
    # at 0.1 pu/min the turbine picks up 0.05 pu in 30 s: the dip is ten times the linear one, and it persists,
    # with u driven to its limit
    assert grc["nadir"] < 10 * linear["nadir"] and grc["final_d_omega"] > 0.1
    assert grc["final_dP_m"] < 0.2 * 30 / 120 * 1.01 and grc["max_abs_u"] == 1.0
    assert grc["u_total_variation"] > 100 * linear["u_total_variation"]
    # the backlash leaves the dip as it was but the frequency in a small limit cycle (hunting) about zero
    assert 1e-6 < backlash["late_amplitude"] < 1e-4 and backlash["late_sign_changes"] >= 2
    assert linear["late_amplitude"] < 1e-8
    assert backlash["nadir"] == pytest.approx(linear["nadir"], rel=0.01)
    assert both["nadir"] == pytest.approx(grc["nadir"], rel=0.01)


@pytest.mark.parametrize("name", ["step_load_linear", "step_load"])
def test_design_scenario_on_the_plant_fmu(name: str) -> None:
    """designs/examples/load_frequency_area/: the same loop as a design scenario with [plant] fmu (the load from
    t = 0 as the FMU's start value), what `fsmc-harness run-design` runs: linear, the frequency returns to zero and
    the turbine carries the load; both nonlinearities on, it does not within the 30 s."""
    scenario = load_design_scenario(ROOT / "designs" / "examples" / "load_frequency_area" / f"{name}.toml")
    rec = run_design_scenario(scenario, DIST)
    assert rec.complete, rec.error
    d_omega, dP_m = rec.columns["x[1]"][rec.rows - 1], rec.columns["x[2]"][rec.rows - 1]  # the FMI names
    if name == "step_load_linear":
        assert abs(d_omega) < 1e-9 and dP_m == pytest.approx(0.2, abs=1e-6)
    else:
        assert d_omega < -0.1 and dP_m < 0.06
