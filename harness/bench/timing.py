"""`python -m harness bench`: how fast the FMUs and the harness are, measured side by side in one run, and how
many instructions the FMUs' C code executes, counted.

`--json FILE` writes the figures of JSON_KEYS (and nothing else) to FILE: the median of each timing, the count of
each instruction figure; and the machine, the min/max of every timing, the raw counts and the targets' verdicts to
FILE's stem + ".details.json".

Timings (each the median of several repetitions, with min and max; they move with this machine's load):
  controller_ns_per_update       C API: fmi2SetReal(6 inputs) + fmi2GetReal(u) + fmi2DoStep of fsmc, per update
  plant_us_per_step              C API: fmi2SetReal(u) + fmi2DoStep(1 ms) + fmi2GetReal(4 outputs), u alternating
                                 +-0.16 V every step (the chattering worst case of the paper's 1 ms loop)
  plant_smooth_us_per_step       the same with u = 0.4 sin(2 pi 2 t) V (printed; not one of the JSON keys)
  closed_loop_us_per_step        the harness's master loop, both FMUs, 1 ms, 10 s (10,000 steps), literal FSMC
  simulate_fmu_plant_us_per_step fmpy.simulate_fmu driving the plant alone, 1 ms, 10 s, with the closed loop's u
                                 as a tabulated input
  simulate_ssp_us_per_step       fmpy.ssp.simulate_ssp of dist/excavator_axis.ssp, 1 ms, 10 s
  validate_suite_s               wall time of `python -m harness validate` (one run)

Instruction counts (deterministic: the same binaries on the same machine give the same count, whatever the load):
  controller_instructions_per_update  the controller loop of bench/bench_fmu.c (the same calls as
                                      controller_ns_per_update), instructions per update
  plant_instructions_per_step         its plant loop, u alternating (as plant_us_per_step), instructions per step
  plant_instructions_per_step_smooth  its plant loop, smooth u (as plant_smooth_us_per_step), per step
Each is valgrind's cachegrind count (Ir: every instruction the process executes, in the program, the FMU's
library, libm and libc, and the dynamic loader) of `bench_fmu ... LOOP N` less that of `bench_fmu ... LOOP 1`,
divided by N - 1 (COUNT_LENGTHS: N = 100,001 updates, 5,001 steps): the start-up, dlopen, instantiation,
initialization, the first iteration and the exit are in both runs and cancel, what is left is N - 1 iterations of
the loop, the benchmark's own loop code (a few dozen instructions) included. Without valgrind the three are null
and `bench` says so in one line.

Targets (TARGETS; the printed table and FILE's stem + ".details.json" under "targets" give each verdict): the
controller's and the plant's (alternating u) instructions, the harness loop's ratios to simulate_fmu and
simulate_ssp, and the native runner's three ratios (harness/bench/batches.py). The timings have no target: they
are printed as measurements.

Ratio convention (the same in the printed table, in FILE's stem + ".details.json" under "ratios", and in
docs/performance.md): the harness loop's time per step divided by the other figure's, closed_loop /
simulate_fmu_plant and closed_loop / simulate_ssp (below 1: the harness loop is faster). The three are measured in
alternated rounds (one run of each per round) and the ratio is the median of the rounds' ratios, so that a change
of the machine's speed between figures does not enter it.
"""
from __future__ import annotations

import dataclasses
import json
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from harness.bench.batches import KEYS as NATIVE_KEYS, native_benchmarks, native_ratios
from harness.bench.batches import print_table as print_native_table
from harness.errors import HarnessError
from harness.paths import ROOT
from harness.simulation.excavator import DIST, ClosedLoop
from harness.inputs.scenarios import load_scenario

#: The instruction counts (see the module docstring), each -> the loop of bench/bench_fmu.c it counts.
COUNTED_LOOPS = {"controller_instructions_per_update": "controller", "plant_instructions_per_step": "plant",
                 "plant_instructions_per_step_smooth": "plant_smooth"}
