"""The benchmark command: it runs and writes exactly its JSON keys, counts the FMUs' instructions deterministically
(cachegrind: a run of N less a run of 1), and judges the instruction and ratio targets (no speed is asserted:
numbers are printed).

The counting tests need valgrind (tests/c/install_tools.sh installs it): missing, they fail under CI (CI=true) and
skip elsewhere, as the C robustness tests do.
"""
from __future__ import annotations

import json
import statistics
from pathlib import Path

import pytest

from harness.bench import batches, timing
from harness.bench.timing import (COUNTED_LOOPS, JSON_KEYS, NATIVE_KEYS, TARGETS, TIMING_KEYS, BenchProgram,
                                  alternated, build_bench_program, instruction_counts, judge, loop_instructions,
                                  loop_ratios, print_table, run_bench, verdict)
from test_c_robustness import missing_tool
from tools import require_tool

#: Short long runs for the tests (seconds under cachegrind): N - 1 iterations each.
SMALL = {"controller_instructions_per_update": 1001, "plant_instructions_per_step": 101,
         "plant_instructions_per_step_smooth": 101}


@pytest.fixture(scope="module")
def program(tmp_path_factory: pytest.TempPathFactory) -> BenchProgram:
    """bench/bench_fmu.c compiled against the dist/ FMUs' libraries."""
    require_tool("cc", "it compiles bench/bench_fmu.c")
    return build_bench_program(tmp_path_factory.mktemp("bench_fmu"))


@pytest.fixture()
def valgrind() -> None:
    """Fail under CI, skip elsewhere, when valgrind is missing."""
    if timing.valgrind_path() is None:
        missing_tool("valgrind is not installed")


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
    run_bench(path, repeats=1, with_validate=False, count_lengths=SMALL)
    data = json.loads(path.read_text())
    assert tuple(data) == JSON_KEYS
    assert data["validate_suite_s"] is None
    for key in TIMING_KEYS[:5] + NATIVE_KEYS:
        assert data[key] > 0, key
    for key in COUNTED_LOOPS:  # counted where valgrind is, null (not a crash) where it is not
        assert (data[key] > 0) if timing.valgrind_path() else (data[key] is None), key
    details = json.loads((tmp_path / "bench.details.json").read_text())
    assert "machine" in details and details["plant_smooth_us_per_step"]["median"] > 0
    assert set(details["targets"]) == set(TARGETS)
    printed = capsys.readouterr().out
    assert "closed_loop_us_per_step" in printed and "harness loop / this" in printed and "instructions" in printed
    # one ratio convention: the printed ratio and the details' ratio are both harness loop / simulate_fmu, the
    # median over the alternated rounds
    rounds = zip(details["closed_loop_us_per_step"]["samples"], details["simulate_fmu_plant_us_per_step"]["samples"])
    expected = statistics.median(a / b for a, b in rounds)
    assert details["ratios"]["closed_loop / simulate_fmu_plant_us_per_step"] == pytest.approx(expected)
    line = next(row for row in printed.splitlines() if row.startswith("simulate_fmu_plant_us_per_step"))
    assert float(line.split("ratio")[0].split()[-1]) == pytest.approx(expected, abs=0.006)
    assert details["targets"]["closed_loop / simulate_fmu_plant_us_per_step"]["value"] == pytest.approx(expected)


def test_instruction_count_is_deterministic_and_plausible(program: BenchProgram, tmp_path: Path,
                                                          valgrind: None) -> None:
    """The same count twice gives the same numbers, raw counts included; one update of the controller is between
    500 and 5000 instructions (three FMI calls, six inputs, the fuzzy law: 1203 when this was written)."""
    first = loop_instructions(program, "controller", 1001, tmp_path)
    second = loop_instructions(program, "controller", 1001, tmp_path)
    assert first == second
    assert 500 < first["difference"] / 1000 < 5000


def test_long_run_less_a_run_of_one_scales_with_the_iterations(program: BenchProgram, tmp_path: Path,
                                                              valgrind: None) -> None:
    """2000 updates take twice the instructions of 1000 once the run of 1 is subtracted: the start-up (loading,
    instantiation, exit: about 190,000 instructions, some 160 updates' worth) is gone from the difference."""
    short = loop_instructions(program, "controller", 1001, tmp_path)
    long = loop_instructions(program, "controller", 2001, tmp_path)
    assert short["difference"] > 0 and long["difference"] > 0
    assert long["difference"] / short["difference"] == pytest.approx(2.0, rel=0.01)


