"""The study's one link to a simulation engine: evaluate(batch) -> one row of metrics per run.

Two engines give the same table (the columns of RESULT_COLUMNS): "native" (the default), the C batch runner of
harness/simulation/native.py in chunks on a local process pool (harness.simulation.batches.run_chunks), each chunk's traces reduced
to metrics as it arrives; and "python", the reference loop in the process pool of harness.analysis.sweep (worker_pool /
run_in_worker, one ClosedLoop per worker), each run reduced inside its worker. The native runner reproduces the
Python master bit for bit (tests/test_native.py), so both engines give the same metrics (u_hf_power_fraction to
2e-14).
"""
from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from harness.errors import InputError
from harness.analysis.metrics import compute_metrics, segments
from harness.inputs.scenarios import Scenario
from harness.analysis.sweep import run_in_worker, worker_pool

#: Share of each segment, at its end, over which tail_flip_share looks for an oscillation.
TAIL_SHARE = 0.5


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run: scenario, controller choice ('smc' or 'fsmc'; fuzzy_mode in controller_params
    overrides the choice's law), plant and controller start values."""

    scenario: Scenario
    controller: str
    plant_params: dict = field(default_factory=dict)
    controller_params: dict = field(default_factory=dict)


def tail_flip_share(s: np.ndarray, x_ref: np.ndarray, ratio: int) -> float:
    """Largest over segments of the share of controller samples, in the last TAIL_SHARE of the segment, at which
    sign(s) differs from its sign at the previous controller sample [-]. s is recorded at the plant step and held
    between controller samples, so every `ratio`-th sample is used. A converging loop gives about 0 (s keeps one sign
    or crosses a few times); a period-2T limit cycle gives 1."""
    worst = 0.0
    for seg in segments(x_ref):
        n = seg.stop - seg.start
        tail = s[seg.start + int(round((1.0 - TAIL_SHARE) * n)):seg.stop:ratio]
        if tail.size < 3:
            continue
        signs = np.sign(tail)
        worst = max(worst, float(np.count_nonzero(signs[1:] != signs[:-1]) / (tail.size - 1)))
    return worst


def tail_max_error(x: np.ndarray, x_ref: np.ndarray) -> float:
    """Largest over segments of max |x - x_ref| in the last TAIL_SHARE of the segment [m]: a loop that wanders inside
    a wide boundary layer keeps a large error there even when it does not oscillate."""
    worst = 0.0
    for seg in segments(x_ref):
        start = seg.start + int(round((1.0 - TAIL_SHARE) * (seg.stop - seg.start)))
        worst = max(worst, float(np.max(np.abs(x[start:seg.stop] - x_ref[start:seg.stop]))))
    return worst


def reduce_run(frame: pd.DataFrame, complete: bool, error: str | None, ratio: int) -> dict:
    """One run's recorded frame reduced to: every metric of compute_metrics, tail_flip_share, tail_max_error, x_min
    and x_max [m] (the end stops are at 0 and L), complete, error."""
    out: dict = {"complete": bool(complete), "error": error or ""}
    if complete and len(frame) > 1:
        out.update(compute_metrics(frame))
        out["tail_flip_share"] = tail_flip_share(frame["s"].to_numpy(), frame["x_ref"].to_numpy(), ratio)
        out["tail_max_error"] = tail_max_error(frame["x"].to_numpy(), frame["x_ref"].to_numpy())
        out["x_min"], out["x_max"] = float(frame["x"].min()), float(frame["x"].max())
    return out


def run_metrics(spec: RunSpec) -> dict:
    """Run one spec in this pool worker (Python engine) and reduce it (reduce_run); a parameter value an FMU
    rejects fails this run only, with the reason in its row, as on the native engine."""
    try:
        result = run_in_worker((spec.scenario, spec.controller, spec.plant_params, spec.controller_params))
    except InputError as exc:
        return {"complete": False, "error": str(exc)}
    return reduce_run(result.frame, result.complete, result.error, spec.scenario.ratio)


#: Runs per native chunk whose traces are held in memory at once.
NATIVE_CHUNK = 100


def _native(batch: Sequence[RunSpec], jobs: int | None) -> list[dict]:
    """The batch by the native runner: runs of one scenario and controller together, in chunks of NATIVE_CHUNK."""
    from harness.simulation.batches import run_chunks

    rows: list[dict | None] = [None] * len(batch)
    groups: dict[tuple[int, str], list[int]] = {}
    for i, spec in enumerate(batch):
        groups.setdefault((id(spec.scenario), spec.controller), []).append(i)
    for indices in groups.values():
        scenario, controller = batch[indices[0]].scenario, batch[indices[0]].controller
        for start in range(0, len(indices), NATIVE_CHUNK):
            part = indices[start:start + NATIVE_CHUNK]
            sets = [{"plant": dict(batch[i].plant_params), "controller": dict(batch[i].controller_params)}
                    for i in part]
            table = run_chunks(scenario, controller, sets, jobs=jobs, traces=True)
            for i, row in zip(part, table.itertuples(index=False)):
                error = None if row.complete else (row.error or row.status)
                rows[i] = reduce_run(row.trace, bool(row.complete), error, scenario.ratio)
    return [r for r in rows if r is not None]


RESULT_COLUMNS = ("complete", "error", "settling_time", "overshoot", "steady_state_error", "iae", "rms_error",
                  "reaching_time", "max_abs_u", "u_total_variation", "u_hf_power_fraction", "s_sign_changes",
                  "tail_flip_share", "tail_max_error", "x_min", "x_max")


def evaluate(batch: Sequence[RunSpec], pool: ProcessPoolExecutor | None = None, jobs: int | None = None,
             engine: str = "native") -> pd.DataFrame:
    """Metrics of every run of the batch, one row per spec in batch order, columns RESULT_COLUMNS (metrics NaN for
    an incomplete run). engine "native": the C batch runner; "python": the reference loop, in `pool` (a
    harness.analysis.sweep.worker_pool) if given, else in a pool of its own."""
    if engine == "native":
        return pd.DataFrame(_native(batch, jobs), columns=list(RESULT_COLUMNS))
    own = pool is None
    pool = worker_pool(jobs) if own else pool
    try:
        rows = list(pool.map(run_metrics, batch, chunksize=max(1, len(batch) // (8 * (jobs or 2)))))
    finally:
        if own:
            pool.shutdown()
    return pd.DataFrame(rows, columns=list(RESULT_COLUMNS))