#: The long run's length N of each count: N - 1 iterations are counted.
COUNT_LENGTHS = {"controller_instructions_per_update": 100_001, "plant_instructions_per_step": 5_001,
                 "plant_instructions_per_step_smooth": 5_001}
#: The C timing each count is printed next to.
COUNT_OF_TIMING = {"controller_ns_per_update": "controller_instructions_per_update",
                   "plant_us_per_step": "plant_instructions_per_step",
                   "plant_smooth_us_per_step": "plant_instructions_per_step_smooth"}
TIMING_KEYS = ("closed_loop_us_per_step", "simulate_fmu_plant_us_per_step", "simulate_ssp_us_per_step",
               "controller_ns_per_update", "plant_us_per_step", "validate_suite_s")
JSON_KEYS = TIMING_KEYS + tuple(COUNTED_LOOPS)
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


@dataclasses.dataclass(frozen=True)
class BenchProgram:
    """bench/bench_fmu.c compiled, and the two FMUs' shared libraries and GUIDs it is run on."""
    exe: Path
    controller: Path
    controller_guid: str
    plant: Path
    plant_guid: str

    def command(self, *extra: str) -> list[str]:
        """The program's command line: the timing form without `extra`, the counting form with LOOP N."""
        return [str(self.exe), str(self.controller), self.controller_guid, str(self.plant), self.plant_guid, *extra]


def build_bench_program(work: Path) -> BenchProgram:
    """Compile bench/bench_fmu.c into `work` and extract the shared libraries of dist/fsmc.fmu and
    dist/hydraulic_axis.fmu next to it."""
    libs: dict[str, Path] = {}
    guids: dict[str, str] = {}
    for ident in ("fsmc", "hydraulic_axis"):
        with zipfile.ZipFile(DIST / f"{ident}.fmu") as fmu:
            libs[ident] = work / f"{ident}.so"
            libs[ident].write_bytes(fmu.read(f"binaries/linux64/{ident}.so"))
            text = fmu.read("modelDescription.xml").decode()
            guids[ident] = text.split('guid="', 1)[1].split('"', 1)[0]
    exe = work / "bench_fmu"
    cmd = ["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", f"-I{ROOT / 'fmu_src' / 'include'}",
           str(BENCH_SOURCE), "-o", str(exe), "-ldl", "-lm"]
    build = subprocess.run(cmd, capture_output=True, text=True)
    if build.returncode != 0:
        raise HarnessError(f"compiling {BENCH_SOURCE.name} failed:\n{build.stderr}")
    return BenchProgram(exe, libs["fsmc"], guids["fsmc"], libs["hydraulic_axis"], guids["hydraulic_axis"])


def c_benchmarks(program: BenchProgram) -> dict[str, dict[str, float]]:
    """The three C timings (controller_ns_per_update, plant_us_per_step, plant_smooth_us_per_step): one run of the
    program's timing form, each figure the median, min and max of its 7 repetitions."""
    run = subprocess.run(program.command(), capture_output=True, text=True)
    if run.returncode != 0:
        raise HarnessError(f"bench_fmu failed:\n{run.stderr}")
    data = json.loads(run.stdout)
    return {k: {"median": v["median"], "min": v["min"], "max": v["max"], "n": 7}
            for k, v in data.items() if isinstance(v, dict)}


def valgrind_path() -> str | None:
    """The valgrind executable on PATH, or None."""
    return shutil.which("valgrind")


def cachegrind_instructions(command: list[str], out_file: Path) -> int:
    """The instructions one run of `command` executes in all (cachegrind's Ir total: the program, its libraries and
    the dynamic loader), from valgrind --tool=cachegrind --cache-sim=no, its counts written to `out_file`."""
    valgrind = valgrind_path()
    if valgrind is None:
        raise HarnessError("valgrind is not installed")
    run = subprocess.run([valgrind, "--tool=cachegrind", "--cache-sim=no", f"--cachegrind-out-file={out_file}",
                          *command], capture_output=True, text=True)
    if run.returncode != 0:
        raise HarnessError(f"cachegrind of {' '.join(command[-2:])} failed:\n{run.stderr[-2000:]}")
    for line in out_file.read_text().splitlines():
        if line.startswith("summary:"):
            return int(line.split()[1])
    raise HarnessError(f"{out_file.name}: no summary line")


