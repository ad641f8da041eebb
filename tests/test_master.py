"""The generic master (harness.simulation.master): order of calls, hold behaviour, rates, set-when-changed and
failures, against tiny hand-checked cases with fake FMUs; and the excavator ClosedLoop on the real FMUs.

The fakes expose what the master uses (raw FMI entry points taking ctypes arrays, vr(), handle, error(),
initialize(), reset()), so the tests check the master itself, not the models.
"""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from harness.errors import InputError
from harness.simulation.excavator import SYSTEM, ClosedLoop
from harness.inputs.scenarios import load_scenario
from harness.simulation.master import Master
from harness.simulation.system import Column, Component, Connection, Input, Port, System


class FakeFmu:
    """Variables in a dict; fmi2DoStep calls step(values, t, h); every FMI call is logged."""

    def __init__(self, names: tuple[str, ...], step, outputs, start: dict | None = None) -> None:
        self.names = names
        self.values = {n: 0.0 for n in names}
        self.start = dict(start or {})
        self.step, self.outputs, self.log, self.initialized = step, outputs, [], []
        self.handle = object()

    def vr(self, name: str) -> int:
        if name not in self.names:
            raise InputError(f"unknown variable '{name}'")
        return self.names.index(name)

    def error(self, what: str) -> Exception:
        return RuntimeError(what)

    def initialize(self, start_values, start_time: float = 0.0) -> None:
        self.values = {n: 0.0 for n in self.names}
        self.values.update(self.start)
        self.values.update(start_values)
        self.initialized.append(dict(start_values))
        self.log.clear()

    def reset(self) -> None:
        self.log.append(("reset",))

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


PLANT_OUT = ("x", "v", "a", "p_L")


def integrator_plant(x0: float = 1.0) -> FakeFmu:
    """x[k+1] = x[k] + h*u[k]; v = u; a = 0; p_L = F_ext."""
    def step(vals, t, h):
        vals["x"] += h * vals["u"]

    def outputs(vals):
        vals["v"], vals["a"], vals["p_L"] = vals["u"], 0.0, vals["F_ext"]

    return FakeFmu(("u", "F_ext") + PLANT_OUT, step, outputs, start={"x": x0})


def proportional_controller() -> FakeFmu:
    """u = x_ref - x; u_eq = x; u_sw = x_ref; u_fuzzy = number of doSteps so far; s = v."""
    def step(vals, t, h):
        vals["steps"] += 1

    def outputs(vals):
        vals["u"], vals["u_eq"], vals["u_sw"] = vals["x_ref"] - vals["x"], vals["x"], vals["x_ref"]
        vals["u_fuzzy"], vals["s"] = vals["steps"], vals["v"]

    names = ("x_ref", "v_ref", "a_ref", "x", "v", "a", "u", "u_eq", "u_sw", "u_fuzzy", "s", "steps")
    return FakeFmu(names, step, outputs)


def run_fake(ratio: int, n_steps: int = 4, h: float = 0.5, f_ext=None, plant=None):
    """The excavator wiring on the fakes: x_ref = 0, F_ext = 10 k (default), controller every `ratio` steps."""
    master = Master(SYSTEM, {"plant": plant or integrator_plant(), "controller": proportional_controller()})
    times = np.arange(n_steps + 1) * h
    zeros = np.zeros_like(times)
    signals = {"x_ref": zeros, "v_ref": zeros, "a_ref": zeros,
               "F_ext": np.arange(len(times)) * 10.0 if f_ext is None else f_ext}
    recording = master.run(times, signals, step=h, periods={"controller": ratio * h})
    return master, recording


