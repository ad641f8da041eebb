"""The native batch runner from Python: run_batch(scenario, controller, param_sets) -> one row per run.

native/batch_runner.c (built by build_fmu.py into .build/lib/batch_runner.so of a checkout; harness.paths.runner_library
says where it is, installed too) executes the plan of
harness.simulation.native_plan over the FMUs' own shared libraries (dlopen and the fmi2 functions), for a batch of start-value
sets, and computes the per-run metrics in C. It reproduces harness.simulation.master.Master bit for bit (the same
FMI calls with the same values in the same order), so its traces equal the Python master's.

Metrics computed by the runner, as harness/analysis/metrics.py defines them on the recorded trace: settling_time, overshoot,
steady_state_error, iae, rms_error, reaching_time, max_abs_u, u_total_variation, s_sign_changes (the same doubles as
numpy's: numpy's pairwise summation is reproduced) and u_hf_power_fraction (by direct DFT of the bins at or below
the cutoff and Parseval's theorem: equal to numpy's rFFT result to about 1e-12, not bit for bit).

A bad parameter set fails its own run only: its row has complete = False and the reason in `error` (an unknown
variable, a non-integer Integer, or the FMU's logged message for a value it rejected or a call that failed).
"""
from __future__ import annotations

import ctypes
import os
import shutil
import tempfile
import threading
import zipfile
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
from fmpy import read_model_description

from harness.errors import HarnessError, InputError
from harness import paths
from harness.simulation.excavator import (CONTROLLER, DIST, PLANT, SAMPLED, SYSTEM, parameter_set, scenario_signals,
                     scenario_start_values)
from harness.analysis.metrics import METRIC_UNITS
from harness.simulation.native_plan import Plan, build_plan
from harness.inputs.scenarios import Scenario
from harness.simulation.system import System, named_system

LIBRARY = paths.runner_library()
SOURCE = paths.NATIVE_DIR / "batch_runner.c"
#: Metric order of the runner's output (enum M_* in batch_runner.c).
METRICS = ("settling_time", "overshoot", "steady_state_error", "iae", "rms_error", "reaching_time", "max_abs_u",
           "u_total_variation", "u_hf_power_fraction", "s_sign_changes")
STATUS = {0: "ok", 1: "failed", 2: "rejected"}
ERROR_LEN = 2048
_lock = threading.Lock()
_loaded: dict[str, ctypes.CDLL] = {}

assert set(METRICS) == set(METRIC_UNITS)


def library(path: Path = LIBRARY) -> ctypes.CDLL:
    """The runner library (built with build_fmu.build_runner if missing or older than its source; the one an
    installed package ships is used as it is)."""
    with _lock:
        if str(path) in _loaded:
            return _loaded[str(path)]
        shipped = paths.INSTALLED and path == paths.SHIPPED_RUNNER
        if path == LIBRARY and not shipped and (not path.is_file() or path.stat().st_mtime < SOURCE.stat().st_mtime):
            from harness import fmu_build

            builder = fmu_build.load()
            try:
                builder.build_runner(builder.find_compiler(), path)
            except builder.BuildError as exc:
                raise HarnessError(f"building the native runner failed: {exc} (or run with --engine python)") from None
        lib = ctypes.CDLL(str(path))
        lib.runner_run_batch.restype = ctypes.c_int
        _loaded[str(path)] = lib
        return lib


