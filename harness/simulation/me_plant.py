"""A Model Exchange FMU as a function f(x, u) = dx/dt (FMI 2.0 or 3.0, through fmpy's low-level classes).

MEPlant instantiates the FMU for Model Exchange, sets the given parameters and inputs in Initialization Mode,
leaves it through Event Mode into Continuous-Time Mode, and then evaluates the state derivatives at any state and
input values (fmi2SetContinuousStates / fmi2SetReal / fmi2GetDerivatives, FMI 3.0 likewise), or the directional
derivatives where the FMU declares them. Scalar Real (Float64) variables only. Any FMI error becomes one
InputError line naming the FMU.
"""
from __future__ import annotations

import ctypes
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harness.errors import InputError


@dataclass(frozen=True)
class MEVariable:
    """One scalar Real variable of the FMU: name, value reference, causality, unit, bounds, start, nominal."""

    name: str
    vr: int
    causality: str
    variability: str
    unit: str
    minimum: float | None
    maximum: float | None
    start: float | None
    nominal: float | None


def _number(text: Any) -> float | None:
    return None if text is None else float(text)


def variables(description: Any) -> dict[str, MEVariable]:
    """The FMU's scalar Real / Float64 variables by name."""
    out = {}
    for v in description.modelVariables:
        if v.type not in ("Real", "Float64") or getattr(v, "dimensions", None):
            continue
        unit = v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) is not None else None) or ""
        out[v.name] = MEVariable(name=v.name, vr=v.valueReference, causality=v.causality or "local",
                                 variability=v.variability or "continuous", unit=unit, minimum=_number(v.min),
                                 maximum=_number(v.max), start=_number(v.start), nominal=_number(v.nominal))
    return out


def continuous_states(description: Any) -> list[tuple[str, str]]:
    """(state, derivative) names of the FMU's continuous states, in the order of its state vector."""
    return [(d.variable.derivative.name, d.variable.name) for d in description.derivatives]


class MEPlant:
    """f(x, u) of a Model Exchange FMU, at fixed parameters (set once, before initialization)."""

    def __init__(self, path: Path, description: Any, parameters: dict[str, float], label: str) -> None:
        from fmpy import extract
        from fmpy.fmi2 import FMU2Model
        from fmpy.fmi3 import FMU3Model

        self.label = label
        self.fmi3 = description.fmiVersion.startswith("3")
        self.vars = variables(description)
        self.n = len(description.derivatives)
        self._tmp = tempfile.mkdtemp(prefix="fsmc_linearize_")
        me = description.modelExchange
        args = dict(guid=description.guid, unzipDirectory=extract(str(path), unzipdir=self._tmp),
                    modelIdentifier=me.modelIdentifier, instanceName="linearize")
        self.directional = bool(getattr(me, "providesDirectionalDerivative", False)
                                or getattr(me, "providesDirectionalDerivatives", False))
        self._pointer = ctypes.POINTER(ctypes.c_double)
        self.fmu = None
        try:
            self.fmu = FMU3Model(**args) if self.fmi3 else FMU2Model(**args)
            self.fmu.instantiate()
            if self.fmi3:
                self.fmu.enterInitializationMode()
            else:
                self.fmu.setupExperiment(startTime=0.0)
                self.fmu.enterInitializationMode()
            self._set([self.vars[k].vr for k in parameters], list(parameters.values()))
            self.fmu.exitInitializationMode()
            if self.fmi3:
                self.fmu.updateDiscreteStates()
            else:
                self.fmu.newDiscreteStates()
            self.fmu.enterContinuousTimeMode()
            self.initial_states = self.states()
        except Exception as exc:
            self.close()
            raise InputError(f"{label}: the FMU refused its Model Exchange initialization: {exc}") from None

    def _set(self, vrs: list[int], values: list[float]) -> None:
        if vrs:
            (self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal)(vrs, [float(v) for v in values])

    def states(self) -> np.ndarray:
        """The FMU's continuous states now."""
        x = np.zeros(self.n)
        self.fmu.getContinuousStates(x.ctypes.data_as(self._pointer), self.n)
        return x

    def derivatives(self, x: np.ndarray, input_vrs: list[int], u: np.ndarray) -> np.ndarray:
        """dx/dt at the states x (the FMU's order) and the inputs u (by value reference)."""
        state = np.ascontiguousarray(x, dtype=float)
        dx = np.zeros(self.n)
        try:
            self._set(input_vrs, list(u))
            self.fmu.setContinuousStates(state.ctypes.data_as(self._pointer), self.n)
            if self.fmi3:
                self.fmu.getContinuousStateDerivatives(dx.ctypes.data_as(self._pointer), self.n)
            else:
                self.fmu.getDerivatives(dx.ctypes.data_as(self._pointer), self.n)
        except Exception as exc:
            raise InputError(f"{self.label}: the FMU failed to evaluate its derivatives at x = {list(x)}, "
                             f"u = {list(u)}: {exc}") from None
        return dx

    def directional_derivative(self, derivative_vrs: list[int], known_vr: int) -> np.ndarray:
        """d(derivatives)/d(known) at the current values, from the FMU's own directional derivatives."""
        if self.fmi3:
            return np.array(self.fmu.getDirectionalDerivative(derivative_vrs, [known_vr], [1.0], len(derivative_vrs)))
        return np.array(self.fmu.getDirectionalDerivative(derivative_vrs, [known_vr], [1.0]))

    def close(self) -> None:
        """Terminate and free the instance, remove the unpacked FMU."""
        if self.fmu is not None:
            try:
                self.fmu.terminate()
                self.fmu.freeInstance()
            except Exception:  # an instance in the error state: freeing is all that is left
                pass
            self.fmu = None
        shutil.rmtree(self._tmp, ignore_errors=True)