def test_loop_order_and_values_every_step() -> None:
    """h = 0.5, x0 = 1, x_ref = 0, u = -x: x = 1, 0.5, 0.25, 0.125, 0.0625 (explicit Euler by hand)."""
    master, rec = run_fake(ratio=1)
    plant, controller = master.fmus["plant"], master.fmus["controller"]
    assert rec.complete and rec.rows == 5
    np.testing.assert_array_equal(rec.columns["x"], [1.0, 0.5, 0.25, 0.125, 0.0625])
    np.testing.assert_array_equal(rec.columns["u"], [-1.0, -0.5, -0.25, -0.125, -0.0625])
    np.testing.assert_array_equal(rec.columns["p_L"], [0.0, 10.0, 20.0, 30.0, 40.0])  # p_L = F_ext(t_k), set first
    np.testing.assert_array_equal(rec.columns["time"], [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_array_equal(rec.columns["F_ext"], [0.0, 10.0, 20.0, 30.0, 40.0])
    # one communication point: plant set F_ext, plant get, controller set/get/step, plant set u, plant step
    assert [entry[0] for entry in plant.log[:4]] == ["set", "get", "set", "step"]
    assert plant.log[0][1] == (("F_ext", 0.0),) and plant.log[2][1] == (("u", -1.0),)
    assert plant.log[1][1] == PLANT_OUT
    assert [e[0] for e in controller.log[:3]] == ["set", "get", "step"]
    assert [name for name, _ in controller.log[0][1]] == ["x_ref", "v_ref", "a_ref", "x", "v", "a"]
    assert ("step", 0.0, 0.5) in controller.log and ("step", 1.5, 0.5) in controller.log
    assert ("step", 2.0, 0.5) not in plant.log  # no step after the last point
    assert ("step", 2.0, 0.5) not in controller.log
    # exogenous inputs start at their t_0 values, after the component's start values
    assert plant.initialized == [{"F_ext": 0.0}]
    assert controller.initialized == [{"x_ref": 0.0, "v_ref": 0.0, "a_ref": 0.0}]


def test_controller_output_held_between_samples() -> None:
    """ratio 2: u is computed at k = 0, 2, 4 and held: x = 1, 0.5, 0, 0, 0; the plant's u is set only then."""
    master, rec = run_fake(ratio=2)
    assert rec.complete
    np.testing.assert_array_equal(rec.columns["x"], [1.0, 0.5, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(rec.columns["u"], [-1.0, -1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(rec.columns["u_fuzzy"], [0, 0, 1, 1, 2])  # doSteps before each sample's outputs
    steps = [e for e in master.fmus["controller"].log if e[0] == "step"]
    assert steps == [("step", 0.0, 1.0), ("step", 1.0, 1.0)]
    u_sets = [e for e in master.fmus["plant"].log if e[0] == "set" and e[1][0][0] == "u"]
    assert len(u_sets) == 3


def test_exogenous_input_set_only_when_it_changes() -> None:
    """F_ext = 0, 0, 5, 5, 5: the plant's F_ext is set at k = 0 and k = 2 only (and is its start value)."""
    master, rec = run_fake(ratio=1, f_ext=np.array([0.0, 0.0, 5.0, 5.0, 5.0]))
    sets = [e[1] for e in master.fmus["plant"].log if e[0] == "set" and e[1][0][0] == "F_ext"]
    assert sets == [(("F_ext", 0.0),), (("F_ext", 5.0),)]
    np.testing.assert_array_equal(rec.columns["p_L"], [0.0, 0.0, 5.0, 5.0, 5.0])


def failing(fmu: FakeFmu, function: str, at_call: int) -> FakeFmu:
    """Make the at_call-th call of `function` return fmi2Error."""
    original, calls = fmu.raw, {"n": 0}

    def raw(name: str):
        fn = original(name)
        if name != function:
            return fn

        def wrapped(*args):
            calls["n"] += 1
            return 3 if calls["n"] == at_call else fn(*args)
        return wrapped

    fmu.raw = raw
    return fmu


def test_failing_plant_step_stops_and_reports_rows() -> None:
    """A plant doStep that fails at the third point: the rows up to and including that point, and the error."""
    _, rec = run_fake(ratio=1, plant=failing(integrator_plant(), "fmi2DoStep", 3))
    assert rec.rows == 3 and not rec.complete and "fmi2DoStep failed at t = 1.0" in rec.error
    assert all(len(column) == 3 for column in rec.columns.values())
    np.testing.assert_array_equal(rec.columns["x"], [1.0, 0.5, 0.25])


def test_failing_controller_call_drops_the_point() -> None:
    """The controller's second fmi2GetReal fails (at t_1): only t_0 is recorded."""
    master = Master(SYSTEM, {"plant": integrator_plant(),
                             "controller": failing(proportional_controller(), "fmi2GetReal", 2)})
    times = np.arange(5) * 0.5
    zeros = np.zeros_like(times)
    rec = master.run(times, {"x_ref": zeros, "v_ref": zeros, "a_ref": zeros, "F_ext": zeros}, step=0.5)
    assert rec.rows == 1 and "fmi2GetReal failed at t = 0.5" in rec.error


def test_bad_signals_and_periods_are_input_errors() -> None:
    master = Master(SYSTEM, {"plant": integrator_plant(), "controller": proportional_controller()})
    times = np.arange(3) * 0.5
    zeros = np.zeros_like(times)
    good = {"x_ref": zeros, "v_ref": zeros, "a_ref": zeros, "F_ext": zeros}
    with pytest.raises(InputError, match="missing: F_ext"):
        master.run(times, {k: v for k, v in good.items() if k != "F_ext"})
    with pytest.raises(InputError, match="unknown: w"):
        master.run(times, {**good, "w": zeros})
    with pytest.raises(InputError, match="signal x_ref has shape"):
        master.run(times, {**good, "x_ref": zeros[:2]})
    with pytest.raises(InputError, match="not an integer multiple"):
        master.run(times, good, step=0.5, periods={"controller": 0.75})
    with pytest.raises(InputError, match="no component 'pump'"):
        master.run(times, good, start_values={"pump": {}})


def test_unknown_variable_in_the_wiring_is_an_input_error() -> None:
    system = dataclasses.replace(SYSTEM, connections=(Connection(Port("plant", "q"), Port("controller", "x")),
                                                      *SYSTEM.connections[1:]))
    with pytest.raises(InputError, match="unknown variable 'q'"):
        Master(system, {"plant": integrator_plant(), "controller": proportional_controller()})


def three_rate_system() -> System:
    """A sensor (ratio 1) -> a controller (ratio 3) -> an actuator (ratio 2) -> back to the sensor."""
    return System(
        name="three_rates", step=1.0,
        components=(Component("sensor", "s.fmu", 1), Component("ctrl", "c.fmu", 3), Component("act", "a.fmu", 2)),
        connections=(Connection(Port("sensor", "y"), Port("ctrl", "y")),
                     Connection(Port("ctrl", "u"), Port("act", "u")),
                     Connection(Port("act", "f"), Port("sensor", "f"))),
        inputs=(Input("r", Port("ctrl", "r")),),
        columns=(Column("time", "time", "s"), Column("y", "sensor.y"), Column("u", "ctrl.u"), Column("f", "act.f")))


def test_three_components_at_three_rates() -> None:
    """sensor: y = f (no state); ctrl: u = r + y, sampled every 3 steps; act: f = u, sampled every 2 steps.
    Each component reads the latest values at its own points only; late inputs (the sensor's f from the
    actuator, later in the order) are set when their source was due since the consumer's previous point."""
    def passthrough(src: str, dst: str):
        def outputs(vals):
            vals[dst] = vals[src]
        return outputs

    sensor = FakeFmu(("f", "y"), lambda v, t, h: None, passthrough("f", "y"))
    ctrl = FakeFmu(("r", "y", "u"), lambda v, t, h: None, lambda v: v.__setitem__("u", v["r"] + v["y"]))
    act = FakeFmu(("u", "f"), lambda v, t, h: None, passthrough("u", "f"))
    master = Master(three_rate_system(), {"sensor": sensor, "ctrl": ctrl, "act": act})
    times = np.arange(8.0)
    rec = master.run(times, {"r": times + 1.0})  # r = 1, 2, ..., 8
    # k:        0  1  2  3  4  5  6  7
    # ctrl due: k = 0, 3, 6; act due: k = 0, 2, 4, 6; sensor every k (its f arrives from act, late)
    # k=0: y=0 (f not yet set), u = 1 + 0 = 1, act f = 1 -> sensor f = 1 (late, after reading y)
    # k=1: y=1; k=2: act reads u=1 -> f = 1; k=3: y=1, u = 4 + 1 = 5; k=4: act f = 5 -> sensor; k=5: y=5
    # k=6: y=5, u = 7 + 5 = 12, f = 12; k=7: y = 12
    np.testing.assert_array_equal(rec.columns["y"], [0, 1, 1, 1, 1, 5, 5, 12])
    np.testing.assert_array_equal(rec.columns["u"], [1, 1, 1, 5, 5, 5, 12, 12])
    np.testing.assert_array_equal(rec.columns["f"], [1, 1, 1, 1, 5, 5, 12, 12])
    assert [e for e in ctrl.log if e[0] == "step"] == [("step", 0.0, 3.0), ("step", 3.0, 3.0), ("step", 6.0, 3.0)]
    assert [e for e in act.log if e[0] == "step"] == [("step", t, 2.0) for t in (0.0, 2.0, 4.0, 6.0)]
    # the sensor's late input f is set at k = 0, 2, 4, 6 (act due then), each time after its outputs were read
    f_sets = [i for i, e in enumerate(sensor.log) if e[0] == "set"]
    assert len(f_sets) == 4 and all(sensor.log[i - 1][0] == "get" for i in f_sets)


def test_order_against_direct_feedthrough() -> None:
    """An order that sets an input after reading an output that depends on it directly is refused."""
    system = dataclasses.replace(SYSTEM, components=SYSTEM.components[::-1])  # controller before plant
    controller = proportional_controller()
    variables = {n: SimpleNamespace(name=n) for n in controller.names}
    controller.model_description = SimpleNamespace(outputs=[
        SimpleNamespace(variable=variables["u"], dependencies=[variables["x"]])])
    with pytest.raises(InputError, match="sets controller.x after reading controller.u, which depends on it"):
        Master(system, {"plant": integrator_plant(), "controller": controller})
    controller.model_description.outputs[0].dependencies = []  # no feedthrough: the order is fine
    Master(system, {"plant": integrator_plant(), "controller": controller})


def test_reset_between_runs() -> None:
    master, first = run_fake(ratio=1)
    second = master.run(np.arange(5) * 0.5, {"x_ref": np.zeros(5), "v_ref": np.zeros(5), "a_ref": np.zeros(5),
                                             "F_ext": np.arange(5) * 10.0}, step=0.5)
    for name in first.columns:
        np.testing.assert_array_equal(first.columns[name], second.columns[name])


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