def test_counts_per_iteration_are_plausible(program: BenchProgram, tmp_path: Path, valgrind: None) -> None:
    """instruction_counts divides each difference by N - 1: a controller update is hundreds to thousands of
    instructions, a plant step thousands (its integrator's substeps: about 24,000 on the alternating input, 5,000 on
    the smooth one), and the alternating input costs more than twice the smooth one."""
    counts = instruction_counts(program, tmp_path, SMALL)
    for key, raw in counts.items():
        assert raw is not None and raw["per_iteration"] == raw["difference"] / (raw["n"] - 1), key
    assert 500 < counts["controller_instructions_per_update"]["per_iteration"] < 5000
    smooth = counts["plant_instructions_per_step_smooth"]["per_iteration"]
    assert 1000 < smooth and 2 * smooth < counts["plant_instructions_per_step"]["per_iteration"] < 100_000


def test_without_valgrind_the_counts_are_null_after_one_line(monkeypatch, tmp_path: Path, capsys) -> None:
    monkeypatch.setattr(timing, "valgrind_path", lambda: None)
    dummy = BenchProgram(tmp_path / "none", tmp_path / "c.so", "g", tmp_path / "p.so", "g")
    assert instruction_counts(dummy, tmp_path) == {key: None for key in COUNTED_LOOPS}
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 1 and "valgrind" in printed[0]


def test_verdict_flags_a_count_above_the_limit() -> None:
    controller, plant = TARGETS["controller_instructions_per_update"], TARGETS["plant_instructions_per_step"]
    assert verdict(1300.0, controller) == "met" and verdict(1300.5, controller) == "not met"
    assert verdict(26000.0, plant) == "met" and verdict(26001.0, plant) == "not met"
    assert verdict(None, controller) == "not measured"
    judged = judge({"controller_instructions_per_update": 1400.0, "plant_instructions_per_step": 24300.0,
                    "closed_loop / simulate_fmu_plant_us_per_step": 1.0, "dask_speedup_2_workers": 1.8,
                    "batch_runs_per_s / fmpy_ssp_runs_per_s": 29.0})
    assert judged["controller_instructions_per_update"]["verdict"] == "not met"
    assert judged["plant_instructions_per_step"]["verdict"] == "met"
    assert judged["closed_loop / simulate_fmu_plant_us_per_step"]["verdict"] == "not met"  # strictly below 1
    assert judged["dask_speedup_2_workers"]["verdict"] == "met"  # at least 1.7
    assert judged["batch_runs_per_s / fmpy_ssp_runs_per_s"]["verdict"] == "not met"  # at least 30
    assert judged["closed_loop / simulate_ssp_us_per_step"]["verdict"] == "not measured"


def test_timings_have_no_target_and_counts_stand_beside_them(capsys) -> None:
    """The table gives each C timing its count and judges only the counts and the ratios: a retired time target
    (the controller's 100 ns, the plant's 3.5 us and 1 us, validate's 30 s) prints no verdict."""
    stat = {"median": 1.0, "min": 1.0, "max": 1.0}
    results = {key: stat for key in TIMING_KEYS + ("plant_smooth_us_per_step",)}
    counts = {"controller_instructions_per_update": {"per_iteration": 1400.2},
              "plant_instructions_per_step": {"per_iteration": 24300.0}, "plant_instructions_per_step_smooth": None}
    ratios = {"simulate_fmu_plant_us_per_step": 0.5}
    print_table(results, counts, ratios, judge({**{k: (v and v["per_iteration"]) for k, v in counts.items()},
                                                "closed_loop / simulate_fmu_plant_us_per_step": 0.5}))
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()[1:]}
    assert "1400" in rows["controller_ns_per_update"]
    assert rows["controller_ns_per_update"].endswith("instructions <= 1300: not met")
    assert rows["plant_us_per_step"].endswith("instructions <= 26000: met")
    assert rows["simulate_fmu_plant_us_per_step"].endswith("ratio < 1: met")
    # nothing after the figures: the name, median, min, max (and the smooth plant's missing count)
    assert rows["plant_smooth_us_per_step"].split()[1:] == ["1", "1", "1", "n/a"]
    for key in ("closed_loop_us_per_step", "validate_suite_s"):
        assert rows[key].split()[1:] == ["1", "1", "1"], key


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