def loop_instructions(program: BenchProgram, loop: str, n: int, work: Path) -> dict[str, int]:
    """The instructions of n - 1 iterations of `loop` alone: the count of the program's run of n iterations less
    that of its run of 1 (start-up, loading, instantiation and exit cancel). Keys: n, instructions_n,
    instructions_1, difference."""
    if n < 2:
        raise ValueError(f"the long run needs at least 2 iterations, not {n}")
    counts = [cachegrind_instructions(program.command(loop, str(k)), work / f"cachegrind.{loop}.{k}.out")
              for k in (n, 1)]
    return {"n": n, "instructions_n": counts[0], "instructions_1": counts[1], "difference": counts[0] - counts[1]}


def instruction_counts(program: BenchProgram, work: Path,
                       lengths: dict[str, int] | None = None) -> dict[str, dict[str, float] | None]:
    """Each instruction figure of COUNTED_LOOPS (see the module docstring): 'per_iteration' is the difference of
    loop_instructions over n - 1, beside its raw counts; lengths overrides COUNT_LENGTHS. Every figure is None,
    after one line that says so, when valgrind is not installed."""
    lengths = {**COUNT_LENGTHS, **(lengths or {})}
    if valgrind_path() is None:
        print("valgrind not found: instruction counts not made (null in the JSON; install valgrind to count them)")
        return {key: None for key in COUNTED_LOOPS}
    counts: dict[str, dict[str, float] | None] = {}
    for key, loop in COUNTED_LOOPS.items():
        raw = loop_instructions(program, loop, lengths[key], work)
        counts[key] = {"per_iteration": raw["difference"] / (raw["n"] - 1), **raw}
    return counts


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


@dataclasses.dataclass(frozen=True)
class Target:
    """A figure's target: met when the figure's value `op` `limit` holds (`shown`: the limit as printed)."""
    op: str
    limit: float
    shown: str

    def met(self, value: float) -> bool:
        """Whether `value` meets this target."""
        if self.op == "<":
            return value < self.limit
        if self.op == "<=":
            return value <= self.limit
        if self.op == ">=":
            return value >= self.limit
        raise ValueError(f"unknown comparison {self.op!r}")

    def __str__(self) -> str:
        return f"{self.op} {self.shown}"


#: The targets, by the name of the figure they judge: the two instruction counts (per update, per step of the
#: alternating input), the harness loop's two ratios (loop_ratios) and the native runner's three
#: (harness.bench.batches.native_ratios). The timings have none.
TARGETS: dict[str, Target] = {
    "controller_instructions_per_update": Target("<=", 1300.0, "1300"),
    "plant_instructions_per_step": Target("<=", 26000.0, "26000"),
    "closed_loop / simulate_fmu_plant_us_per_step": Target("<", 1.0, "1"),
    "closed_loop / simulate_ssp_us_per_step": Target("<=", 1.0 / 3.0, "1/3"),
    "native_loop / native_fmus_us_per_step": Target("<=", 1.3, "1.3"),
    "batch_runs_per_s / fmpy_ssp_runs_per_s": Target(">=", 30.0, "30"),
    "dask_speedup_2_workers": Target(">=", 1.7, "1.7"),
}


def verdict(value: float | None, target: Target) -> str:
    """'met' or 'not met' for a measured value, 'not measured' for None."""
    if value is None:
        return "not measured"
    return "met" if target.met(value) else "not met"


def judge(values: dict[str, float | None]) -> dict[str, dict]:
    """Every target of TARGETS against values[name] (missing: not measured): its value, the target as printed and
    the verdict, by name."""
    return {name: {"value": values.get(name), "target": str(target), "verdict": verdict(values.get(name), target)}
            for name, target in TARGETS.items()}


