"""The master loop's order and hold behaviour, against a tiny hand-checked case with fake FMUs.

The fakes expose what ClosedLoop._loop uses (raw FMI entry points taking ctypes arrays, vr(), component,
error()), so the test checks the loop itself, not the models.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.master import CONTROLLER_IN, CONTROLLER_OUT, PLANT_OUT, ClosedLoop
from harness.scenarios import load_scenario


class FakeFmu:
    """Variables in a dict; fmi2DoStep calls step(values, t, h); every call is logged."""

    def __init__(self, names: tuple[str, ...], step, outputs) -> None:
        self.names = names
        self.values = {n: 0.0 for n in names}
        self.step, self.outputs, self.log = step, outputs, []
        self.component = self.handle = object()

    def vr(self, name: str) -> int:
        return self.names.index(name)

    def error(self, what: str) -> Exception:
        return RuntimeError(what)

    def fast(self, function: str):
        """Like Fmu.fast: the arguments come as ctypes objects (sizes and times have .value)."""
        inner = self.raw(function)

        def call(*args):
            return inner(*(getattr(a, "value", a) if not hasattr(a, "_length_") else a for a in args))
        return call

    def raw(self, function: str):
        def get_real(c, vrs, n, out):
            self.outputs(self.values)
            for i in range(n):
                out[i] = self.values[self.names[vrs[i]]]
            self.log.append(("get", tuple(self.names[vrs[i]] for i in range(n))))
            return 0

        def set_real(c, vrs, n, vals):
            for i in range(n):
                self.values[self.names[vrs[i]]] = vals[i]
            self.log.append(("set", tuple((self.names[vrs[i]], vals[i]) for i in range(n))))
            return 0

        def do_step(c, t, h, flag):
            self.log.append(("step", round(t, 12), round(h, 12)))
            self.step(self.values, t, h)
            return 0

        return {"fmi2GetReal": get_real, "fmi2SetReal": set_real, "fmi2DoStep": do_step}[function]


def integrator_plant() -> FakeFmu:
    """x[k+1] = x[k] + h*u[k]; v = u; a = 0; p_L = F_ext."""
    def step(vals, t, h):
        vals["x"] += h * vals["u"]

    def outputs(vals):
        vals["v"], vals["a"], vals["p_L"] = vals["u"], 0.0, vals["F_ext"]

    return FakeFmu(("u", "F_ext") + PLANT_OUT, step, outputs)


def proportional_controller() -> FakeFmu:
    """u = x_ref - x; u_eq = x; u_sw = x_ref; u_fuzzy = number of doSteps so far; s = v."""
    def step(vals, t, h):
        vals["steps"] += 1

    def outputs(vals):
        vals["u"], vals["u_eq"], vals["u_sw"] = vals["x_ref"] - vals["x"], vals["x"], vals["x_ref"]
        vals["u_fuzzy"], vals["s"] = vals["steps"], vals["v"]

    fake = FakeFmu(tuple(dict.fromkeys(CONTROLLER_IN + CONTROLLER_OUT + ("steps",))), step, outputs)
    return fake


def run_fake(ratio: int, n_steps: int = 4, h: float = 0.5):
    scenario = dataclasses.replace(load_scenario("free_motion"), duration=n_steps * h, plant_step=h,
                                   controller_period=ratio * h)
    loop = ClosedLoop.__new__(ClosedLoop)
    loop.plant, loop.controller = integrator_plant(), proportional_controller()
    loop.plant.values["x"] = 1.0
    times = scenario.times()
    x_ref = np.full(len(times), 0.0)
    reference = np.column_stack([x_ref, np.zeros_like(x_ref), np.zeros_like(x_ref)])
    f_ext = np.arange(len(times), dtype=float) * 10.0
    plant_rows = np.full((len(times), len(PLANT_OUT)), np.nan)
    ctrl_rows = np.full((len(times), len(CONTROLLER_OUT)), np.nan)
    recorded, error = loop._loop(scenario, times, reference, f_ext, plant_rows, ctrl_rows)
    return loop, recorded, error, plant_rows, ctrl_rows


def test_loop_order_and_values_every_step() -> None:
    """h = 0.5, x0 = 1, x_ref = 0, u = -x: x = 1, 0.5, 0.25, 0.125, 0.0625 (explicit Euler by hand)."""
    loop, recorded, error, plant_rows, ctrl_rows = run_fake(ratio=1)
    assert error is None and recorded == 5
    np.testing.assert_array_equal(plant_rows[:, 0], [1.0, 0.5, 0.25, 0.125, 0.0625])
    np.testing.assert_array_equal(ctrl_rows[:, 0], [-1.0, -0.5, -0.25, -0.125, -0.0625])
    np.testing.assert_array_equal(plant_rows[:, 3], [0.0, 10.0, 20.0, 30.0, 40.0])  # p_L = F_ext(t_k), set first
    # one communication point: plant set F_ext, plant get, controller set/get/step, plant set u, plant step
    kinds = [entry[0] for entry in loop.plant.log[:4]]
    assert kinds == ["set", "get", "set", "step"]
    assert loop.plant.log[0][1][0][0] == "F_ext" and loop.plant.log[2][1][0][0] == "u"
    assert [e[0] for e in loop.controller.log[:3]] == ["set", "get", "step"]
    assert ("step", 0.0, 0.5) in loop.controller.log and ("step", 1.5, 0.5) in loop.controller.log
    assert ("step", 2.0, 0.5) not in loop.plant.log  # no step after the last point


def test_controller_output_held_between_samples() -> None:
    """ratio 2: u is computed at k = 0, 2, 4 and held: x = 1, 0.5, 0, 0, 0."""
    loop, recorded, error, plant_rows, ctrl_rows = run_fake(ratio=2)
    assert error is None
    np.testing.assert_array_equal(plant_rows[:, 0], [1.0, 0.5, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(ctrl_rows[:, 0], [-1.0, -1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(ctrl_rows[:, 3], [0, 0, 1, 1, 2])  # doSteps before each sample's outputs
    steps = [e for e in loop.controller.log if e[0] == "step"]
    assert steps == [("step", 0.0, 1.0), ("step", 1.0, 1.0)]


def test_failing_call_stops_and_reports_rows() -> None:
    """A plant doStep that fails at the third point returns the rows recorded so far and the error."""
    loop, *_ = run_fake(ratio=1)
    plant = integrator_plant()
    calls = {"n": 0}
    original = plant.raw

    def raw(function: str):
        fn = original(function)
        if function != "fmi2DoStep":
            return fn

        def failing(c, t, h, flag):
            calls["n"] += 1
            return 3 if calls["n"] == 3 else fn(c, t, h, flag)
        return failing

    plant.raw = raw
    loop.plant, loop.controller = plant, proportional_controller()
    plant.values["x"] = 1.0
    scenario = dataclasses.replace(load_scenario("free_motion"), duration=2.0, plant_step=0.5, controller_period=0.5)
    times = scenario.times()
    rows_p, rows_c = np.full((5, 4), np.nan), np.full((5, 5), np.nan)
    recorded, error = loop._loop(scenario, times, np.zeros((5, 3)), np.zeros(5), rows_p, rows_c)
    assert recorded == 3 and "fmi2DoStep failed at t = 1.0" in error
    assert np.isnan(rows_p[3:]).all()


@pytest.mark.parametrize("controller", ["smc", "fsmc"])
def test_real_fmus_short_run_is_consistent(controller: str) -> None:
    """With the real FMUs: the first row is the initial state, u is the controller's formula output, rows are
    complete and finite, and running twice (fmi2Reset in between) gives identical results."""
    scenario = dataclasses.replace(load_scenario("free_motion"), duration=0.05)
    with ClosedLoop() as loop:
        first = loop.run(scenario, controller)
        second = loop.run(scenario, controller)
    frame = first.frame
    assert first.complete and len(frame) == 51
    assert frame["x"].iloc[0] == 0.144 and frame["v"].iloc[0] == 0.0
    assert np.isfinite(frame.drop(columns=["time"]).to_numpy()).all()
    np.testing.assert_allclose(frame["u"], np.clip(frame["u_eq"] + frame["u_sw"] + frame["u_fuzzy"], -10, 10),
                               rtol=0, atol=1e-15)
    assert (frame.to_numpy() == second.frame.to_numpy()).all()
    assert frame.attrs["units"]["p_L"] == "Pa"
