"""`python -m harness bench`: how fast the FMUs and the harness are, measured side by side in one run.

`--json FILE` writes the six medians of JSON_KEYS (and nothing else) to FILE, and the machine and the min/max of
every figure to FILE's stem + ".details.json".

Figures (each the median of several repetitions, with min and max):
  controller_ns_per_update       C API: fmi2SetReal(6 inputs) + fmi2GetReal(u) + fmi2DoStep of fsmc, per update
  plant_us_per_step              C API: fmi2SetReal(u) + fmi2DoStep(1 ms) + fmi2GetReal(4 outputs), u alternating
                                 +-0.16 V every step (the chattering worst case of the paper's 1 ms loop)
  plant_smooth_us_per_step       the same with u = 0.4 sin(2 pi 2 t) V (printed; not one of the JSON keys)
  closed_loop_us_per_step        the harness's master loop, both FMUs, 1 ms, 10 s (10,000 steps), literal FSMC
  simulate_fmu_plant_us_per_step fmpy.simulate_fmu driving the plant alone, 1 ms, 10 s, with the closed loop's u
                                 as a tabulated input
  simulate_ssp_us_per_step       fmpy.ssp.simulate_ssp of dist/excavator_axis.ssp, 1 ms, 10 s
  validate_suite_s               wall time of `python -m harness validate` (one run)

Ratio convention (the same in the printed table, in FILE's stem + ".details.json" under "ratios", and in the
README): the harness loop's time per step divided by the other figure's, closed_loop / simulate_fmu_plant and
closed_loop / simulate_ssp (below 1: the harness loop is faster). The three are measured in alternated rounds
(one run of each per round) and the ratio is the median of the rounds' ratios, so that a change of the machine's
speed between figures does not enter it.
"""
from __future__ import annotations

import dataclasses
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from harness.bench.batches import KEYS as NATIVE_KEYS, native_benchmarks, print_table as print_native_table
from harness.errors import HarnessError
from harness.paths import ROOT
from harness.simulation.excavator import DIST, ClosedLoop
from harness.inputs.scenarios import load_scenario

JSON_KEYS = ("closed_loop_us_per_step", "simulate_fmu_plant_us_per_step", "simulate_ssp_us_per_step",
             "controller_ns_per_update", "plant_us_per_step", "validate_suite_s")
JSON_KEYS += NATIVE_KEYS  # the native runner, batches, fmpy's SSP master, Dask: harness/bench/batches.py
BENCH_SOURCE = ROOT / "bench" / "bench_fmu.c"
DURATION = 10.0
STEP = 1e-3


def machine() -> str:
    """CPU model, core count and Python version of this machine."""
    model = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def _stats(samples: list[float]) -> dict[str, float]:
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples), "n": len(samples)}


def c_benchmarks(work: Path) -> dict[str, dict[str, float]]:
    """Compile bench/bench_fmu.c and run it on the shared libraries inside dist/*.fmu."""
    libs = {}
    for ident in ("fsmc", "hydraulic_axis"):
        with zipfile.ZipFile(DIST / f"{ident}.fmu") as fmu:
            libs[ident] = work / f"{ident}.so"
            libs[ident].write_bytes(fmu.read(f"binaries/linux64/{ident}.so"))
            text = fmu.read("modelDescription.xml").decode()
            libs[ident + "_guid"] = text.split('guid="', 1)[1].split('"', 1)[0]
    exe = work / "bench_fmu"
    cmd = ["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", f"-I{ROOT / 'fmu_src' / 'include'}",
           str(BENCH_SOURCE), "-o", str(exe), "-ldl", "-lm"]
    build = subprocess.run(cmd, capture_output=True, text=True)
    if build.returncode != 0:
        raise HarnessError(f"compiling {BENCH_SOURCE.name} failed:\n{build.stderr}")
    run = subprocess.run([str(exe), str(libs["fsmc"]), libs["fsmc_guid"], str(libs["hydraulic_axis"]),
                          libs["hydraulic_axis_guid"]], capture_output=True, text=True)
    if run.returncode != 0:
        raise HarnessError(f"bench_fmu failed:\n{run.stderr}")
    data = json.loads(run.stdout)
    return {k: {"median": v["median"], "min": v["min"], "max": v["max"], "n": 7}
            for k, v in data.items() if isinstance(v, dict)}


Sampler = Callable[[], float]


def closed_loop_sampler(loop: ClosedLoop) -> tuple[Sampler, np.ndarray]:
    """One timing of the harness loop per call (us per step), and the u trace of its warm-up run."""
    scenario = dataclasses.replace(load_scenario("free_motion"), duration=DURATION)
    u = loop.run(scenario, "fsmc").frame["u"].to_numpy()  # warm-up

    def sample() -> float:
        start = time.perf_counter()
        loop.run(scenario, "fsmc")
        return (time.perf_counter() - start) / scenario.n_steps * 1e6

    return sample, u