class NativeSystem:
    """A System's FMUs prepared for the runner: model descriptions read and shared libraries extracted once."""

    def __init__(self, system: System = SYSTEM, dist: Path = DIST) -> None:
        self.system = system
        self.dist = Path(dist)
        self._dir = Path(tempfile.mkdtemp(prefix="native_runner_"))
        self.libraries, self.guids, self.labels, self.variables = [], [], [], []
        try:
            for component in system.components:
                path = self.dist / component.fmu
                if not path.is_file():
                    raise InputError(f"FMU not found: {path} (run `python build_fmu.py`)")
                md = read_model_description(str(path))
                identifier = md.coSimulation.modelIdentifier
                target = self._dir / component.name / f"{identifier}.so"
                target.parent.mkdir(parents=True)
                with zipfile.ZipFile(path) as archive:
                    target.write_bytes(archive.read(f"binaries/linux64/{identifier}.so"))
                self.libraries.append(str(target))
                self.guids.append(md.guid)
                self.labels.append(path.name)
                self.variables.append({v.name: v for v in md.modelVariables})
        except BaseException:
            self.close()
            raise

    def vrs(self) -> dict[str, dict[str, int]]:
        """Component -> variable -> value reference."""
        return {c.name: {n: v.valueReference for n, v in variables.items()}
                for c, variables in zip(self.system.components, self.variables)}

    def close(self) -> None:
        """Delete the extracted libraries."""
        shutil.rmtree(self._dir, ignore_errors=True)

    def check_start_values(self, start: Mapping[str, Mapping[str, object]]) -> str | None:
        """None if every start value names a variable of its component with a value of its type, else the reason."""
        for component, variables in zip(self.system.components, self.variables):
            for name, value in start.get(component.name, {}).items():
                label = self.labels[self.system.names.index(component.name)]
                if name not in variables:
                    return (f"unknown variable '{name}' of {label}; known variables: "
                            f"{', '.join(sorted(variables))}")
                try:
                    number = float(value)
                    if isinstance(value, bool):
                        raise ValueError("a bool")
                    if variables[name].type == "Integer" and (number != int(number) or abs(number) >= 2 ** 31):
                        raise ValueError("not an integer" if number != int(number) else "outside the 32-bit range")
                except (TypeError, ValueError, OverflowError) as exc:
                    return f"{label}: {name} = {value!r} is not a valid {variables[name].type}: {exc}"
        return None

    def run(self, times: np.ndarray, signals: Mapping[str, np.ndarray], starts: Sequence[Mapping[str, Mapping]],
            step: float, periods: Mapping[str, float] | None = None, traces: Sequence[int] = (),
            runner: Path | None = None) -> dict:
        """Run the plan once per start-value set (component -> {variable: value}, in setting order); returns
        status, recorded, metrics [runs x 10] (NaN unless complete and the system records the metric columns),
        errors, and the traces (len(traces) x points x columns) of the runs listed in `traces`. `runner`: the
        runner library to use (default LIBRARY)."""
        plan = build_plan(self.system, self.vrs(), times, signals, step, periods)
        return _call(plan, self, starts, traces, runner)


def _strings(items: Sequence[str]) -> ctypes.Array:
    return (ctypes.c_char_p * max(1, len(items)))(*[s.encode() for s in items])


def _ptr(array: np.ndarray) -> ctypes.c_void_p:
    return ctypes.c_void_p(array.ctypes.data)