def target_values(counts: dict[str, dict | None], ratios: dict[str, float],
                  native_ratio_values: dict[str, float | None]) -> dict[str, float | None]:
    """The values TARGETS judges: the per-iteration instruction counts, the harness loop's ratios under
    'closed_loop / KEY' and the native runner's ratios."""
    values: dict[str, float | None] = {key: (None if c is None else c["per_iteration"]) for key, c in counts.items()}
    values.update({f"closed_loop / {key}": value for key, value in ratios.items()})
    values.update(native_ratio_values)
    return values


def _target_cell(name: str, verdicts: dict[str, dict]) -> str:
    if name not in verdicts:
        return ""
    return f"{verdicts[name]['target']}: {verdicts[name]['verdict']}"


def print_table(results: dict, counts: dict[str, dict | None], ratios: dict[str, float],
                verdicts: dict[str, dict]) -> None:
    """The timings with their min and max, each C timing's instruction count beside it, the harness loop's ratios,
    and the target and verdict of each figure that has one (the instruction counts and the ratios)."""
    print(f"{'benchmark':34s} {'median':>10s} {'min':>10s} {'max':>10s} {'instructions':>12s} "
          f"{'harness loop / this':>19s}  target")
    rows = ("closed_loop_us_per_step", "simulate_fmu_plant_us_per_step", "simulate_ssp_us_per_step",
            "controller_ns_per_update", "plant_us_per_step", "plant_smooth_us_per_step", "validate_suite_s")
    for key in rows:
        stat = results.get(key)
        count_key = COUNT_OF_TIMING.get(key)
        instructions = ""
        if count_key is not None:
            count = counts.get(count_key)
            instructions = "n/a" if count is None else f"{count['per_iteration']:.0f}"
        ratio = f"{ratios[key]:.2f}" if key in ratios else ""
        target = _target_cell(count_key, verdicts) if count_key else _target_cell(f"closed_loop / {key}", verdicts)
        if target and count_key:
            target = "instructions " + target
        elif target:
            target = "ratio " + target
        cells = ("n/a", "", "") if stat is None else (f"{stat['median']:.4g}", f"{stat['min']:.4g}",
                                                      f"{stat['max']:.4g}")
        print(f"{key:34s} {cells[0]:>10s} {cells[1]:>10s} {cells[2]:>10s} {instructions:>12s} {ratio:>19s}  "
              f"{target}".rstrip())


def run_bench(json_path: Path | None = None, repeats: int = 5, with_validate: bool = True,
              count_lengths: dict[str, int] | None = None) -> dict:
    """Run every benchmark and instruction count, print the table, and write the figures as JSON with the keys
    JSON_KEYS (count_lengths: the long runs' lengths, COUNT_LENGTHS unless given). Returns that JSON's content."""
    results: dict[str, dict[str, float] | None] = {}
    with tempfile.TemporaryDirectory() as tmp:
        program = build_bench_program(Path(tmp))
        results.update(c_benchmarks(program))
        counts = instruction_counts(program, Path(tmp), count_lengths)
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
    native_ratio_values = native_ratios(native)
    verdicts = judge(target_values(counts, ratios, native_ratio_values))
    print(f"machine: {machine()}")
    print_table(results, counts, ratios, verdicts)
    print_native_table(native, {name: _target_cell(name, verdicts) for name in native_ratio_values})
    figures = {k: (None if results.get(k) is None else results[k]["median"]) for k in TIMING_KEYS}
    figures.update({k: (None if c is None else c["per_iteration"]) for k, c in counts.items()})
    figures.update({k: (None if results.get(k) is None else results[k]["median"]) for k in NATIVE_KEYS})
    figures = {k: figures[k] for k in JSON_KEYS}
    if json_path is not None:  # exactly the keys JSON_KEYS; the machine, min/max, raw counts, verdicts beside it
        from harness.output.results import write_json
        write_json(json_path, figures)
        write_json(json_path.with_name(json_path.stem + ".details.json"),
                   {"machine": machine(), **results, **counts,
                    "ratios": {f"closed_loop / {k}": v for k, v in ratios.items()}, "targets": verdicts})
    return figures
