"""Robustness sweeps: plant parameters drawn around nominal, runs spread over the available cores."""
from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from harness.analysis.endstops import end_stop_contact
from harness.simulation.excavator import DIST, ClosedLoop, RunResult
from harness.analysis.metrics import METRIC_UNITS, compute_metrics
from harness.analysis.robust_set import Plant, check_limits, relative_box, vertex_plants
from harness.output.progress import progress_bar
from harness.output.results import atomic_write, write_csv_metadata
from harness.inputs.scenarios import Scenario, Sweep
from harness.errors import InputError
from harness.simulation.fmu import Fmu

_worker_loop: ClosedLoop | None = None


@dataclass
class SweepResult:
    """Per-run metrics and parameters, and the envelope of x (min/max and 5th/95th percentile) and u (min/max)
    over all runs."""

    scenario: str
    controller: str
    runs: pd.DataFrame          # one row per run: run, each drawn parameter, each metric, the END_STOP_COLUMNS,
                                # complete
    envelope: pd.DataFrame      # time, x_ref, x_nominal, x_min, x_max, x_p05, x_p95, u_min, u_max
    nominal: dict
    draws: int = 0              # parameter draws made to keep `runs` within the matching bounds
    label: str = ""             # the controller parameter set, e.g. "literal" (progress bars, file names)
    seed: int = 0               # seed of the parameter draws
    units: dict[str, str] = field(default_factory=dict)  # unit of every column of `runs` and `envelope`


#: Columns of SweepResult.runs on end-stop contact (harness/analysis/endstops.py), with their units and meaning.
END_STOP_COLUMNS = {
    "lower_stop_time": ("s", "time the piston spent on the lower end stop (x = 0)"),
    "upper_stop_time": ("s", "time the piston spent on the upper end stop (x = L)"),
    "first_stop_contact": ("s", "time of the first sample on either end stop; empty if none"),
}
ENVELOPE_UNITS = {"time": "s", "x_ref": "m", "x_nominal": "m", "x_min": "m", "x_max": "m", "x_p05": "m",
                  "x_p95": "m", "u_min": "V", "u_max": "V"}


#: Table I parameters that enter the matrix entries (30).
TABLE_I = ("A_p", "B_v", "C_d", "G", "M", "C_ip", "K_v", "P_s", "L", "beta", "rho")


def matrix_entries(p: dict[str, float]) -> tuple[float, float, float, float]:
    """a1, a2, a3 and b_hat of (29) from the plant parameters by (30)."""
    k = 4.0 * p["beta"] / (p["A_p"] * p["L"])
    a1 = k * p["C_ip"] / p["M"] * p["G"]
    a2 = 4.0 * p["beta"] / p["L"] * p["A_p"] / p["M"] + k * p["C_ip"] / p["M"] * p["B_v"] + p["G"] / p["M"]
    a3 = k * p["C_ip"] + p["B_v"] / p["M"]
    b = 4.0 * p["beta"] / p["L"] * p["C_d"] / p["M"] * p["K_v"] * (p["P_s"] / p["rho"]) ** 0.5
    return a1, a2, a3, b


def draw_parameters(sweep: Sweep, nominal: dict[str, float], runs: int, seed: int) -> tuple[list[dict], int]:
    """Plant parameter sets for the runs, and the number of draws it took.

    Each draw sets every parameter p of the sweep to nominal[p] * U(1 - variation, 1 + variation),
    independently, from numpy's default_rng(seed). A draw is kept only if the resulting a1, a2, a3 and b of (29),
    by (30), each lie within +-variation of their nominal values: the paper's assumption is that "the elements of
    the state equation (29) may fluctuate by 30% around their nominal values" (Section III-C), which independent
    +-30% draws of the physical parameters alone would exceed (a2 scales with beta/M)."""
    rng = np.random.default_rng(seed)
    reference = matrix_entries(nominal)
    kept, draws = [], 0
    while len(kept) < runs:
        draws += 1
        if draws > 1000 * runs:
            raise InputError(f"sweep: fewer than {runs} of {draws - 1} draws keep (29) within +-{sweep.variation:g}")
        factors = rng.uniform(1.0 - sweep.variation, 1.0 + sweep.variation, size=len(sweep.parameters))
        params = {p: nominal[p] * float(f) for p, f in zip(sweep.parameters, factors)}
        entries = matrix_entries({**nominal, **params})
        if all(abs(e / r - 1.0) <= sweep.variation for e, r in zip(entries, reference)):
            kept.append(params)
    return kept, draws


