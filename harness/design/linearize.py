"""`fsmc-harness linearize`: A and B of a plant FMU about an operating point, as a design-file skeleton.

From a Model Exchange FMU (FMI 2.0 or 3.0): the FMU's directional derivatives where it declares them, else central
differences of its state derivatives f(x, u), one column per state and input, with the step h_j = STEP *
max(|z_j|, nominal_j) (nominal: the variable's nominal attribute, else 1) and Richardson extrapolation:

    D(h) = (f(z + h e_j) - f(z - h e_j)) / (2 h),   J_j = (4 D(h/2) - D(h)) / 3,   err_j = |D(h/2) - D(h)| / 3

err is the error estimate of D(h/2) (Richardson's), printed per entry; an entry whose err exceeds TOLERANCE *
(|J_ij| + the row's scale) means f is not smooth there (an event, a discontinuity): refused, nothing written. A
kink (one-sided slopes that differ by the same amount at h and at h/2, where a smooth f's difference halves) is
not refused: central differences return the mean of the two slopes, and the entry is reported with the
difference (the hydraulic axis's orifice at u = 0 with p_L != 0). `--vary NAME=LOW..HIGH` re-linearizes at every vertex of the parameter box and runs the matching check
of harness/design/uncertainty.py on those matrices: the smallest delta and epsilon that (3) accepts, and the part
of the variation that is not matched.

From a Co-Simulation-only FMU (FMI 2.0) whose states are set through parameters or inputs (`--state-start
x=x0,...`): from short simulations. Each evaluation starts the FMU at the perturbed state and input and takes one
step of HORIZON seconds; the same central differences give the sensitivities Phi_x = dx(T)/dx(0) and Phi_u =
dx(T)/du of the flow map, and

    A = logm(Phi_x) / T,   B = Gamma^-1 Phi_u,   Gamma = integral_0^T e^(A s) ds

which is exact (to rounding and the FMU's own integration error) for a linear time-invariant plant and, for a
nonlinear one, the linearization along the trajectory's first T seconds: its error is of order T times how fast
the Jacobian changes along it (none at an equilibrium). The error estimates are the Richardson estimates of Phi
divided by T. `--vary` re-linearizes the same way at every vertex (the operating point's state and input kept).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.design.uncertainty import MatchingReport, UncertainModel
from harness.errors import InputError
from harness.inputs.assignments import finite_number
from harness.simulation.me_plant import MEPlant, MEVariable, continuous_states, variables

#: Relative step of the central differences (of max(|value|, nominal)).
STEP = 1e-4
#: An entry is refused when its Richardson error estimate exceeds this, relative to |J_ij| + the row's scale.
TOLERANCE = 1e-3
#: A kink is reported when the one-sided slopes differ by more than this, relative to the entry (or the largest
#: entry of its column).
KINK = 1e-5
#: Length of the short simulations of a Co-Simulation-only FMU [s].
HORIZON = 1e-3
#: At most this many --vary parameters (2^8 = 256 vertices, each one instantiation and one linearization).
MAX_VARY = 8


@dataclass
class Request:
    """What the command line asks for."""

    fmu: Path
    states: list[str]
    inputs: list[str]
    at: dict[str, float] = field(default_factory=dict)
    vary: dict[str, tuple[float, float]] = field(default_factory=dict)
    state_start: dict[str, str] = field(default_factory=dict)


@dataclass
class Linearization:
    """A, B about the operating point, each entry's error estimate, and how they were obtained."""

    A: np.ndarray
    B: np.ndarray
    A_error: np.ndarray
    B_error: np.ndarray
    A_kink: np.ndarray  # |slope right - slope left| of an entry with a kink, else 0
    B_kink: np.ndarray
    method: str
    x_op: np.ndarray
    u_op: np.ndarray


@dataclass
class Result:
    """The nominal linearization, the names and units, the operating point, and the matching check of --vary."""

    request: Request
    nominal: Linearization
    state_units: list[str]
    input_units: list[str]
    parameters: dict[str, float]
    held_inputs: dict[str, float]
    model_name: str
    matching: MatchingReport | None = None


