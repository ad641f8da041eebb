"""The generic master (harness.simulation.master) against a frozen copy of the excavator loop it replaced.

FrozenClosedLoop below is harness/simulation/excavator.py's ClosedLoop as it was before the generic engine existed (copied
verbatim, only renamed): the loop wired to hydraulic_axis.fmu + fsmc.fmu by name. Every paper scenario is run
with both controllers, with the literal constants and with a boundary layer (phi_bl = 50 m/s2, sigma_phi =
50 b_hat), by the frozen loop and by today's ClosedLoop (a thin layer over the engine and the wiring
harness/systems/excavator_axis.toml); every recorded column must be equal bit for bit, and so must the units,
the row count and the completion flag. This is a frozen reference by design, not shared code.
"""
from __future__ import annotations

import ctypes
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.errors import InputError
from harness.simulation.fmu import FIRST_FAILING_STATUS, Fmu
from harness.simulation.excavator import DIST, ClosedLoop, RunResult
from harness.inputs.scenarios import SIMULATION_SCENARIOS, Scenario, load_scenario

from fmu_helpers import shortened

CONTROLLERS = {"smc": 0, "fsmc": 1}
PLANT_OUT = ("x", "v", "a", "p_L")
CONTROLLER_IN = ("x_ref", "v_ref", "a_ref", "x", "v", "a")
CONTROLLER_OUT = ("u", "u_eq", "u_sw", "u_fuzzy", "s")
COLUMNS = ("time", "x_ref", "v_ref", "a_ref", "F_ext", *PLANT_OUT, *CONTROLLER_OUT)
UNITS = {"time": "s", "x_ref": "m", "v_ref": "m/s", "a_ref": "m/s2", "F_ext": "N", "x": "m", "v": "m/s",
         "a": "m/s2", "p_L": "Pa", "u": "V", "u_eq": "V", "u_sw": "V", "u_fuzzy": "V", "s": "m/s2"}


def _array(ctype: type, values: tuple) -> ctypes.Array:
    return (ctype * len(values))(*values)


