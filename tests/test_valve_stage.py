"""The optional servo-valve stage of hydraulic_axis: with valve_wn = 0 (the default) the plant is the model as it
was before the stage existed (traces recorded then, tests/plant_traces.py), to within plant_traces.ULPS = 4 ulp of
each output's largest magnitude; with valve_wn > 0 the spool follows the analytic second-order step response, stops
at the valve's range and converges to the ideal valve as valve_wn grows. The closed loop through axis_sensors at its
defaults is the recorded loop, to the same tolerance.

The reference (tests/reference/plant_traces.json, `recorded_with`) was made with gcc 12.2.0 (Debian
12.2.0-14+deb12u1, as `cc`, -std=c99 -O2) and glibc 2.36 (Debian GLIBC 2.36-9+deb12u15, whose libm gives sqrt,
tanh, exp) on Linux x86_64; another compiler or libm may move the last bits, and a failure message names both."""
from __future__ import annotations

import json
import math
import re
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

import plant_traces
from fmu_helpers import FMUInstance, unzip_dir


@pytest.fixture(scope="module")
def recorded() -> dict:
    return json.loads(plant_traces.REFERENCE.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def current() -> dict:
    return plant_traces.cases()


def assert_matches_recording(rows: plant_traces.Rows, recorded: dict, case: str) -> None:
    """rows equal the recorded case to within plant_traces.ULPS ulp of each output's largest |value|; the message
    names the worst value of each output and both toolchains (the recording's and this machine's)."""
    reference = plant_traces.decode(recorded["cases"][case]["values"])
    assert len(rows) == len(reference) == recorded["cases"][case]["rows"]
    worst = plant_traces.differences(rows, reference)
    report = ", ".join(f"{name} {ulps:.3g} ulp at row {k} ({value!r} vs {ref!r})" for ulps, k, name, value, ref in worst)
    assert all(ulps <= plant_traces.ULPS for ulps, *_ in worst), (
        f"{case}: beyond {plant_traces.ULPS} ulp: {report}\nrecorded with {recorded['recorded_with']}\n"
        f"this machine: {plant_traces.toolchain()}")
    exact = plant_traces.digest(rows) == recorded["cases"][case]["sha256"]
    print(f"{case}: bit for bit" if exact else f"{case}: within {plant_traces.ULPS} ulp ({report})")


@pytest.mark.parametrize("case", ["open_loop_chattering_1ms", "open_loop_end_stop_1ms", "free_motion_fsmc_1ms",
                                  "free_motion_smc_10ms"])
def test_default_plant_is_the_recorded_model(recorded: dict, current: dict, case: str) -> None:
    """Every row of every output within 4 ulp of the output's largest magnitude in the recorded case (gcc 12.2.0,
    glibc 2.36: see the module's docstring)."""
    assert recorded["ulps"] == plant_traces.ULPS
    assert_matches_recording(current[case], recorded, case)


def test_recording_names_its_toolchain(recorded: dict) -> None:
    """The reference says what it was made with: the compiler's and the C library's version lines, the flags."""
    made_with = recorded["recorded_with"]
    assert made_with["compiler"].startswith("cc (Debian 12.2.0") and made_with["compiler"].endswith(" 12.2.0"), (
        f"{made_with}: a new recording names another toolchain; say so in this module's docstring")
    assert "GLIBC 2.36" in made_with["libc_and_libm"] and made_with["cflags"].startswith("-std=c99 -O2"), (
        f"{made_with}: a new recording names another toolchain; say so in this module's docstring")


# ------------------------------------------------------------------------------------------------ the spool stage

H = 1e-3


def spool_run(params: dict, u: list[float], h: float = H) -> np.ndarray:
    """x_spool after each step of a plant with the valve stage under the voltage sequence u."""
    out = []
    with FMUInstance("hydraulic_axis") as plant:
        plant.initialize(params)
        assert plant.get("x_spool") == 0.0  # centred and at rest
        for uk in u:
            plant.set(u=uk)
            plant.do_step(h)
            out.append(plant.get("x_spool"))
        assert not plant.errors(), plant.errors()
    return np.array(out)


def second_order_step(t: np.ndarray, wn: float, zeta: float) -> np.ndarray:
    """Unit step response from rest of x'' = wn^2 (1 - x) - 2 zeta wn x' (under- or overdamped)."""
    if zeta < 1:
        wd = wn * math.sqrt(1 - zeta ** 2)
        return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    s1, s2 = -wn * (zeta - math.sqrt(zeta ** 2 - 1)), -wn * (zeta + math.sqrt(zeta ** 2 - 1))
    return 1 - (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1)


@pytest.mark.parametrize("wn, zeta", [(250.0, 0.7), (600.0, 0.3), (150.0, 2.0)])
def test_spool_step_response_is_the_analytic_second_order_one(wn: float, zeta: float) -> None:
    """u = 3 V from t = 0 with valve_u_rated = 10 V: x_spool(t) = 0.3 (1 - e^(-zeta wn t)(cos wd t + ...))."""
    steps = 150
    x_s = spool_run({"valve_wn": wn, "valve_zeta": zeta}, [3.0] * steps)
    t = H * np.arange(1, steps + 1)
    expected = 0.3 * second_order_step(t, wn, zeta)
    err = np.abs(x_s - expected).max()
    assert err < 1e-8, err
    print(f"spool step wn = {wn}, zeta = {zeta}: max |x_spool - analytic| = {err:.2e}")


def test_spool_stops_at_the_valve_range_and_leaves_it() -> None:
    """A command beyond the range holds the spool at exactly +-1; an overshoot (zeta = 0.2 towards 0.9) is cut at 1
    and the spool then settles at the command."""
    x_s = spool_run({"valve_wn": 300.0, "valve_zeta": 0.7, "valve_u_rated": 5.0}, [10.0] * 100 + [-10.0] * 100)
    assert x_s.max() == 1.0 and x_s.min() == -1.0
    assert (x_s[60:100] == 1.0).all() and (x_s[160:] == -1.0).all()
    x_s = spool_run({"valve_wn": 300.0, "valve_zeta": 0.2}, [9.0] * 300)
    unlimited = 0.9 * second_order_step(H * np.arange(1, 301), 300.0, 0.2)
    assert unlimited.max() > 1.3  # the overshoot the stop cuts
    assert x_s.max() <= 1.0 and x_s.max() > 0.99
    assert np.abs(x_s[:5] - unlimited[:5]).max() < 1e-8  # identical until the stop
    assert abs(x_s[-1] - 0.9) < 1e-3


def test_ideal_valve_reports_the_command_as_spool_position() -> None:
    with FMUInstance("hydraulic_axis") as plant:
        plant.initialize({})
        plant.set(u=-2.5)
        assert plant.get("x_spool") == -0.25


def test_fast_valve_converges_to_the_ideal_valve() -> None:
    """Open loop under the chattering voltage of the recorded case: the distance of x to the ideal valve's x falls
    about tenfold with each tenfold valve_wn (the spool's lag is about 2 zeta / valve_wn)."""
    def u(k: int) -> float:
        return 0.15 * math.sin(2 * math.pi * k * H) + 0.1 * (-1.0) ** k

    def f_ext(k: int) -> float:
        return 1500.0 + 1000.0 * math.sin(3 * k * H)

    ideal = np.array(plant_traces.open_loop(u, f_ext, 1000, H, {"x0": 0.2}))
    dist = [np.abs(np.array(plant_traces.open_loop(u, f_ext, 1000, H, {"x0": 0.2, "valve_wn": wn}))[:, 0]
                   - ideal[:, 0]).max() for wn in (1e3, 1e4, 1e5)]
    assert dist[0] > 1e-4 and dist[1] < 0.15 * dist[0] and dist[2] < 0.15 * dist[1], dist
    print("max |x - x_ideal| at valve_wn = 1e3, 1e4, 1e5 rad/s: " + ", ".join(f"{d:.2e} m" for d in dist))


def test_restored_spool_outside_the_range_is_rejected() -> None:
    with FMUInstance("hydraulic_axis") as plant:
        plant.initialize({"valve_wn": 200.0})
        plant.set(u=4.0)
        plant.do_step(H)
        state = plant.slave.getFMUstate()
        blob = bytearray(plant.slave.serializeFMUstate(state))
        plant.slave.freeFMUstate(state)
        header = (Path(unzip_dir("hydraulic_axis")) / "sources" / "model_vars.h").read_text(encoding="utf-8")
        index = int(re.search(r"\bR_x_spool = (\d+),", header).group(1))
        struct.pack_into("<d", blob, 96 + 8 * index, 1.5)
        blob[-4:] = struct.pack("<I", zlib.crc32(bytes(blob[:-4])))
        with pytest.raises(FMICallException):
            plant.slave.deSerializeFMUstate(bytes(blob))
        assert any("x_spool = 1.5 is outside the valve's range" in m.message for m in plant.errors())


@pytest.mark.parametrize("name, value", [("valve_wn", -1.0), ("valve_wn", 2e5), ("valve_zeta", 0.0),
                                         ("valve_zeta", 11.0), ("valve_u_rated", 0.0)])
def test_bad_valve_parameter_is_rejected(name: str, value: float) -> None:
    with FMUInstance("hydraulic_axis") as plant:
        plant.slave.setupExperiment(startTime=0.0)
        plant.slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            plant.set(**{name: value})
        assert any(f"{name} = " in m.message and "out of range" in m.message for m in plant.errors())


def test_state_with_the_spool_restores_bit_for_bit() -> None:
    """getFMUstate in the middle of a spool transient (and with the spool on its stop), serialize into a fresh
    instance: both continue exactly like the original."""
    params = {"valve_wn": 400.0, "valve_zeta": 0.5, "valve_u_rated": 4.0, "x0": 0.2}
    u = [3.0 * math.sin(0.05 * k) + 2.0 * (-1.0) ** (k // 7) for k in range(300)]

    def run_on(plant: FMUInstance, first: int) -> bytes:
        rows = []
        for uk in u[first:]:
            plant.set(u=uk)
            plant.do_step(H)
            rows.append(plant.get_many(("x", "v", "p_L", "x_spool")))
        return np.array(rows).tobytes()

    with FMUInstance("hydraulic_axis") as plant:
        plant.initialize(params)
        for uk in u[:100]:
            plant.set(u=uk)
            plant.do_step(H)
        state = plant.slave.getFMUstate()
        blob = plant.slave.serializeFMUstate(state)
        t_snap = plant.time
        first = run_on(plant, 100)
        assert np.abs(np.frombuffer(first).reshape(-1, 4)[:, 3]).max() == 1.0  # the stop is reached on the way
        plant.slave.setFMUstate(state)
        plant.slave.freeFMUstate(state)
        plant.time = t_snap
        assert run_on(plant, 100) == first
    with FMUInstance("hydraulic_axis", instance_name="fresh") as fresh:
        restored = fresh.slave.deSerializeFMUstate(blob)
        fresh.slave.setFMUstate(restored)
        fresh.slave.freeFMUstate(restored)
        fresh.time = t_snap
        assert run_on(fresh, 100) == first


@pytest.mark.parametrize("case, controller, steps, h", [("free_motion_fsmc_1ms", {"fuzzy_mode": 1}, 1500, 1e-3),
                                                        ("free_motion_smc_10ms", {"fuzzy_mode": 0}, 300, 1e-2)])
def test_loop_through_the_ideal_sensor_block_is_the_recorded_loop(recorded: dict, case: str, controller: dict,
                                                                   steps: int, h: float) -> None:
    """plant -> axis_sensors at its defaults -> fsmc, valve_wn = 0: the recorded closed loop, within 4 ulp."""
    rows = plant_traces.closed_loop(controller, steps, h, {}, sensors={})
    assert_matches_recording(rows, recorded, case)
