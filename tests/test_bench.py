"""The benchmark command runs and writes exactly its JSON keys (no speed is asserted: numbers are printed)."""
from __future__ import annotations

import json
import statistics
from pathlib import Path

import pytest

from harness.bench import batches, timing
from harness.bench.timing import JSON_KEYS, NATIVE_KEYS, alternated, loop_ratios, run_bench


def test_bench_writes_exactly_the_json_keys(tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every figure of `bench` is measured and written under its key, and the printed and stored ratios follow one
    convention. No speed is asserted, so each figure runs on less work than `bench` gives it (simulations of 1 s
    instead of 10 s, 20 batch runs instead of 200, one SSP run per core instead of 3, a Dask batch of 40 runs in
    chunks of 10 instead of 2000 in chunks of 100, still more chunks than workers): the same code paths, each
    sampler and each round of the alternation still run, and every assertion below is the one of the full run."""
    monkeypatch.setattr(timing, "DURATION", 1.0)
    monkeypatch.setattr(batches, "LOOP_SECONDS", 1.0)
    monkeypatch.setattr(batches, "BATCH_RUNS", 20)
    monkeypatch.setattr(batches, "SSP_RUNS_PER_CORE", 1)
    monkeypatch.setattr(batches, "DASK_RUNS", 40)
    monkeypatch.setattr(batches, "CHUNK", 10)
    path = tmp_path / "bench.json"
    run_bench(path, repeats=1, with_validate=False)
    data = json.loads(path.read_text())
    assert tuple(data) == JSON_KEYS
    assert data["validate_suite_s"] is None
    for key in JSON_KEYS[:5] + NATIVE_KEYS:
        assert data[key] > 0, key
    details = json.loads((tmp_path / "bench.details.json").read_text())
    assert "machine" in details and details["plant_smooth_us_per_step"]["median"] > 0
    printed = capsys.readouterr().out
    assert "closed_loop_us_per_step" in printed and "harness loop / this" in printed
    # one ratio convention: the printed ratio and the details' ratio are both harness loop / simulate_fmu, the
    # median over the alternated rounds
    rounds = zip(details["closed_loop_us_per_step"]["samples"], details["simulate_fmu_plant_us_per_step"]["samples"])
    expected = statistics.median(a / b for a, b in rounds)
    assert details["ratios"]["closed_loop / simulate_fmu_plant_us_per_step"] == pytest.approx(expected)
    line = next(row for row in printed.splitlines() if row.startswith("simulate_fmu_plant_us_per_step"))
    assert float(line.split()[-1]) == pytest.approx(expected, abs=0.006)


def test_ratio_is_the_loop_over_the_other_figure() -> None:
    results = {"closed_loop_us_per_step": {"median": 9.0}, "simulate_fmu_plant_us_per_step": {"median": 24.0},
               "simulate_ssp_us_per_step": None}
    assert loop_ratios(results) == {"simulate_fmu_plant_us_per_step": 9.0 / 24.0}


def test_paired_ratio_is_the_median_of_the_rounds_ratios() -> None:
    """With alternated rounds the ratio pairs each round's figures: a machine twice as fast in one round (both
    figures halved) leaves that round's ratio unchanged, unlike the ratio of the medians."""
    results = {"closed_loop_us_per_step": {"median": 9.0, "samples": [10.0, 5.0, 9.0]},
               "simulate_fmu_plant_us_per_step": {"median": 20.0, "samples": [20.0, 10.0, 30.0]},
               "simulate_ssp_us_per_step": None}
    assert loop_ratios(results) == {"simulate_fmu_plant_us_per_step": 0.5}


def test_alternated_runs_every_sampler_once_per_round_after_a_warm_up() -> None:
    calls: list[str] = []

    def sampler(name: str, value: float):
        return lambda: calls.append(name) or value

    stats = alternated({"a": sampler("a", 1.0), "b": sampler("b", 2.0)}, repeats=3)
    assert calls == ["a", "b"] * 4
    assert stats["a"]["samples"] == [1.0] * 3 and stats["b"]["median"] == 2.0 and stats["b"]["n"] == 3