def nominal_parameters(names: tuple[str, ...], dist: Path = DIST) -> dict[str, float]:
    """Start values of the named plant parameters, from the plant FMU's model description."""
    plant = Fmu(dist / "hydraulic_axis.fmu", "nominal")
    try:
        return {name: plant.start_value(name) for name in names}
    finally:
        plant.close()


def parameter_limits(names: tuple[str, ...], dist: Path = DIST) -> dict[str, tuple[float | None, float | None]]:
    """(min, max) of each named plant parameter the plant FMU declares (None where it declares none); names the
    FMU does not have are left out."""
    plant = Fmu(dist / "hydraulic_axis.fmu", "limits")
    try:
        out = {}
        for name in names:
            var = plant.variables.get(name)
            if var is not None:
                out[name] = tuple(None if v in (None, "") else float(v) for v in (var.min, var.max))
        return out
    finally:
        plant.close()


def sweep_vertices(sweep: Sweep, nominal: dict[str, float], dist: Path = DIST) -> list[Plant]:
    """The vertices of the sweep's box nominal * (1 -+ variation) (harness.analysis.robust_set); InputError if a
    range leaves the plant FMU's min/max."""
    low, high = relative_box(sweep.parameters, nominal, sweep.variation)
    try:
        check_limits(sweep.parameters, low, high, parameter_limits(sweep.parameters, dist), "[sweep] parameters")
    except ValueError as exc:
        raise InputError(str(exc)) from None
    return vertex_plants(sweep.parameters, low, high)


def check_sweep_parameters(scenario: Scenario, dist: Path = DIST) -> None:
    """InputError (one line naming the file) if a [sweep] parameter is not a variable of the plant FMU or its range
    leaves the FMU's min/max."""
    sweep = scenario.sweep
    limits = parameter_limits(sweep.parameters, dist)
    unknown = [p for p in sweep.parameters if p not in limits]
    if unknown:
        raise InputError(f"{scenario.path}: [sweep] parameters: '{unknown[0]}' is not a variable of the plant FMU")
    nominal = nominal_parameters(sweep.parameters, dist)
    low, high = relative_box(sweep.parameters, nominal, sweep.variation)
    try:
        check_limits(sweep.parameters, low, high, limits, f"{scenario.path}: [sweep] parameters")
    except ValueError as exc:
        raise InputError(str(exc)) from None


def worst_plants(result: "SweepResult", metrics: Sequence[str] = ("settling_time", "overshoot",
                 "steady_state_error", "rms_error", "max_abs_u", "u_total_variation")) -> dict[str, dict]:
    """Per metric, the plant of the sweep with the largest value: {metric: {"plant": "vertex 3", "value": ...,
    "parameters": {...}}} (incomplete runs count as the worst, value inf)."""
    runs = result.runs
    out: dict[str, dict] = {}
    if runs.empty:
        return out
    kinds = runs["plant"] if "plant" in runs else pd.Series(["draw"] * len(runs))
    for metric in metrics:
        if metric not in runs:
            continue
        values = runs[metric].where(runs["complete"], np.inf).astype(float).fillna(np.inf)
        i = int(np.argmax(values.to_numpy()))
        kind = str(kinds.iloc[i])
        out[metric] = {"plant": kind if kind == "nominal" else f"{kind} {int(runs['run'].iloc[i])}",
                       "value": float(values.iloc[i]),
                       "parameters": {p: float(runs[p].iloc[i]) for p in result.nominal}}
    return out


