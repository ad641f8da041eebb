"""Chunked native batches: local process pool, a Dask LocalCluster with 2 workers, resumable table output; and the
native engine of the sweeps against the Python one."""
from __future__ import annotations

import numpy as np
import pytest

from harness.simulation.batches import Interrupted, chunk_bounds, run_chunks
from harness.errors import InputError
from harness.simulation.native import METRICS, run_batch
from harness.inputs.scenarios import load_scenario
from harness.analysis.sweep import run_sweep
from tools import require_module

B_HAT = 206294.3672391279
BOUNDARY_LAYER = {"phi_bl": 50.0, "sigma_phi": 50 * B_HAT}


@pytest.fixture(scope="module")
def batch():
    """Two dozen short runs (2 s at a 10 ms controller period), one of them a bad parameter set."""
    scenario = load_scenario("free_motion_10ms")
    sets = [{"plant": {"M": 700.0 + 25.0 * i}, "controller": BOUNDARY_LAYER} for i in range(24)]
    sets[5] = {"plant": {"M": -1.0}}
    return scenario, sets


@pytest.fixture(scope="module")
def reference(batch):
    scenario, sets = batch
    return run_batch(scenario, "fsmc", sets)


@pytest.fixture(scope="module")
def client():
    distributed = require_module("distributed", "the dask cluster of these tests (requirements.txt)")
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0") as cluster:
        with distributed.Client(cluster) as c:
            yield c


def test_chunks_cover_every_run_once():
    bounds = chunk_bounds(1001, None, 2)
    assert bounds[0] == (0, 200) and bounds[-1] == (1000, 1001)
    assert sum(b - a for a, b in bounds) == 1001
    assert chunk_bounds(24, None, 2) == [(0, 6), (6, 12), (12, 18), (18, 24)]


def test_local_pool_equals_one_process(batch, reference):
    scenario, sets = batch
    table = run_chunks(scenario, "fsmc", sets, chunk_size=5, jobs=2)
    assert table.equals(reference)
    assert not table.loc[5, "complete"] and "rejected M = -1.0" in table.loc[5, "error"]
    assert table["run"].tolist() == list(range(24))


def test_dask_local_cluster_equals_local_pool(batch, reference, client):
    scenario, sets = batch
    assert len(client.scheduler_info()["workers"]) == 2
    table = run_chunks(scenario, "fsmc", sets, chunk_size=5, scheduler=client)
    assert table.equals(reference)
    assert table[list(METRICS)].notna().sum().sum() == 23 * len(METRICS)


def test_interrupted_batch_resumes_to_the_same_table(batch, reference, tmp_path):
    scenario, sets = batch
    out = tmp_path / "batch.csv"
    with pytest.raises(Interrupted, match="2 of 5 chunks"):
        run_chunks(scenario, "fsmc", sets, chunk_size=5, jobs=2, out=out, max_chunks=2)
    parts = sorted(p.name for p in (tmp_path / "batch.csv.parts").glob("part_*.csv"))
    assert len(parts) == 2 and not out.exists()
    kept = {p: (tmp_path / "batch.csv.parts" / p).read_bytes() for p in parts}
    with pytest.raises(Interrupted, match="3 of 5 chunks done \\(1 in this call\\)"):
        run_chunks(scenario, "fsmc", sets, chunk_size=5, jobs=2, out=out, max_chunks=1)
    for name, data in kept.items():  # finished chunks are not run again
        assert (tmp_path / "batch.csv.parts" / name).read_bytes() == data
    table = run_chunks(scenario, "fsmc", sets, chunk_size=5, jobs=2, out=out)
    assert table.equals(reference)
    assert out.is_file() and not (tmp_path / "batch.csv.parts").exists()


def test_dask_resume_after_interruption(batch, reference, client, tmp_path):
    scenario, sets = batch
    out = tmp_path / "dask.csv"
    with pytest.raises(Interrupted):
        run_chunks(scenario, "fsmc", sets, chunk_size=6, scheduler=client, out=out, max_chunks=1)
    assert not out.exists()
    assert run_chunks(scenario, "fsmc", sets, chunk_size=6, scheduler=client, out=out).equals(reference)


def test_parts_of_another_batch_are_refused(batch, tmp_path):
    scenario, sets = batch
    out = tmp_path / "batch.csv"
    with pytest.raises(Interrupted):
        run_chunks(scenario, "fsmc", sets, chunk_size=5, jobs=1, out=out, max_chunks=1)
    with pytest.raises(InputError, match="another batch"):
        run_chunks(scenario, "smc", sets, chunk_size=5, jobs=1, out=out)


def test_native_sweep_equals_python_sweep():
    scenario = load_scenario("digging")
    native = run_sweep(scenario, "smc", runs=3, jobs=2, progress=False, engine="native")
    python = run_sweep(scenario, "smc", runs=3, jobs=2, progress=False, engine="python")
    assert native.envelope.equals(python.envelope)
    exact = [c for c in python.runs.columns if c != "u_hf_power_fraction"]
    assert native.runs[exact].equals(python.runs[exact])
    assert np.allclose(native.runs["u_hf_power_fraction"], python.runs["u_hf_power_fraction"], rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="unknown engine"):
        run_sweep(scenario, "smc", runs=1, engine="fortran")


def test_sweep_command_engines_write_the_same_runs(tmp_path):
    from harness.cli.main import main

    import pandas as pd

    # --draws-only: the 256 vertices of digging's 8-parameter box are plants like the draws (the same run
    # specification, other parameter values); the nominal run and the 2 draws prove the engines agree
    args = ["sweep", "digging", "--runs", "2", "--draws-only", "--controller", "smc", "--jobs", "2"]
    assert main([*args, "--out", str(tmp_path / "native")]) == 0
    assert main([*args, "--engine", "python", "--out", str(tmp_path / "python")]) == 0
    name = "sweep_digging_literal_smc_envelope.csv"  # the default parameter set, literal
    assert (tmp_path / "native" / name).read_text() == (tmp_path / "python" / name).read_text()
    runs = [pd.read_csv(tmp_path / d / "sweep_digging_literal_smc_runs.csv").drop(columns="u_hf_power_fraction")
            for d in ("native", "python")]
    assert runs[0].equals(runs[1])
    with pytest.raises(SystemExit) as exc:
        main([*args, "--engine", "fortran"])
    assert exc.value.code == 2


def test_failing_chunks_keep_the_finished_ones(batch, reference, tmp_path):
    """Chunks that fail (here: workers that find no FMUs) raise one clean error; the chunk finished earlier stays
    and the batch resumes from it."""
    scenario, sets = batch
    out, empty = tmp_path / "batch.csv", tmp_path / "no_fmus"
    empty.mkdir()
    with pytest.raises(Interrupted):
        run_chunks(scenario, "fsmc", sets, chunk_size=8, jobs=1, out=out, max_chunks=1)
    first = (tmp_path / "batch.csv.parts" / "part_00000.csv").read_bytes()
    with pytest.raises(InputError, match="FMU not found"):
        run_chunks(scenario, "fsmc", sets, chunk_size=8, jobs=2, out=out, dist=empty)
    assert (tmp_path / "batch.csv.parts" / "part_00000.csv").read_bytes() == first and not out.exists()
    assert run_chunks(scenario, "fsmc", sets, chunk_size=8, jobs=2, out=out).equals(reference)