def _call(plan: Plan, native: NativeSystem, starts: Sequence[Mapping[str, Mapping]], traces: Sequence[int],
          runner: Path | None = None) -> dict:
    n_runs, n_fmus, n_points = len(starts), len(plan.components), plan.signals.shape[1]
    offsets, counts, vr, integer, value, names = [], [], [], [], [], []
    for start in starts:
        for f, (component, variables) in enumerate(zip(plan.components, native.variables)):
            table = start.get(component, {})
            offsets.append(len(vr))
            counts.append(len(table))
            for name, v in table.items():
                var = variables[name]
                vr.append(var.valueReference)
                integer.append(1 if var.type == "Integer" else 0)
                value.append(float(v))
                names.append(name)
    arrays = {"offset": np.array(offsets or [0], np.int32), "count": np.array(counts or [0], np.int32),
              "vr": np.array(vr or [0], np.uint32), "integer": np.array(integer or [0], np.int32),
              "value": np.array(value or [0.0], np.float64)}
    status = np.zeros(max(1, n_runs), np.int32)
    recorded = np.zeros(max(1, n_runs), np.int32)
    metrics = np.full((max(1, n_runs), len(METRICS)), np.nan)
    errors = ctypes.create_string_buffer(ERROR_LEN * max(1, n_runs))
    trace_index = np.full(max(1, n_runs), -1, np.int32)
    for i, r in enumerate(traces):
        trace_index[r] = i
    n_record = len(plan.record_slot)
    trace_buf = np.full((max(1, len(traces)), n_points, n_record), np.nan)
    batch_error = ctypes.create_string_buffer(ERROR_LEN)
    lib = library(LIBRARY if runner is None else Path(runner))
    rc = lib.runner_run_batch(
        ctypes.c_int(n_fmus), _strings(native.libraries), _strings(native.guids), None, _strings(native.labels),
        _strings(list(plan.components)), ctypes.c_int(len(plan.actions)), _ptr(plan.actions), _ptr(plan.action_vr),
        _ptr(plan.action_slot), _ptr(plan.action_step), _strings(plan.action_label), ctypes.c_int(len(plan.masks)),
        _ptr(plan.masks), ctypes.c_int(n_points), ctypes.c_int(plan.n_signals), _ptr(plan.signals),
        ctypes.c_int(len(plan.slot_names)), ctypes.c_int(n_record), _ptr(plan.record_slot),
        None if plan.metric_columns is None else _ptr(plan.metric_columns), ctypes.c_int(n_runs),
        _ptr(arrays["offset"]), _ptr(arrays["count"]), _ptr(arrays["vr"]), _ptr(arrays["integer"]),
        _ptr(arrays["value"]), _strings(names), _ptr(status), _ptr(recorded), _ptr(metrics), errors,
        ctypes.c_int(ERROR_LEN), _ptr(trace_index), _ptr(trace_buf), batch_error, ctypes.c_int(ERROR_LEN))
    if rc != 0:
        raise HarnessError(f"native runner: {batch_error.value.decode('utf-8', 'replace')}")
    raw = errors.raw
    messages = [raw[i * ERROR_LEN:(i + 1) * ERROR_LEN].split(b"\0", 1)[0].decode("utf-8", "replace")
                for i in range(n_runs)]
    return {"status": status[:n_runs], "recorded": recorded[:n_runs], "metrics": metrics[:n_runs],
            "errors": messages, "traces": trace_buf[:len(traces)], "columns": plan.columns}


def excavator_starts(scenario: Scenario, controller: str, param_set: Mapping[str, Mapping[str, float]]) -> dict:
    """Start values per component in the Python master's order: the controller's parameter set, the scenario's
    table, the run's overrides ({"plant": {...}, "controller": {...}}), then each exogenous input at t_0."""
    system = named_system(scenario.system) if scenario.system != SYSTEM.name else SYSTEM
    chosen = parameter_set(system, controller)
    unknown = set(param_set) - {PLANT, CONTROLLER}
    if unknown:
        raise InputError(f"parameter set: unknown component(s) {', '.join(sorted(unknown))}; use plant, controller")
    table = scenario_start_values(scenario, system)
    start = {name: {**chosen.get(name, {}), **table.get(name, {}), **param_set.get(name, {})}
             for name in system.names}
    return with_exogenous(system, scenario_signals(scenario), start)


def with_exogenous(system: System, signals: Mapping[str, np.ndarray],
                   start: Mapping[str, Mapping[str, float]]) -> dict:
    """Each component's start values followed by its exogenous inputs at t_0, as Master.run sets them."""
    return {c.name: {**start.get(c.name, {}), **{i.target.variable: float(signals[i.signal][0])
                                                 for i in system.inputs if i.target.component == c.name}}
            for c in system.components}


_systems: dict[str, NativeSystem] = {}


def native_system(dist: Path = DIST, system: str = SYSTEM.name) -> NativeSystem:
    """A system (default: the excavator's) prepared for `dist` (one per process, folder and system, reused by every
    batch)."""
    key = f"{Path(dist).resolve()}::{system}"
    with _lock:
        if key not in _systems:
            _systems[key] = NativeSystem(SYSTEM if system == SYSTEM.name else named_system(system), Path(dist))
        return _systems[key]