class FrozenClosedLoop:
    """The two FMUs, loaded once and reset between runs."""

    def __init__(self, dist: Path = DIST) -> None:
        self.plant = Fmu(dist / "hydraulic_axis.fmu", "plant")
        try:
            self.controller = Fmu(dist / "fsmc.fmu", "controller")
        except BaseException:
            self.plant.close()
            raise
        self._used = False

    def close(self) -> None:
        """Free both instances."""
        self.plant.close()
        self.controller.close()

    def __enter__(self) -> "FrozenClosedLoop":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run(self, scenario: Scenario, controller: str = "fsmc", plant_params: Mapping[str, float] | None = None,
            controller_params: Mapping[str, float] | None = None) -> RunResult:
        """Run one scenario. Bad parameters raise InputError; an FMI failure mid-run returns the rows recorded so far
        with complete=False and the error."""
        if controller not in CONTROLLERS:
            raise InputError(f"unknown controller '{controller}'; choose one of {', '.join(CONTROLLERS)}")
        plant_params = dict(plant_params or {})
        controller_params = dict(controller_params or {})
        if self._used:
            self.plant.reset()
            self.controller.reset()
        self._used = True
        times = scenario.times()
        x_ref, v_ref, a_ref = scenario.reference_signals(times)
        f_ext = scenario.load_signal(times, x_ref)
        self.plant.initialize({**scenario.plant, **plant_params, "F_ext": f_ext[0]})
        self.controller.initialize({"fuzzy_mode": CONTROLLERS[controller], **scenario.controller,
                                    **controller_params})
        plant_rows = np.full((len(times), len(PLANT_OUT)), np.nan)
        controller_rows = np.full((len(times), len(CONTROLLER_OUT)), np.nan)
        recorded, error = self._loop(scenario, times, np.column_stack([x_ref, v_ref, a_ref]), f_ext,
                                     plant_rows, controller_rows)
        data = {"time": times, "x_ref": x_ref, "v_ref": v_ref, "a_ref": a_ref, "F_ext": f_ext}
        data.update({name: plant_rows[:, i] for i, name in enumerate(PLANT_OUT)})
        data.update({name: controller_rows[:, i] for i, name in enumerate(CONTROLLER_OUT)})
        frame = pd.DataFrame(data).iloc[:recorded].reset_index(drop=True)
        frame.attrs["units"] = dict(UNITS)
        return RunResult(frame=frame, scenario=scenario.name, controller=controller, plant_params=plant_params,
                         controller_params=controller_params, complete=error is None, error=error)

    def _loop(self, scenario: Scenario, times: np.ndarray, reference: np.ndarray, f_ext: np.ndarray,
              plant_rows: np.ndarray, controller_rows: np.ndarray) -> tuple[int, str | None]:
        """The master loop; returns the number of recorded rows and an error message (None if it completed).
        Every argument of the FMI calls is a ctypes object built before the loop (Fmu.fast takes no conversions)."""
        plant, ctrl = self.plant, self.controller
        p, c = plant.handle, ctrl.handle
        get_real_p, set_real_p, step_p = plant.fast("fmi2GetReal"), plant.fast("fmi2SetReal"), plant.fast("fmi2DoStep")
        get_real_c, set_real_c, step_c = ctrl.fast("fmi2GetReal"), ctrl.fast("fmi2SetReal"), ctrl.fast("fmi2DoStep")
        vr_p_out = _array(ctypes.c_uint, tuple(plant.vr(n) for n in PLANT_OUT))
        vr_p_u, vr_p_f = _array(ctypes.c_uint, (plant.vr("u"),)), _array(ctypes.c_uint, (plant.vr("F_ext"),))
        vr_c_in = _array(ctypes.c_uint, tuple(ctrl.vr(n) for n in CONTROLLER_IN))
        vr_c_out = _array(ctypes.c_uint, tuple(ctrl.vr(n) for n in CONTROLLER_OUT))
        p_out, p_u, p_f = (ctypes.c_double * 4)(), (ctypes.c_double * 1)(), (ctypes.c_double * 1)()
        c_in, c_out = (ctypes.c_double * 6)(), (ctypes.c_double * 5)()
        one, four, five, six = (ctypes.c_size_t(n) for n in (1, 4, 5, 6))
        h, h_controller, no_rewind = (ctypes.c_double(scenario.plant_step),
                                      ctypes.c_double(scenario.plant_step * scenario.ratio), ctypes.c_int(1))
        ratio, last = scenario.ratio, len(times) - 1
        ref, forces, plant_rec, ctrl_rec, force_set = reference.tolist(), f_ext.tolist(), [], [], None
        try:
            for k, t in enumerate(times.tolist()):
                now = ctypes.c_double(t)
                if forces[k] != force_set:  # F_ext is piecewise constant: set it when it changes
                    p_f[0] = force_set = forces[k]
                    if set_real_p(p, vr_p_f, one, p_f) >= FIRST_FAILING_STATUS:
                        return k, str(plant.error(f"fmi2SetReal(F_ext) failed at t = {t}"))
                if get_real_p(p, vr_p_out, four, p_out) >= FIRST_FAILING_STATUS:
                    return k, str(plant.error(f"fmi2GetReal failed at t = {t}"))
                if k % ratio == 0:
                    c_in[0], c_in[1], c_in[2] = ref[k]
                    c_in[3], c_in[4], c_in[5] = p_out[0], p_out[1], p_out[2]
                    if (set_real_c(c, vr_c_in, six, c_in) >= FIRST_FAILING_STATUS
                            or get_real_c(c, vr_c_out, five, c_out) >= FIRST_FAILING_STATUS
                            or (k < last and step_c(c, now, h_controller, no_rewind) >= FIRST_FAILING_STATUS)):
                        return k, str(ctrl.error(f"controller failed at t = {t}"))
                    p_u[0] = c_out[0]
                    if set_real_p(p, vr_p_u, one, p_u) >= FIRST_FAILING_STATUS:
                        return k, str(plant.error(f"fmi2SetReal(u) failed at t = {t}"))
                plant_rec.append(p_out[:])
                ctrl_rec.append(c_out[:])
                if k < last and step_p(p, now, h, no_rewind) >= FIRST_FAILING_STATUS:
                    return k + 1, str(plant.error(f"fmi2DoStep failed at t = {t}"))
            return len(times), None
        finally:
            if plant_rec:
                plant_rows[:len(plant_rec)] = plant_rec
                controller_rows[:len(ctrl_rec)] = ctrl_rec




#: b_hat of Section III-C (sigma_phi = 50 b_hat puts the tanh law's knee at the boundary layer's edge).
B_HAT = 206294.3672391279
PARAMETERS = {"literal": {}, "boundary_layer": {"phi_bl": 50.0, "sigma_phi": 50 * B_HAT}}


@pytest.fixture(scope="module")
def loops():
    with FrozenClosedLoop() as frozen, ClosedLoop() as current:
        yield frozen, current


@pytest.mark.parametrize("params", PARAMETERS, ids=list(PARAMETERS))
@pytest.mark.parametrize("controller", ["smc", "fsmc"])
@pytest.mark.parametrize("name", SIMULATION_SCENARIOS)  # the two-FMU loop the frozen copy runs
def test_engine_equals_frozen_loop_bit_for_bit(loops, name: str, controller: str, params: str) -> None:
    """free_motion_fine for 1 s, through its settling (fmu_helpers.shortened)."""
    frozen, current = loops
    scenario = shortened(load_scenario(name))
    old = frozen.run(scenario, controller, controller_params=PARAMETERS[params])
    new = current.run(scenario, controller, controller_params=PARAMETERS[params])
    assert old.complete and new.complete and new.error is None
    assert list(new.frame.columns) == list(old.frame.columns)
    assert new.frame.attrs["units"] == old.frame.attrs["units"]
    assert len(new.frame) == len(old.frame) == scenario.n_steps + 1
    for column in old.frame.columns:
        a, b = old.frame[column].to_numpy(), new.frame[column].to_numpy()
        assert a.dtype == b.dtype == np.float64, column
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64)), f"{name}/{controller}/{params}: {column} differs"
    assert (new.scenario, new.controller, new.controller_params) == (old.scenario, old.controller, old.controller_params)
