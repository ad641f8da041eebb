"""Batches of native runs in chunks, on a local process pool (default) or a Dask cluster, with resumable output.

run_chunks(scenario, controller, param_sets) splits the parameter sets into chunks (tasks of up to CHUNK_SIZE
runs), runs each with harness.simulation.native.run_batch in a worker and returns one table, ordered by run:

  * local (scheduler=None): a process pool of `jobs` workers on this machine; nothing to start;
  * Dask (scheduler="tcp://host:port" or a distributed.Client): the FMUs and the runner library are shipped once
    per worker by a worker plugin (FmuFiles) that writes them into the worker's local directory;
  * out=FILE (CSV): every finished chunk is written at once as a part file (FILE.parts/part_NNNNN.csv, atomically)
    next to a manifest naming the batch (scenario file, controller, parameter sets, chunk size). A later call
    with the same batch skips the chunks already there (an interrupted run resumes); when all chunks are there
    they are merged into FILE atomically and the parts are removed. A manifest of another batch is an error.

`max_chunks` stops after that many chunks have been written in this call (raising Interrupted): how the tests
interrupt a run, and a way to spread a long batch over several sessions.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import uuid
from collections.abc import Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import pandas as pd

from harness.errors import HarnessError, InputError
from harness.simulation.excavator import DIST, SYSTEM
from harness.simulation.native import LIBRARY, cpu_count, errors_as_objects, library, run_batch
from harness.output.results import atomic_write
from harness.inputs.scenarios import Scenario

CHUNK_SIZE = 200
PLUGIN_NAME = "harness-fmu-files"

#: Dask settings for a cluster that does nothing but these batches, used by `bench` for its LocalClusters and
#: recommended for the workers of a --scheduler cluster (in their Dask config): every scheduler, nanny and worker
#: process otherwise wakes every 20 ms (the event loop's tick monitor), samples the running task's stack every
#: 10 ms (the statistical profiler) and polls memory every 100 ms. Each chunk runs a few hundred ms of C and
#: reports once, so these checks only take CPU from the runs; on a machine with as many cores as workers they
#: take it from the workers themselves (bench measures both configurations).
BATCH_DASK_CONFIG = {
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.profile.enabled": False,
    "distributed.worker.profile.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.scheduler.work-stealing-interval": "1s",
}


class Interrupted(HarnessError):
    """The batch stopped before every chunk was done; the finished chunks are kept for a resume."""


def chunk_bounds(n_runs: int, chunk_size: int | None, workers: int) -> list[tuple[int, int]]:
    """[start, stop) of each chunk: chunk_size runs each (default: CHUNK_SIZE, or fewer so that every worker gets
    at least two chunks of a small batch)."""
    size = chunk_size or max(1, min(CHUNK_SIZE, math.ceil(n_runs / (2 * max(1, workers)))))
    if size < 1:
        raise InputError(f"chunk size must be >= 1, got {size}")
    return [(a, min(a + size, n_runs)) for a in range(0, n_runs, size)]


def _chunk(scenario: Scenario, controller: str, param_sets: list, first: int, traces: bool, dist: str | None,
           runner: str | None) -> pd.DataFrame:
    """One chunk in a worker: run_batch on the FMUs in `dist` (None: the Dask plugin's folder on this worker)."""
    if dist is None:
        from distributed import get_worker

        plugin = get_worker().plugins[PLUGIN_NAME]
        dist, runner = str(plugin.directory), str(plugin.directory / LIBRARY.name)
    table = run_batch(scenario, controller, param_sets, traces=traces, dist=Path(dist),
                      runner=None if runner is None else Path(runner))
    table["run"] += first
    return table


def _plugin_class() -> type:
    from distributed.diagnostics.plugin import WorkerPlugin

    class FmuFiles(WorkerPlugin):
        """Writes the system's FMUs and the runner library into the worker's local directory, once per worker."""

        name = PLUGIN_NAME

        def __init__(self, files: Mapping[str, bytes]) -> None:
            self.files = dict(files)
            self.directory = Path()

        def setup(self, worker: Any) -> None:
            self.directory = Path(worker.local_directory) / "harness_fmus"
            self.directory.mkdir(parents=True, exist_ok=True)
            for name, data in self.files.items():
                tmp = self.directory / f".{name}.tmp"
                tmp.write_bytes(data)
                os.replace(tmp, self.directory / name)

    return FmuFiles


def ship_files(dist: Path = DIST) -> dict[str, bytes]:
    """The bytes of every FMU of the system and of the runner library (built if missing)."""
    library()
    files = {c.fmu: (Path(dist) / c.fmu).read_bytes() for c in SYSTEM.components}
    files[LIBRARY.name] = LIBRARY.read_bytes()
    return files


def _fingerprint(scenario: Scenario, controller: str, param_sets: Sequence, chunk_size: int) -> str:
    text = json.dumps({"scenario": Path(scenario.path).read_text(encoding="utf-8"), "controller": controller,
                       "params": list(param_sets), "chunk": chunk_size}, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _read_part(path: Path) -> pd.DataFrame:
    return errors_as_objects(pd.read_csv(path))


def _write_part(path: Path, table: pd.DataFrame) -> None:
    atomic_write(path, lambda f: table.to_csv(f, index=False))


def run_chunks(scenario: Scenario, controller: str, param_sets: Sequence[Mapping], chunk_size: int | None = None,
               scheduler: Any = None, jobs: int | None = None, traces: bool = False, out: Path | None = None,
               max_chunks: int | None = None, dist: Path = DIST) -> pd.DataFrame:
    """Every run of the batch (see the module docstring); returns the table ordered by run (with `trace` if
    traces, which cannot go to a file)."""
    if traces and out is not None:
        raise InputError("traces are kept in memory only: give either traces or out")
    param_sets = [dict(p) for p in param_sets]
    client = own_client = None
    if scheduler is not None:
        from distributed import Client

        client = scheduler if isinstance(scheduler, Client) else None
        if client is None:
            try:
                client = own_client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        workers = max(1, len(client.scheduler_info().get("workers", {})))
    else:
        workers = jobs or cpu_count()
    bounds = chunk_bounds(len(param_sets), chunk_size, workers)
    size = bounds[0][1] - bounds[0][0] if bounds else 1
    parts_dir = None if out is None else Path(str(out) + ".parts")
    done: dict[int, pd.DataFrame] = {}
    if parts_dir is not None:
        manifest = {"scenario": scenario.name, "controller": controller, "runs": len(param_sets),
                    "chunk_size": size, "fingerprint": _fingerprint(scenario, controller, param_sets, size)}
        parts_dir.mkdir(parents=True, exist_ok=True)
        manifest_path = parts_dir / "manifest.json"
        if manifest_path.is_file():
            if json.loads(manifest_path.read_text(encoding="utf-8")) != manifest:
                raise InputError(f"{parts_dir} holds the parts of another batch: remove it or choose another output")
        else:
            atomic_write(manifest_path, lambda f: f.write(json.dumps(manifest, indent=1)))
        for i in range(len(bounds)):
            part = parts_dir / f"part_{i:05d}.csv"
            if part.is_file():
                done[i] = _read_part(part)
    todo = [i for i in range(len(bounds)) if i not in done]
    written = 0
    try:
        if todo:
            written = _execute(scenario, controller, param_sets, bounds, todo, traces, client, workers, done,
                               parts_dir, max_chunks, dist)
    finally:
        if own_client is not None:
            own_client.close()
    if len(done) < len(bounds):
        raise Interrupted(f"{len(done)} of {len(bounds)} chunks done ({written} in this call); run again to resume"
                          + (f" from {parts_dir}" if parts_dir else ""))
    table = pd.concat([done[i] for i in range(len(bounds))], ignore_index=True) if bounds else pd.DataFrame()
    if bounds:
        errors_as_objects(table)
    if out is not None:
        atomic_write(Path(out), lambda f: table.to_csv(f, index=False))
        shutil.rmtree(parts_dir, ignore_errors=True)
        table = _read_part(Path(out))
    return table


def _result(future: Any, index: int, bounds: list) -> pd.DataFrame:
    """A chunk's table, or HarnessError naming the chunk if its task failed (a lost worker, a broken pool); the
    chunks finished before stay on disk for a resume."""
    try:
        return future.result()
    except HarnessError:
        raise
    except Exception as exc:  # noqa: BLE001 - anything a worker or the pool raises
        a, b = bounds[index]
        raise HarnessError(f"chunk {index} (runs {a}..{b - 1}) failed: {type(exc).__name__}: {exc}") from None


def _execute(scenario: Scenario, controller: str, param_sets: list, bounds: list, todo: list[int], traces: bool,
             client: Any, workers: int, done: dict, parts_dir: Path | None, max_chunks: int | None,
             dist: Path) -> int:
    """Submit the chunks in `todo`; store each finished one in `done` (and as a part file); return how many."""
    written = 0

    def finish(index: int, table: pd.DataFrame) -> None:
        nonlocal written
        if parts_dir is not None:
            _write_part(parts_dir / f"part_{index:05d}.csv", table)
            table = _read_part(parts_dir / f"part_{index:05d}.csv")
        done[index] = table
        written += 1

    args = {i: (scenario, controller, param_sets[bounds[i][0]:bounds[i][1]], bounds[i][0], traces) for i in todo}
    if client is not None:
        from distributed import as_completed

        files = ship_files(dist)
        digest = hashlib.sha256(b"".join(hashlib.sha256(v).digest() for v in files.values())).hexdigest()
        if getattr(client, "_harness_shipped", None) != digest:  # once per client (and so per worker)
            client.register_plugin(_plugin_class()(files))
            client._harness_shipped = digest
        # a key of this call's own: a resume in the same process submits the same chunk indices again, and a key
        # still held by the scheduler for a future the interrupted call cancelled would come back cancelled
        call = uuid.uuid4().hex[:12]
        futures = {client.submit(_chunk, *args[i], None, None, pure=False, key=f"chunk-{i}-{os.getpid()}-{call}"): i
                   for i in todo}
        pending = as_completed(list(futures))
        for future in pending:
            finish(futures[future], _result(future, futures[future], bounds))
            if max_chunks is not None and written >= max_chunks:
                client.cancel([f for f in futures if not f.done()])
                break
        return written
    library()  # built once here, not by every worker
    with ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo)))) as pool:
        futures = {pool.submit(_chunk, *args[i], str(dist), None): i for i in todo}
        remaining = set(futures)
        while remaining:
            finished, remaining = wait(remaining, return_when=FIRST_COMPLETED)
            for future in sorted(finished, key=lambda f: futures[f]):
                finish(futures[future], _result(future, futures[future], bounds))
                if max_chunks is not None and written >= max_chunks:
                    for other in remaining:
                        other.cancel()
                    return written
    return written