def simulate_fmu_plant_sampler(u: np.ndarray) -> Sampler:
    """One timing per call of fmpy.simulate_fmu on the plant alone with u tabulated (held per step), us per step."""
    from fmpy import simulate_fmu

    times = np.arange(len(u)) * STEP
    signal = np.zeros(len(u), dtype=[("time", np.float64), ("u", np.float64), ("F_ext", np.float64)])
    signal["time"], signal["u"] = times, u

    def sample() -> float:
        start = time.perf_counter()
        simulate_fmu(str(DIST / "hydraulic_axis.fmu"), stop_time=DURATION, step_size=STEP, output_interval=STEP,
                     input=signal, fmi_type="CoSimulation")
        return (time.perf_counter() - start) / round(DURATION / STEP) * 1e6

    return sample


def simulate_ssp_sampler() -> Sampler | None:
    """One timing per call of fmpy.ssp.simulate_ssp on dist/excavator_axis.ssp (us per step), or None if it does
    not exist."""
    ssp = DIST / "excavator_axis.ssp"
    if not ssp.is_file():
        return None
    from fmpy.ssp.simulation import simulate_ssp as run_ssp

    def sample() -> float:
        start = time.perf_counter()
        run_ssp(str(ssp), stop_time=DURATION, step_size=STEP)
        return (time.perf_counter() - start) / round(DURATION / STEP) * 1e6

    return sample


def alternated(samplers: dict[str, Sampler], repeats: int) -> dict[str, dict]:
    """Each sampler once per round, after one warm-up round, for `repeats` rounds: the figures of a round are taken
    within seconds of each other, so a change of this machine's speed (it moves by tens of percent from minute to
    minute) hits every figure of the round alike. Stats per key, with the rounds' samples under 'samples'."""
    samples: dict[str, list[float]] = {key: [] for key in samplers}
    for round_ in range(repeats + 1):
        for key, sample in samplers.items():
            value = sample()
            if round_ > 0:
                samples[key].append(value)
    return {key: {**_stats(values), "samples": values} for key, values in samples.items()}


def validate_suite() -> dict[str, float]:
    """Wall time of one `python -m harness validate` into a temporary folder."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "harness", "validate", "--out", str(Path(tmp) / "out")],
                              cwd=ROOT, capture_output=True, text=True)
        elapsed = time.perf_counter() - start
    if proc.returncode not in (0, 1):
        raise HarnessError(f"validate failed to run:\n{proc.stderr[-2000:]}")
    return {"median": elapsed, "min": elapsed, "max": elapsed, "n": 1}


#: The figures compared with the harness loop (see "Ratio convention").
COMPARED = ("simulate_fmu_plant_us_per_step", "simulate_ssp_us_per_step")


def loop_ratios(results: dict) -> dict[str, float]:
    """closed_loop_us_per_step / each COMPARED figure that was measured: the median of the per-round ratios when
    both were measured in alternated rounds ('samples'), else the ratio of the medians."""
    loop = results["closed_loop_us_per_step"]
    ratios = {}
    for key in COMPARED:
        other = results.get(key)
        if other is None:
            continue
        if len(loop.get("samples", ())) == len(other.get("samples", ())) > 0:
            ratios[key] = statistics.median(a / b for a, b in zip(loop["samples"], other["samples"]))
        else:
            ratios[key] = loop["median"] / other["median"]
    return ratios


def run_bench(json_path: Path | None = None, repeats: int = 5, with_validate: bool = True) -> dict:
    """Run every benchmark, print the table, and write the medians as JSON with the keys JSON_KEYS."""
    results: dict[str, dict[str, float] | None] = {}
    with tempfile.TemporaryDirectory() as tmp:
        results.update(c_benchmarks(Path(tmp)))
    with ClosedLoop() as loop:
        loop_sample, u = closed_loop_sampler(loop)
        samplers = {"closed_loop_us_per_step": loop_sample,
                    "simulate_fmu_plant_us_per_step": simulate_fmu_plant_sampler(u)}
        ssp = simulate_ssp_sampler()
        if ssp is not None:
            samplers["simulate_ssp_us_per_step"] = ssp
        results.update(alternated(samplers, repeats))
    results.setdefault("simulate_ssp_us_per_step", None)
    results["validate_suite_s"] = validate_suite() if with_validate else None
    native = native_benchmarks(repeats)
    results.update(native)
    ratios = loop_ratios(results)
    print(f"machine: {machine()}")
    rows = (*JSON_KEYS[:5], "plant_smooth_us_per_step", JSON_KEYS[5])
    print(f"{'benchmark':34s} {'median':>10s} {'min':>10s} {'max':>10s}  {'harness loop / this':>19s}")
    for key in rows:
        stat = results.get(key)
        if stat is None:
            print(f"{key:34s} {'n/a':>10s}")
            continue
        ratio = f"{ratios[key]:19.2f}" if key in ratios else ""
        print(f"{key:34s} {stat['median']:10.4g} {stat['min']:10.4g} {stat['max']:10.4g}  {ratio}")
    print_native_table(native)
    medians = {k: (None if results.get(k) is None else results[k]["median"]) for k in JSON_KEYS}
    if json_path is not None:  # exactly the keys JSON_KEYS; the machine and min/max go next to it
        from harness.output.results import write_json
        write_json(json_path, medians)
        write_json(json_path.with_name(json_path.stem + ".details.json"),
                   {"machine": machine(), **results, "ratios": {f"closed_loop / {k}": v for k, v in ratios.items()}})
    return medians