def _init_worker(dist: Path) -> None:
    global _worker_loop  # one ClosedLoop per worker process, reused for all its runs
    _worker_loop = ClosedLoop(dist)


def worker_pool(jobs: int | None = None, dist: Path = DIST) -> ProcessPoolExecutor:
    """A process pool whose workers each hold one ClosedLoop (FMUs loaded once per worker), for run_sweep and
    run_in_worker."""
    return ProcessPoolExecutor(max_workers=jobs or os.cpu_count() or 1, initializer=_init_worker, initargs=(dist,))


def run_in_worker(args: tuple[Scenario, str, dict, dict]) -> RunResult:
    """One complete run (scenario, controller, plant parameters, controller parameters) in a pool worker."""
    scenario, controller, params, controller_params = args
    return _worker_loop.run(scenario, controller, plant_params=params, controller_params=controller_params)


def _run_one(args: tuple[Scenario, str, dict, dict]) -> tuple[dict, np.ndarray, np.ndarray, bool]:
    """One sweep run in a worker: (metrics and end-stop columns, x padded with NaN, u padded, complete)."""
    scenario, controller, params, controller_params = args
    result = run_in_worker(args)
    n = len(scenario.times())
    x = np.full(n, np.nan)
    u = np.full(n, np.nan)
    x[:len(result.frame)] = result.frame["x"].to_numpy()
    u[:len(result.frame)] = result.frame["u"].to_numpy()
    metrics = compute_metrics(result.frame) if result.complete else {}
    stroke = params.get("L", _worker_loop.plant.start_value("L"))
    contact = end_stop_contact(result.frame["time"].to_numpy(), result.frame["x"].to_numpy(), stroke)
    metrics.update(lower_stop_time=contact.lower_time, upper_stop_time=contact.upper_time,
                   first_stop_contact=contact.first_contact)
    return metrics, x, u, result.complete


def parameter_label(controller_params: dict | None) -> str:
    """A short name for unnamed controller parameters: "defaults", or "name=value,..." of the overrides."""
    if not controller_params:
        return "defaults"
    return ",".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in controller_params.items())


def parameter_units(names: tuple[str, ...], dist: Path = DIST) -> dict[str, str]:
    """Units of the named plant parameters, from the plant FMU's model description ("-" where it has none)."""
    plant = Fmu(dist / "hydraulic_axis.fmu", "units")
    try:
        return {name: plant.variables[name].unit or "-" for name in names}
    finally:
        plant.close()


