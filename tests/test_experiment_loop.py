"""The Section III-D loop with sensing (system excavator_axis_sensed: plant -> axis_sensors -> fsmc).

* At its defaults (ideal sensor, no delay) and with an ideal valve (valve_wn = 0), the sensed loop reproduces the
  two-FMU loop bit for bit, on a 1 ms and a 10 ms scenario, both controllers, literal and boundary layer;
* the experiment scenarios run, and their sensing does what the scenario says (quantized x, one sample of delay).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.simulation.excavator import ClosedLoop
from harness.inputs.parameter_sets import load_parameter_sets
from harness.inputs.scenarios import EXPERIMENT_SCENARIOS, load_scenario

SETS = {name: s.controller for name, s in load_parameter_sets().items()}


@pytest.fixture(scope="module")
def loop():
    with ClosedLoop() as closed:
        yield closed


@pytest.mark.parametrize("variant", sorted(SETS))
@pytest.mark.parametrize("controller", ["smc", "fsmc"])
@pytest.mark.parametrize("name", ["free_motion", "digging_10ms"])
def test_ideal_sensing_is_bit_for_bit(loop, name: str, controller: str, variant: str) -> None:
    plain = load_scenario(name)
    sensed = dataclasses.replace(plain, system="excavator_axis_sensed")
    a = loop.run(plain, controller, controller_params=SETS[variant])
    b = loop.run(sensed, controller, controller_params=SETS[variant])
    assert a.complete and b.complete
    for column in a.frame.columns:
        np.testing.assert_array_equal(a.frame[column].to_numpy().view(np.uint64),
                                      b.frame[column].to_numpy().view(np.uint64), err_msg=column)
    samples = slice(None, None, plain.ratio)  # the sensors sample with the controller
    np.testing.assert_array_equal(b.frame["x_meas"].to_numpy()[samples], b.frame["x"].to_numpy()[samples])


@pytest.mark.parametrize("name", EXPERIMENT_SCENARIOS)
def test_experiment_scenarios_sense_as_stated(loop, name: str) -> None:
    scenario = load_scenario(name)
    result = loop.run(scenario, "fsmc", controller_params=SETS["boundary_layer"])
    assert result.complete, result.error
    frame = result.frame
    q = scenario.sensors["x_resolution"]
    ratio = scenario.ratio
    sampled = frame.iloc[::ratio]
    # x_meas is the previous sample's x quantized to the resolution (delay_samples = 1; the first repeats itself)
    expected = np.round(sampled["x"].to_numpy() / q) * q
    np.testing.assert_allclose(sampled["x_meas"].to_numpy()[1:], expected[:-1], rtol=0, atol=1e-15)
    assert sampled["x_meas"].iloc[0] == expected[0]
    assert np.abs(frame["x"] - frame["x_ref"]).iloc[-201:-1].max() < 0.01  # settled before the last edge
