"""The hydraulic axis as a Model Exchange FMU (FMI 2.0 and 3.0, the same FMU as Co-Simulation): fmpy's own
solver integrates it, and the result agrees with the FMU's Co-Simulation run; its end stops are state events;
its linearization (central differences of the derivatives, Richardson-extrapolated) is the Jacobian of the model
equations written out here, at rest and at two moving operating points, to 1e-6 relative.

Short runs (0.4 s and 0.5 s of plant time at CVode's relative tolerance 1e-10): about 3 s of CPU in all.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model
from fmpy.validation import validate_fmu

from tests.fmu_helpers import DIST

FMUS = {2: DIST / "hydraulic_axis.fmu", 3: DIST / "fmi3" / "hydraulic_axis.fmu"}
# Table I of the paper (the FMU's parameter defaults), SI
A, B, CD, FC, G, M, CIP, KV, PS, L, BETA, RHO, VS = (0.0013, 6400.0, 0.67, 120.0, 100.0, 30.0, 2.4e-13, 2.0e-5,
                                                     1.86e7, 0.442, 3.45e8, 850.0, 1.0e-3)
KP = 4 * BETA / (A * L)
DTYPE = [("time", float), ("u", float), ("F_ext", float)]


def on_grid(result: np.ndarray, stop: float, step: float = 1e-3) -> np.ndarray:
    """The rows at the output grid 0, step, .., stop (the last row of a time that an event repeats)."""
    times = np.round(result["time"], 9)
    return result[[np.nonzero(times == t)[0][-1] for t in np.round(np.arange(0, stop + 1e-9, step), 9)]]


def me_and_cs(fmi: int, table: np.ndarray, stop: float) -> tuple[np.ndarray, np.ndarray]:
    """The same input table through the FMU as Model Exchange (CVode, relative tolerance 1e-10) and as
    Co-Simulation (its own Dormand-Prince integrator, 1 ms steps)."""
    path = str(FMUS[fmi])
    outputs = ["x", "v", "p_L"]
    me = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10, stop_time=stop,
                      output_interval=1e-3, input=table, output=outputs)
    cs = simulate_fmu(path, fmi_type="CoSimulation", stop_time=stop, output_interval=1e-3, input=table,
                      output=outputs)
    return on_grid(me, stop), on_grid(cs, stop)


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_description_is_valid_and_declares_model_exchange(fmi: int) -> None:
    """fmpy validates the FMU; it declares Model Exchange beside Co-Simulation, the states x, v, p_L with their
    derivatives v, a, dp_L, and the two end-stop event indicators."""
    assert validate_fmu(str(FMUS[fmi])) == []
    md = read_model_description(str(FMUS[fmi]))
    assert md.modelExchange is not None and md.coSimulation is not None
    assert [(d.variable.name, d.variable.derivative.name) for d in md.derivatives] == [
        ("v", "x"), ("a", "v"), ("dp_L", "p_L")]
    assert md.numberOfEventIndicators == 2 if fmi == 2 else len(md.eventIndicators) == 2


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_exchange_agrees_with_co_simulation_away_from_the_stops(fmi: int) -> None:
    """Valve steps and a load step that keep the piston inside the stroke (x from 0.144 to 0.213 m): CVode on the
    ME FMU and the CS FMU agree within 3e-10 m, 1.3e-7 m/s and 1 Pa over 0.4 s (measured: 3.0e-11 m, 1.3e-8 m/s,
    0.09 Pa of 6.9 MPa: ten times that is the bound; the CS integrator's own tolerance dominates)."""
    table = np.array([(0.0, 0.5, 0.0), (0.1, 0.5, 0.0), (0.1, -0.3, 200.0), (0.25, -0.3, 200.0), (0.25, 0.05, 0.0),
                      (0.4, 0.05, 0.0)], dtype=DTYPE)
    me, cs = me_and_cs(fmi, table, 0.4)
    assert 0.144 <= cs["x"].min() and cs["x"].max() < 0.25
    assert np.abs(me["x"] - cs["x"]).max() <= 3e-10
    assert np.abs(me["v"] - cs["v"]).max() <= 1.3e-7
    assert np.abs(me["p_L"] - cs["p_L"]).max() <= 1.0


@pytest.mark.parametrize("fmi", [2, 3])
def test_end_stops_are_state_events(fmi: int) -> None:
    """+-2 V drives the piston onto the upper stop, then onto the lower one: the ME run lands on each at an event
    (x exactly L, then 0, at rest), never leaves the stroke, and follows the CS run within 2e-5 m (measured
    7.2e-6 m: the CS integrator re-evaluates the contact only at the end of its substeps, so its release from the
    upper stop lags the located event by a few microseconds)."""
    table = np.array([(0.0, 2.0, 0.0), (0.2, 2.0, 0.0), (0.2, -2.0, 0.0), (0.5, -2.0, 0.0)], dtype=DTYPE)
    me, cs = me_and_cs(fmi, table, 0.5)
    assert me["x"].min() == 0.0 and me["x"].max() == L
    upper = (me["time"] > 0.16) & (me["time"] < 0.2)
    lower = me["time"] > 0.44
    assert np.all(me["x"][upper] == L) and np.all(me["v"][upper] == 0.0)
    assert np.all(me["x"][lower] == 0.0) and np.all(me["v"][lower] == 0.0)
    assert np.abs(me["x"] - cs["x"]).max() <= 2e-5


def test_release_from_a_balanced_rest() -> None:
    """x0 = 0 with no load: the piston rests on the lower stop with the net force exactly 0 (the indicator must not
    sit at 0, where no crossing can be seen); 1 V from t = 0.05 s lifts it off. ME and CS both leave the stop and
    agree within 5e-5 m at 0.2 s (measured 3.3e-5 m: the CS integrator's long substeps at rest delay its
    release)."""
    table = np.array([(0.0, 0.0, 0.0), (0.05, 0.0, 0.0), (0.05, 1.0, 0.0), (0.2, 1.0, 0.0)], dtype=DTYPE)
    results = []
    for fmi_type in ("ModelExchange", "CoSimulation"):
        extra = dict(solver="CVode", relative_tolerance=1e-8) if fmi_type == "ModelExchange" else {}
        results.append(on_grid(simulate_fmu(str(FMUS[2]), fmi_type=fmi_type, stop_time=0.2, output_interval=1e-3,
                                            input=table, output=["x"], start_values={"x0": 0.0}, **extra), 0.2))
    me, cs = results
    assert np.all(me["x"][me["time"] <= 0.05] == 0.0)
    assert me["x"][-1] > 0.18 and abs(me["x"][-1] - cs["x"][-1]) <= 5e-5


# ------------------------------------------------------------------------------------------------ linearization


def jacobian_of_the_equations(x: float, v: float, p: float, u: float) -> tuple[np.ndarray, np.ndarray]:
    """d(dx/dt, dv/dt, dp_L/dt)/d(x, v, p_L) and /d(u, F_ext) of the free piston, from the equations in model.c's
    header (the orifice above its transition pressure drop; u != 0 for the u column)."""
    s = math.copysign(1.0, u) if u != 0 else 0.0
    drop = PS - s * p
    knee = FC / VS / math.cosh(v / VS) ** 2
    a = np.array([[0.0, 1.0, 0.0],
                  [-G / M, -(B + knee) / M, A / M],
                  [0.0, -KP * A, KP * (-CD * KV * abs(u) / (2.0 * math.sqrt(RHO * drop)) - CIP)]])
    b = np.array([[0.0, 0.0], [0.0, -1.0 / M], [KP * CD * KV * math.sqrt(drop / RHO), 0.0]])
    return a, b


class Derivatives:
    """f(x, u) of the ME FMU: states set in Continuous-Time Mode, the inputs u and F_ext, GetDerivatives."""

    def __init__(self, fmi: int, tmp: str) -> None:
        path = str(FMUS[fmi])
        md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmi = fmi
        args = dict(guid=md.guid, unzipDirectory=extract(path, unzipdir=tmp),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="linearize")
        self.fmu = FMU2Model(**args) if fmi == 2 else FMU3Model(**args)
        if fmi == 2:
            self.fmu.instantiate()  # FMU2Model: fmi2ModelExchange
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
            self.fmu.newDiscreteStates()
        else:
            self.fmu.instantiate()  # FMU3Model: fmi3InstantiateModelExchange
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
            self.fmu.updateDiscreteStates()
        self.fmu.enterContinuousTimeMode()

    def __call__(self, state: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(state, dtype=float)
        dx = np.zeros(3)
        pointer = ctypes.POINTER(ctypes.c_double)
        vrs = [self.vr["u"], self.vr["F_ext"]]
        if self.fmi == 2:
            self.fmu.setReal(vrs, list(inputs))
            self.fmu.setContinuousStates(x.ctypes.data_as(pointer), 3)
            self.fmu.getDerivatives(dx.ctypes.data_as(pointer), 3)
        else:
            self.fmu.setFloat64(vrs, list(inputs))
            self.fmu.setContinuousStates(x.ctypes.data_as(pointer), 3)
            self.fmu.getContinuousStateDerivatives(dx.ctypes.data_as(pointer), 3)
        return dx

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def central_differences(f, point: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Columns d f / d point_j: (4 D(h/2) - D(h)) / 3 with D(h) = (f(p + h e_j) - f(p - h e_j)) / (2 h)."""
    columns = []
    for j, h in enumerate(steps):
        e = np.zeros_like(point)
        e[j] = 1.0
        d = [(f(point + k * e) - f(point - k * e)) / (2 * k) for k in (h, h / 2)]
        columns.append((4 * d[1] - d[0]) / 3)
    return np.array(columns).T


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("point", [
    pytest.param((0.144, 0.0, G * 0.144 / A, 0.0), id="at_rest"),  # x0 with the pressure that holds it, u = 0
    pytest.param((0.2, 5e-4, 3e6, 2.0), id="moving_in_the_friction_knee"),
    pytest.param((0.3, -0.05, -4e6, -1.5), id="moving_fast"),
])
def test_linearization_is_the_jacobian_of_the_equations(fmi: int, point: tuple, tmp_path) -> None:
    """Central differences of GetDerivatives (steps 1e-4 of the states' nominals and of 1 V / 1 N) equal the
    analytic Jacobian to 1e-6 relative, entry by entry; the exact zeros come out exactly zero. At rest (u = 0) the
    u column is left out: Q_L has a kink in u there (sqrt(P_s - p_L) for u > 0, sqrt(P_s + p_L) for u < 0), see
    docs/using-the-fmu.md."""
    x, v, p, u = point
    f = Derivatives(fmi, str(tmp_path))
    try:
        state, inputs = np.array([x, v, p]), np.array([u, 0.0])
        a_fd = central_differences(lambda s: f(s, inputs), state, np.array([1e-5, 1e-5, 1e2]))
        b_fd = central_differences(lambda w: f(state, w), inputs, np.array([1e-4, 1e-4]))
    finally:
        f.close()
    a, b = jacobian_of_the_equations(x, v, p, u)
    if u == 0.0:
        a_fd, a, b_fd, b = a_fd, a, b_fd[:, 1:], b[:, 1:]
    for fd, exact in ((a_fd, a), (b_fd, b)):
        assert np.all(fd[exact == 0.0] == 0.0), fd
        nonzero = exact != 0.0
        relative = np.abs(fd[nonzero] - exact[nonzero]) / np.abs(exact[nonzero])
        assert relative.max() <= 1e-6, (fd, exact, relative)