def parse_assignment(text: str, option: str) -> tuple[str, str]:
    """NAME=VALUE -> (NAME, VALUE), one InputError line otherwise."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise InputError(f"{option} {text!r}: expected NAME=VALUE")
    return name.strip(), value.strip()


def parse_number(text: str, option: str) -> float:
    """A finite number, one InputError line otherwise (harness.inputs.assignments.finite_number)."""
    return finite_number(text, option)


def parse_range(text: str, option: str) -> tuple[float, float]:
    """LOW..HIGH with LOW <= HIGH."""
    low, sep, high = text.partition("..")
    if not sep:
        raise InputError(f"{option}: {text!r}: expected LOW..HIGH")
    pair = parse_number(low, option), parse_number(high, option)
    if pair[0] > pair[1]:
        raise InputError(f"{option}: {text!r}: LOW is above HIGH")
    return pair


def _read_description(path: Path) -> Any:
    from fmpy import read_model_description

    try:
        return read_model_description(str(path))
    except Exception as exc:
        raise InputError(f"{path}: not a readable FMU: {exc}") from None


def _check_bounds(var: MEVariable, value: float, what: str) -> None:
    if var.minimum is not None and value < var.minimum:
        raise InputError(f"{what} {var.name}={value!r}: below the variable's min = {var.minimum!r}")
    if var.maximum is not None and value > var.maximum:
        raise InputError(f"{what} {var.name}={value!r}: above the variable's max = {var.maximum!r}")


class Problem:
    """The checked request against one FMU: which states, inputs and parameters, in which order."""

    def __init__(self, request: Request) -> None:
        self.request = request
        self.label = str(request.fmu)
        self.description = _read_description(request.fmu)
        self.vars = variables(self.description)
        self.cs = self.description.modelExchange is None
        if self.cs:
            self._check_co_simulation()
            return
        if request.state_start:
            raise InputError("--state-start: only for a Co-Simulation-only FMU; this FMU has Model Exchange")
        pairs = continuous_states(self.description)
        self.fmu_states = [s for s, _ in pairs]
        self.derivative_names = [d for _, d in pairs]
        for name in request.states:
            if name not in self.fmu_states:
                raise InputError(f"--states {name}: not a continuous state of {self.label} (its states: "
                                 f"{', '.join(self.fmu_states)})")
        if len(set(request.states)) != len(request.states):
            raise InputError(f"--states {','.join(request.states)}: a state is named twice")
        missing = [s for s in self.fmu_states if s not in request.states]
        if missing:
            raise InputError(f"--states: name every continuous state of {self.label} (missing: {', '.join(missing)})")
        self.order = [self.fmu_states.index(s) for s in request.states]  # FMU index of each requested state
        all_inputs = [v.name for v in self.vars.values() if v.causality == "input"]
        if not request.inputs:
            raise InputError("--inputs: name at least one input")
        for name in request.inputs:
            if name not in all_inputs:
                raise InputError(f"--inputs {name}: not a Real input of {self.label} (its inputs: "
                                 f"{', '.join(all_inputs) or 'none'})")
        if len(set(request.inputs)) != len(request.inputs):
            raise InputError(f"--inputs {','.join(request.inputs)}: an input is named twice")
        self.all_inputs = all_inputs
        self.parameters: dict[str, float] = {}
        self.state_at: dict[str, float] = {}
        self.input_at = {name: self.vars[name].start or 0.0 for name in all_inputs}
        for name, value in request.at.items():
            var = self.vars.get(name)
            if var is None:
                raise InputError(f"--at {name}: not a Real variable of {self.label}")
            _check_bounds(var, value, "--at")
            if name in self.fmu_states:
                self.state_at[name] = value
            elif var.causality == "input":
                self.input_at[name] = value
            elif var.causality == "parameter":
                self.parameters[name] = value
            else:
                raise InputError(f"--at {name}: a {var.causality}, not a state, input or parameter of {self.label}")
        if len(request.vary) > MAX_VARY:
            raise InputError(f"--vary: at most {MAX_VARY} parameters ({2 ** MAX_VARY} vertices)")
        for name, (low, high) in request.vary.items():
            var = self.vars.get(name)
            if var is None or var.causality != "parameter":
                raise InputError(f"--vary {name}: not a Real parameter of {self.label}")
            _check_bounds(var, low, "--vary")
            _check_bounds(var, high, "--vary")

    def _check_co_simulation(self) -> None:
        """The checks of a Co-Simulation-only FMU: every state an output set through --state-start."""
        request = self.request
        if not request.state_start:
            raise InputError(f"{self.label}: the FMU has no Model Exchange interface and no --state-start names "
                             "settable states: there is nothing to linearize")
        if not self.description.fmiVersion.startswith("2"):
            raise InputError(f"{self.label}: linearizing a Co-Simulation-only FMI {self.description.fmiVersion} FMU "
                             "is not yet supported (FMI 2.0 only)")
        if self.description.coSimulation.canHandleVariableCommunicationStepSize is False:
            raise InputError(f"{self.label}: the FMU cannot take a step of {HORIZON} s")
        for name in request.states:
            var = self.vars.get(name)
            if var is None:
                raise InputError(f"--states {name}: not a Real variable of {self.label}")
            setter = request.state_start.get(name)
            if setter is None:
                raise InputError(f"--states {name}: not settable (name the parameter or input that sets it in "
                                 f"--state-start {name}=...)")
            target = self.vars.get(setter)
            if target is None or target.causality not in ("parameter", "input"):
                raise InputError(f"--state-start {name}={setter}: {setter} is not a Real parameter or input of "
                                 f"{self.label}")
        for name in request.state_start:
            if name not in request.states:
                raise InputError(f"--state-start {name}: not one of --states")
        if len(set(request.states)) != len(request.states):
            raise InputError(f"--states {','.join(request.states)}: a state is named twice")
        self.all_inputs = [v.name for v in self.vars.values() if v.causality == "input"]
        for name in request.inputs:
            if name not in self.all_inputs:
                raise InputError(f"--inputs {name}: not a Real input of {self.label} (its inputs: "
                                 f"{', '.join(self.all_inputs) or 'none'})")
        if not request.inputs:
            raise InputError("--inputs: name at least one input")
        self.parameters, self.state_at = {}, {}
        self.input_at = {name: self.vars[name].start or 0.0 for name in self.all_inputs}
        for name, value in request.at.items():
            var = self.vars.get(name)
            if var is None:
                raise InputError(f"--at {name}: not a Real variable of {self.label}")
            if name in request.states:
                target = self.vars[request.state_start[name]]
                _check_bounds(target, value, f"--at {name} (through {target.name}):")
                self.state_at[name] = value
                continue
            _check_bounds(var, value, "--at")
            if var.causality == "input":
                self.input_at[name] = value
            elif var.causality == "parameter":
                self.parameters[name] = value
            else:
                raise InputError(f"--at {name}: a {var.causality}, not a state, input or parameter of {self.label}")

    def linearize_cs(self, parameters: dict[str, float] | None = None) -> Linearization:
        """A, B of a Co-Simulation-only FMU from short simulations (the module's docstring), with the --at
        parameters, or `parameters` (a vertex of --vary) in their place."""
        from scipy.linalg import expm, logm

        from harness.simulation.me_plant import CSPlant

        request, states, inputs = self.request, self.request.states, self.request.inputs
        plant = CSPlant(request.fmu, self.description, self.label)
        try:
            setters = [request.state_start[s] for s in states]
            starts = {request.state_start[s]: self.vars[request.state_start[s]].start or 0.0 for s in states}
            base = {**(self.parameters if parameters is None else parameters), **starts, **self.input_at}
            for name, value in self.state_at.items():
                base[request.state_start[name]] = value
            x_op = plant.initial(base, states)
            for setter, value in zip(setters, x_op):
                base[setter] = float(value)

            def flow(changes: dict[str, float]) -> np.ndarray:
                return plant.flow({**base, **changes}, states, HORIZON)

            f0 = flow({})
            cols_x = [_richardson(lambda d, k=k: flow({setters[k]: base[setters[k]] + d}), f0,
                                  STEP * max(abs(x_op[k]), self.nominal(states[k]))) for k in range(len(states))]
            cols_u = [_richardson(lambda d, u=u: flow({u: base[u] + d}), f0,
                                  STEP * max(abs(base[u]), self.nominal(u))) for u in inputs]
        finally:
            plant.close()
        n = len(states)
        phi_x = np.column_stack([c[0] for c in cols_x])
        phi_u = np.column_stack([c[0] for c in cols_u])
        a = np.real(logm(phi_x)) / HORIZON
        block = np.zeros((2 * n, 2 * n))
        block[:n, :n], block[:n, n:] = a * HORIZON, np.eye(n) * HORIZON
        gamma = expm(block)[:n, n:]
        b = np.linalg.solve(gamma, phi_u)
        lin = Linearization(A=a, B=b, A_error=np.column_stack([c[1] for c in cols_x]) / HORIZON,
                            B_error=np.column_stack([c[1] for c in cols_u]) / HORIZON,
                            A_kink=np.column_stack([c[2] for c in cols_x]) / HORIZON,
                            B_kink=np.column_stack([c[2] for c in cols_u]) / HORIZON,
                            method=f"short simulations of {HORIZON:g} s from perturbed states and inputs (central "
                                   "differences, Richardson), A = logm(Phi_x)/T, B = Gamma^-1 Phi_u",
                            x_op=np.asarray(x_op, dtype=float), u_op=np.array([base[u] for u in inputs]))
        self._check_smooth(lin)
        return lin

    def nominal(self, name: str) -> float:
        """The scale of a variable's step: its nominal attribute, else 1."""
        var = self.vars[name]
        return abs(var.nominal) if var.nominal else 1.0

    def linearize(self, parameters: dict[str, float]) -> Linearization:
        """A, B in the requested order at the operating point, with these parameter values."""
        plant = MEPlant(self.request.fmu, self.description, parameters, self.label)
        try:
            x_fmu = plant.initial_states.copy()
            for name, value in self.state_at.items():
                x_fmu[self.fmu_states.index(name)] = value
            input_vrs = [self.vars[name].vr for name in self.all_inputs]
            u_all = np.array([self.input_at[name] for name in self.all_inputs])
            chosen = [self.all_inputs.index(name) for name in self.request.inputs]
            n, m = len(self.order), len(chosen)

            def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
                return plant.derivatives(x, input_vrs, u)[self.order]

            f0 = f(x_fmu, u_all)
            if plant.directional:
                derivative_vrs = [self.vars[self.derivative_names[k]].vr for k in self.order]
                a = np.column_stack([plant.directional_derivative(derivative_vrs, self.vars[
                    self.fmu_states[k]].vr) for k in self.order])
                b = np.column_stack([plant.directional_derivative(derivative_vrs, self.vars[
                    self.all_inputs[k]].vr) for k in chosen])
                return Linearization(A=a, B=b, A_error=np.zeros((n, n)), B_error=np.zeros((n, m)),
                                     A_kink=np.zeros((n, n)), B_kink=np.zeros((n, m)),
                                     method="the FMU's directional derivatives", x_op=x_fmu[self.order],
                                     u_op=u_all[chosen])
            cols_a = [_richardson(lambda d: f(_moved(x_fmu, k, d), u_all), f0,
                                  STEP * max(abs(x_fmu[k]), self.nominal(self.fmu_states[k]))) for k in self.order]
            cols_b = [_richardson(lambda d: f(x_fmu, _moved(u_all, k, d)), f0,
                                  STEP * max(abs(u_all[k]), self.nominal(self.all_inputs[k]))) for k in chosen]
        finally:
            plant.close()
        lin = Linearization(A=np.column_stack([c[0] for c in cols_a]), B=np.column_stack([c[0] for c in cols_b]),
                            A_error=np.column_stack([c[1] for c in cols_a]),
                            B_error=np.column_stack([c[1] for c in cols_b]),
                            A_kink=np.column_stack([c[2] for c in cols_a]),
                            B_kink=np.column_stack([c[2] for c in cols_b]),
                            method=f"central differences of the derivatives (step {STEP:g} of max(|value|, "
                                   "nominal)), Richardson-extrapolated", x_op=x_fmu[self.order], u_op=u_all[chosen])
        self._check_smooth(lin)
        return lin

    def _check_smooth(self, lin: Linearization) -> None:
        """Refuses an entry whose central differences disagree with their Richardson estimate."""
        for key, matrix, error, names in (("A", lin.A, lin.A_error, self.request.states),
                                          ("B", lin.B, lin.B_error, self.request.inputs)):
            scales = [self.nominal(name) for name in names]
            row_scale = np.abs(np.hstack([lin.A * [self.nominal(s) for s in self.request.states],
                                          lin.B * [self.nominal(u) for u in self.request.inputs]])).max(axis=1)
            for i, j in itertools.product(range(matrix.shape[0]), range(matrix.shape[1])):
                limit = TOLERANCE * (abs(matrix[i, j]) + row_scale[i] / scales[j])
                if not error[i, j] <= limit:
                    raise InputError(
                        f"{self.label}: d der({self.request.states[i]})/d {names[j]} = {matrix[i, j]:.6g}: the "
                        f"central differences with steps h and h/2 differ by {error[i, j]:.3g} (tolerance "
                        f"{limit:.3g}): the derivatives are not smooth at this operating point (a kink, an event or "
                        "a discontinuity); choose another --at; nothing written")


def _moved(z: np.ndarray, k: int, d: float) -> np.ndarray:
    out = z.copy()
    out[k] += d
    return out


def _richardson(g, g0: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(4 D(h/2) - D(h)) / 3, its error estimate |D(h/2) - D(h)| / 3 with D(s) = (g(s) - g(-s)) / (2 s), and the
    kink: |right - left slope| at h/2 where it is at least 3/4 of that at h (a smooth g's halves) and
    above KINK, else 0."""
    plus, minus, plus2, minus2 = g(h), g(-h), g(h / 2), g(-h / 2)
    d_h = (plus - minus) / (2 * h)
    d_half = (plus2 - minus2) / h
    gap_h = np.abs((plus - g0) - (g0 - minus)) / h
    gap_half = np.abs((plus2 - g0) - (g0 - minus2)) / (h / 2)
    jacobian = (4 * d_half - d_h) / 3
    floor = KINK * np.maximum(np.abs(jacobian), np.abs(jacobian).max())  # above the rounding of the differences
    kink = np.where((gap_half >= 0.75 * gap_h) & (gap_half > floor), gap_half, 0.0)
    return jacobian, np.abs(d_half - d_h) / 3, kink


class _Sampled(UncertainModel):
    """The matching check of uncertainty.py on matrices given at the vertices of the box (no expressions)."""

    def __init__(self, nominal: tuple[np.ndarray, np.ndarray],
                 vertices: list[tuple[dict[str, float], np.ndarray, np.ndarray]]) -> None:
        self._nominal, self._vertices = nominal, vertices

    def matrices(self, values: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        if not values:
            return self._nominal
        return next((a, b) for point, a, b in self._vertices if point == values)

    def points(self, seed: int = 2001) -> list[dict[str, float]]:
        return [point for point, _, _ in self._vertices]


def linearize(request: Request) -> Result:
    """The whole command: checks, the nominal linearization, and the vertices of --vary."""
    problem = Problem(request)
    nominal = problem.linearize_cs() if problem.cs else problem.linearize(problem.parameters)
    matching = None
    if request.vary:
        names = list(request.vary)
        vertices = []
        for corner in itertools.product(*(request.vary[name] for name in names)):
            point = dict(zip(names, corner))
            params = {**problem.parameters, **point}
            lin = problem.linearize_cs(params) if problem.cs else problem.linearize(params)
            vertices.append((point, lin.A, lin.B))
        matching = _Sampled((nominal.A, nominal.B), vertices).check()
    return Result(request=request, nominal=nominal, state_units=[problem.vars[s].unit for s in request.states],
                  input_units=[problem.vars[u].unit for u in request.inputs], parameters=problem.parameters,
                  held_inputs={k: v for k, v in problem.input_at.items() if k not in request.inputs},
                  model_name=problem.description.modelName, matching=matching)