class CSPlant:
    """x(T) of a Co-Simulation FMU (FMI 2.0) from states set through parameters or inputs, over one short
    communication step of length T with the inputs held: each evaluation resets the instance, sets the parameters,
    the state-setting variables and the inputs in Initialization Mode, and takes one fmi2DoStep."""

    def __init__(self, path: Path, description: Any, label: str) -> None:
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave

        self.label = label
        self.vars = variables(description)
        self._tmp = tempfile.mkdtemp(prefix="fsmc_linearize_")
        self.fmu = None
        try:
            self.fmu = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(path), unzipdir=self._tmp),
                                 modelIdentifier=description.coSimulation.modelIdentifier, instanceName="linearize")
            self.fmu.instantiate()
        except Exception as exc:
            self.close()
            raise InputError(f"{label}: the FMU cannot be instantiated for Co-Simulation: {exc}") from None

    def flow(self, values: dict[str, float], outputs: list[str], horizon: float) -> np.ndarray:
        """The outputs after one step of `horizon` from the initialization with these values (by name)."""
        try:
            self.fmu.reset()
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
            self.fmu.setReal([self.vars[k].vr for k in values], [float(v) for v in values.values()])
            self.fmu.exitInitializationMode()
            self.fmu.doStep(0.0, horizon)
            return np.array(self.fmu.getReal([self.vars[k].vr for k in outputs]))
        except Exception as exc:
            raise InputError(f"{self.label}: the FMU failed a step of {horizon} s from {values}: {exc}") from None

    def initial(self, values: dict[str, float], outputs: list[str]) -> np.ndarray:
        """The outputs after initialization with these values, before any step."""
        try:
            self.fmu.reset()
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
            self.fmu.setReal([self.vars[k].vr for k in values], [float(v) for v in values.values()])
            self.fmu.exitInitializationMode()
            return np.array(self.fmu.getReal([self.vars[k].vr for k in outputs]))
        except Exception as exc:
            raise InputError(f"{self.label}: the FMU refused its initialization with {values}: {exc}") from None

    def close(self) -> None:
        """Free the instance, remove the unpacked FMU."""
        if self.fmu is not None:
            try:
                self.fmu.freeInstance()
            except Exception:
                pass
            self.fmu = None
        shutil.rmtree(self._tmp, ignore_errors=True)