def _python_outcomes(tasks: list, jobs: int, dist: Path, pool: ProcessPoolExecutor | None,
                     advance: Callable[[], None]) -> list:
    """The sweep's runs by the reference Python master loop; advance() once per finished drawn run."""
    own_pool = pool is None
    pool = worker_pool(jobs, dist) if own_pool else pool
    outcomes: list = []
    try:
        for outcome in pool.map(_run_one, tasks, chunksize=max(1, len(tasks) // (4 * jobs))):
            if outcomes:  # outcomes[0] is the nominal run
                advance()
            outcomes.append(outcome)
    finally:
        if own_pool:
            pool.shutdown()
    return outcomes


def run_sweep(scenario: Scenario, controller: str, runs: int | None = None, seed: int | None = None,
              jobs: int | None = None, dist: Path = DIST, progress: bool = True,
              controller_params: dict | None = None, pool: ProcessPoolExecutor | None = None,
              label: str | None = None, on_run: Callable[[], None] | None = None, engine: str = "native",
              scheduler: object = None, vertices: bool = False) -> SweepResult:
    """Run the scenario's sweep (runs/seed override the file's) for one controller, in parallel; the nominal plant
    is run too, first, for the envelope's x_nominal. engine "native": the C batch runner in chunks on a local process
    pool, or on the Dask cluster `scheduler` (harness.simulation.batches); "python": the reference master loop (in `pool`
    if given, else in a pool of its own).

    Progress: `on_run`, if given, is called once per finished drawn run (not for the nominal one) and no bar is
    shown; otherwise, with `progress`, a tqdm bar on a terminal counts the drawn runs, 0/runs to runs/runs,
    labelled "sweep <scenario> <controller> <label>" (label: the parameter set's name, default
    parameter_label(controller_params)).

    With `vertices`, the vertices of the sweep's box (harness.analysis.robust_set: every corner up to 10 parameters,
    else a resolution IV fractional factorial) are run too, before the draws, and the nominal plant is a row of
    `runs` of its own; the column `plant` says which plant a row is (nominal, vertex, draw) and `run` its index
    within its kind. runs = 0 runs no draws (`sweep --vertices-only`)."""
    if engine not in ("native", "python"):
        raise InputError(f"unknown engine '{engine}'; choose native or python")
    if scenario.sweep is None:
        raise InputError(f"{scenario.path}: no [sweep] table")
    sweep = scenario.sweep
    runs = sweep.runs if runs is None else runs
    seed = sweep.seed if seed is None else seed
    nominal = nominal_parameters(tuple(dict.fromkeys(TABLE_I + sweep.parameters)), dist)
    draws, attempts = draw_parameters(sweep, nominal, runs, seed)
    corners = sweep_vertices(sweep, nominal, dist) if vertices else []
    plants = corners + [Plant("draw", i, d) for i, d in enumerate(draws)]
    jobs = jobs or os.cpu_count() or 1
    cp = dict(controller_params or {})
    tasks = [(scenario, controller, {}, cp)] + [(scenario, controller, p.params, cp) for p in plants]
    label = parameter_label(cp) if label is None else label
    bar = progress_bar(total=len(plants), desc=f"sweep {scenario.name} {controller} {label} (+ nominal)", unit="run",
                       disable=True if (on_run is not None or not progress) else None, leave=False)

    def advance() -> None:
        bar.update()
        if on_run is not None:
            on_run()

    try:
        if engine == "native":
            outcomes = _native_outcomes(scenario, controller, tasks, jobs=jobs, scheduler=scheduler, dist=dist)
            for _ in plants:  # the native batch reports when it is complete
                advance()
        else:
            outcomes = _python_outcomes(tasks, jobs, dist, pool, advance)
    finally:
        bar.close()
    times = scenario.times()
    x_ref, _, _ = scenario.reference_signals(times)
    nominal_x = outcomes[0][1]
    xs = np.array([o[1] for o in outcomes[1:]]) if plants else nominal_x[None, :]
    us = np.array([o[2] for o in outcomes[1:]]) if plants else outcomes[0][2][None, :]
    rows = [{"run": p.index, "plant": p.kind, **p.params, **o[0], "complete": o[3]}
            for p, o in zip(plants, outcomes[1:])]
    if vertices:  # the nominal plant is a row of its own when the vertices are run
        rows.insert(0, {"run": 0, "plant": "nominal", **{p: nominal[p] for p in sweep.parameters}, **outcomes[0][0],
                        "complete": outcomes[0][3]})
    nominal = {p: nominal[p] for p in sweep.parameters}
    envelope = pd.DataFrame({"time": times, "x_ref": x_ref, "x_nominal": nominal_x,
                             "x_min": np.nanmin(xs, axis=0), "x_max": np.nanmax(xs, axis=0),
                             "x_p05": np.nanpercentile(xs, 5, axis=0), "x_p95": np.nanpercentile(xs, 95, axis=0),
                             "u_min": np.nanmin(us, axis=0), "u_max": np.nanmax(us, axis=0)})
    units = {"run": "-", "plant": "-", **parameter_units(sweep.parameters, dist), **METRIC_UNITS,
             **{k: u for k, (u, _) in END_STOP_COLUMNS.items()}, "complete": "-", **ENVELOPE_UNITS}
    return SweepResult(scenario=scenario.name, controller=controller, runs=pd.DataFrame(rows), envelope=envelope,
                       nominal=nominal, draws=attempts, label=label, seed=seed, units=units)


def _native_outcomes(scenario: Scenario, controller: str, tasks: Sequence[tuple], jobs: int | None = None,
                     scheduler: Any = None, dist: Path = DIST) -> list[tuple[dict, Any, Any, bool]]:
    """harness.analysis.sweep's per-run outcomes (metrics if complete, x and u over all points with NaN after a failure,
    complete) for its tasks (scenario, controller, plant parameters, controller parameters), by the native runner
    in chunks (local pool or Dask)."""
    from harness.simulation.batches import run_chunks
    from harness.simulation.native import METRICS

    sets = [{"plant": dict(t[2]), "controller": dict(t[3])} for t in tasks]
    table = run_chunks(scenario, controller, sets, scheduler=scheduler, jobs=jobs, traces=True, dist=dist)
    n = len(scenario.times())
    nominal_stroke = nominal_parameters(("L",), dist)["L"]
    outcomes = []
    for task, row in zip(tasks, table.itertuples(index=False)):
        x, u = np.full(n, np.nan), np.full(n, np.nan)
        frame = row.trace
        x[:len(frame)], u[:len(frame)] = frame["x"].to_numpy(), frame["u"].to_numpy()
        metrics = {m: getattr(row, m) for m in METRICS} if row.complete else {}
        # the end-stop columns of harness.analysis.sweep._run_one, from the same trace
        contact = end_stop_contact(frame["time"].to_numpy(), frame["x"].to_numpy(), task[2].get("L", nominal_stroke))
        metrics.update(lower_stop_time=contact.lower_time, upper_stop_time=contact.upper_time,
                       first_stop_contact=contact.first_contact)
        outcomes.append((metrics, x, u, bool(row.complete)))
    return outcomes


#: Meaning of the columns of a sweep's CSV files, for their sidecars (units come from SweepResult.units).
SWEEP_DESCRIPTIONS = {
    "run": "index of the plant within its kind (column plant); without vertices the nominal plant is not a row",
    "plant": "nominal, vertex (a corner of the parameter box, harness/analysis/robust_set.py) or draw",
    "complete": "True if the run reached the scenario's end",
    "settling_time": "inf: never settled", "reaching_time": "inf: never reached",
    "lower_stop_time": "time the piston spent on the lower end stop (x = 0)",
    "upper_stop_time": "time the piston spent on the upper end stop (x = L)",
    "first_stop_contact": "time of the first sample on either end stop; empty if none",
    "x_nominal": "x of the nominal plant", "x_min": "minimum of x over the runs", "x_max": "maximum of x over the runs",
    "x_p05": "5th percentile of x over the runs", "x_p95": "95th percentile of x over the runs",
    "u_min": "minimum of u over the runs", "u_max": "maximum of u over the runs",
}


def write_sweep(out_dir: Path, result: SweepResult, stem: str) -> tuple[Path, Path]:
    """Write a sweep's <stem>_runs.csv (one row per drawn plant) and <stem>_envelope.csv (one row per time), each
    with its sidecar; return both CSV paths."""
    paths = []
    for kind, frame, title in (("runs", result.runs, "one row per drawn plant: parameters, metrics, end stops"),
                               ("envelope", result.envelope, "envelope of x and u over the runs, per time")):
        path = out_dir / f"{stem}_{kind}.csv"
        atomic_write(path, lambda f, fr=frame: fr.to_csv(f, index=False, float_format="%.8g"))
        write_csv_metadata(path, list(frame.columns), result.units, SWEEP_DESCRIPTIONS,
                           title=f"sweep {result.scenario} / {result.controller} / {result.label}: {title}")
        paths.append(path)
    return paths[0], paths[1]
