"""The native batch runner against the Python master: traces bit for bit, metrics, bad parameter sets, threads."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from harness.simulation.excavator import ClosedLoop
from harness.analysis.metrics import compute_metrics
from harness.simulation.native import METRICS, library, native_system, run_batch
from harness.simulation.native_plan import build_plan
from harness.inputs.scenarios import PAPER_SCENARIOS, load_scenario
from harness.simulation.excavator import CONTROLLER, scenario_signals

from fmu_helpers import shortened

B_HAT = 206294.3672391279
LAWS = {"literal": {}, "boundary_layer": {"phi_bl": 50.0, "sigma_phi": 50 * B_HAT}}
#: u_hf_power_fraction is computed in C by direct DFT + Parseval, not by numpy's FFT: equal to rounding only.
HF_ABS_TOLERANCE = 1e-12


@pytest.fixture(scope="module")
def loop():
    with ClosedLoop() as closed_loop:
        yield closed_loop


@pytest.mark.parametrize("law", sorted(LAWS))
@pytest.mark.parametrize("controller", ["smc", "fsmc"])
@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_native_reproduces_python_master_bit_for_bit(loop, name, controller, law):
    """Traces bit for bit and the same metrics; free_motion_fine for 1 s (fmu_helpers.shortened: it has settled
    by then, which is asserted)."""
    scenario = shortened(load_scenario(name))
    reference = loop.run(scenario, controller, {}, LAWS[law])
    table = run_batch(scenario, controller, [{"controller": LAWS[law]}], traces=True)
    row = table.iloc[0]
    assert reference.complete and row["complete"] and row["error"] is None
    trace = row["trace"]
    assert list(trace.columns) == list(reference.frame.columns)
    assert trace.shape == reference.frame.shape
    for column in trace.columns:
        assert (trace[column].to_numpy() == reference.frame[column].to_numpy()).all(), column
    expected = compute_metrics(reference.frame)
    assert expected["settling_time"] < scenario.duration or name != "free_motion_fine", "the shortened run must settle"
    for metric in METRICS:
        if metric == "u_hf_power_fraction":
            assert abs(row[metric] - expected[metric]) <= HF_ABS_TOLERANCE
        else:
            assert row[metric] == expected[metric], metric  # the same double (inf == inf included)


def test_bad_parameter_sets_fail_their_own_run_only():
    scenario = load_scenario("free_motion")
    sets = [{}, {"plant": {"M": -1.0}}, {"plant": {"nope": 1.0}}, {"controller": {"fuzzy_mode": 1.5}},
            {"plant": {"x0": float("nan")}}, {}]
    table = run_batch(scenario, "fsmc", sets)
    assert table["complete"].tolist() == [True, False, False, False, False, True]
    assert table.loc[1, "error"].startswith("hydraulic_axis.fmu rejected M = -1.0: [Error]")
    assert "out of range" in table.loc[1, "error"]  # the FMU's own message
    assert table.loc[2, "error"].startswith("unknown variable 'nope' of hydraulic_axis.fmu")
    assert "not a valid Integer" in table.loc[3, "error"]
    assert "not finite" in table.loc[4, "error"]
    assert table.loc[1:4, "status"].eq("rejected").all()
    assert table.loc[1:4, list(METRICS)].isna().all().all()
    good = table.loc[[0, 5], list(METRICS)].to_numpy()
    assert (good[0] == good[1]).all() and np.isfinite(good[0, 1:5]).all()


def test_failing_call_mid_batch_reports_fmu_message_and_batch_goes_on():
    """A plan whose controller GET names a value reference the FMU does not have: every run fails at t = 0 with
    the FMU's message, and the batch still returns one row per run."""
    native = native_system()
    scenario = load_scenario("free_motion")
    from harness.simulation import native as module

    plan = build_plan(native.system, native.vrs(), scenario.times(), scenario_signals(scenario),
                      scenario.plant_step, {CONTROLLER: scenario.controller_period})
    get_controller = [i for i, label in enumerate(plan.action_label)
                      if label == "fmi2GetReal" and plan.actions[i, 1] == 1][0]
    plan.action_vr[plan.actions[get_controller, 4]] = 9999
    starts = [module.excavator_starts(scenario, "fsmc", {})] * 2
    out = module._call(plan, native, starts, [])
    assert out["status"].tolist() == [1, 1] and out["recorded"].tolist() == [0, 0]
    for message in out["errors"]:
        assert message.startswith("fsmc.fmu: fmi2GetReal failed at t = 0.0\n  [Error] fmi2GetReal")
        assert "9999" in message


def test_threads_give_the_same_rows():
    scenario = load_scenario("free_motion_10ms")
    sets = [{"plant": {"M": m}, "controller": LAWS["boundary_layer"]} for m in (800.0, 1000.0, 1200.0, 1400.0)]
    one = run_batch(scenario, "smc", sets, jobs=1)
    two = run_batch(scenario, "smc", sets, jobs=2)
    assert one.drop(columns="error").equals(two.drop(columns="error"))
    assert len(set(one["iae"])) == 4  # the parameter sets made a difference


@pytest.mark.parametrize("n", [1, 7, 8, 9, 127, 128, 129, 1000, 2001, 8193, 10001, 20001])
def test_runner_sums_like_numpy(n):
    fn = library().runner_np_sum
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_void_p, ctypes.c_size_t]
    values = np.random.default_rng(n).standard_normal(n) * np.exp(np.random.default_rng(n + 1).uniform(-20, 20, n))
    assert fn(values.ctypes.data, n) == np.sum(values)


def test_unknown_component_fails_its_run_only():
    table = run_batch(load_scenario("free_motion_10ms"), "smc", [{"pump": {"q": 1.0}}, {}])
    assert table["complete"].tolist() == [False, True]
    assert "unknown component(s) pump" in table.loc[0, "error"]


def test_native_runs_a_design_system_bit_for_bit():
    """The plan comes from any System: the excavator design's loop (vector ports, controller every 10 steps)."""
    from pathlib import Path

    from harness.design.scenario import design_system, load_design_scenario, run_design_scenario
    from harness.simulation.native import NativeSystem, with_exogenous

    dist = Path(__file__).resolve().parents[1] / "dist"
    scenario = load_design_scenario("excavator_linear_step")
    recording = run_design_scenario(scenario, dist)
    run = scenario.raw.scenario
    system = design_system(scenario.design, run.plant_step, run.controller_period)
    times = scenario.times()
    signals = scenario.signals(times)
    native = NativeSystem(system, dist)
    try:
        out = native.run(times, signals, [with_exogenous(system, signals, scenario.start_values())], system.step,
                         traces=[0])
    finally:
        native.close()
    assert recording.complete and out["status"].tolist() == [0]
    assert out["recorded"][0] == recording.rows == len(times)
    for i, name in enumerate(out["columns"]):
        assert (out["traces"][0][:, i] == recording.columns[name]).all(), name