def run_batch(scenario: Scenario, controller: str, param_sets: Sequence[Mapping[str, Mapping[str, float]]],
              traces: bool | Sequence[int] = False, jobs: int = 1, dist: Path = DIST,
              runner: Path | None = None) -> pd.DataFrame:
    """Run `scenario` with `controller` once per parameter set ({"plant": {name: value}, "controller": {...}}).

    Returns one row per run: run (index into param_sets), complete, status (ok / failed / rejected), recorded
    (points recorded), error (None or the reason), and the ten metrics (NaN unless complete). With traces=True
    (or a list of run indices) a column `trace` holds each asked run's recorded frame (the columns of
    harness.simulation.excavator.COLUMNS, cut at the recorded points). jobs > 1 runs contiguous chunks in threads (one FMU
    instance set per thread; the C runner holds no global state). `runner`: the runner library (default
    LIBRARY, built if missing)."""
    native = native_system(dist, scenario.system)
    asked = list(range(len(param_sets))) if traces is True else ([] if traces is False else sorted(set(traces)))
    starts, problems = [], {}
    parameter_set(native.system, controller)
    for i, params in enumerate(param_sets):
        try:
            start = excavator_starts(scenario, controller, params)
        except InputError as exc:  # e.g. an unknown component: this run's problem only
            problems[i], start = str(exc), {}
            starts.append(start)
            continue
        problem = native.check_start_values(start)
        if problem:
            problems[i] = problem
        starts.append(start)
    good = [i for i in range(len(param_sets)) if i not in problems]
    times, signals = scenario.times(), scenario_signals(scenario)
    periods = {name: scenario.controller_period for name in SAMPLED if name in native.system.names}
    jobs = max(1, min(jobs, len(good) or 1))
    bounds = np.linspace(0, len(good), jobs + 1).astype(int)
    pieces = [good[a:b] for a, b in zip(bounds[:-1], bounds[1:]) if b > a]

    def work(runs: list[int]) -> tuple[list[int], dict]:
        wanted = [j for j, r in enumerate(runs) if r in set(asked)]
        return runs, native.run(times, signals, [starts[r] for r in runs], scenario.plant_step, periods, wanted,
                                runner)

    if len(pieces) <= 1:
        outcomes = [work(p) for p in pieces]
    else:
        with ThreadPoolExecutor(max_workers=len(pieces)) as pool:
            outcomes = list(pool.map(work, pieces))
    rows: list[dict] = [{} for _ in param_sets]
    frames: dict[int, pd.DataFrame] = {}
    for runs, out in outcomes:
        asked_here = [r for r in runs if r in set(asked)]
        for j, r in enumerate(runs):
            ok = int(out["status"][j]) == 0
            rows[r] = {"run": r, "complete": ok, "status": STATUS[int(out["status"][j])],
                       "recorded": int(out["recorded"][j]), "error": None if ok else out["errors"][j],
                       **dict(zip(METRICS, out["metrics"][j].tolist()))}
        for j, r in enumerate(asked_here):
            n = rows[r]["recorded"]
            frames[r] = pd.DataFrame(out["traces"][j][:n], columns=list(out["columns"]))
    for i, problem in problems.items():
        rows[i] = {"run": i, "complete": False, "status": "rejected", "recorded": 0, "error": problem,
                   **{m: float("nan") for m in METRICS}}
    table = pd.DataFrame(rows, columns=["run", "complete", "status", "recorded", "error", *METRICS])
    errors_as_objects(table)
    if asked:
        table["trace"] = [frames.get(i) for i in range(len(param_sets))]
    return table


def errors_as_objects(table: pd.DataFrame) -> pd.DataFrame:
    """Make the `error` column hold None (complete runs) or the message, as Python objects (in place)."""
    table["error"] = pd.Series([e if isinstance(e, str) else None for e in table["error"]], index=table.index,
                               dtype=object)
    return table


def cpu_count() -> int:
    """Cores available to this process."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
