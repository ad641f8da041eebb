"""Benchmarks of the native batch runner, its batches, fmpy's SSP master and Dask (called by harness/bench/timing.py).

Figures (each over `repeats` repetitions: median, min, max):
  native_loop_us_per_step   the native runner (harness.simulation.native), free-motion step at 1 ms, 10 s, literal FSMC, one
                            thread, metrics computed: wall time of run_batch over 3 runs / (3 * 10,000 steps)
  native_fmus_us_per_step   what the FMUs themselves cost in that loop: the plant alone (fmi2SetReal u, F_ext;
                            fmi2GetReal x, v, a, p_L; fmi2DoStep) and the controller alone (fmi2SetReal of its six
                            inputs, fmi2GetReal of its five outputs, fmi2DoStep), each replayed by the same runner
                            from the inputs recorded in the closed loop, summed (printed with the ratio
                            native_loop / native_fmus, the median of alternated rounds' ratios)
  batch_runs_per_s          2 s free-motion runs at 1 ms, boundary-layer FSMC (phi_bl = 50, sigma_phi = 50 b_hat),
                            metrics only, run_batch on every core (one thread each)
  fmpy_ssp_runs_per_s       the same runs through fmpy.ssp.simulate_ssp of dist/excavator_axis.ssp (the FSMC
                            parameter set with the same overrides), in a process pool of the same cores
  dask_speedup_2_workers    wall time of a batch of the same runs (DASK_RUNS runs in chunks of CHUNK) on a
                            LocalCluster with 1 worker over that with 2 workers (processes, one thread each), both
                            with harness.simulation.batches.BATCH_DASK_CONFIG; the same ratio with Dask's default settings
                            is kept beside it (`default_config`)

Ratios (native_ratios), judged by `bench` against harness.bench.timing.TARGETS: native_loop / native_fmus <= 1.3,
batch_runs_per_s / fmpy_ssp_runs_per_s >= 30, dask_speedup_2_workers >= 1.7.
"""
from __future__ import annotations

import dataclasses
import runpy
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

from harness.paths import ROOT
from harness.simulation.excavator import DIST, SYSTEM
from harness.simulation.native import NativeSystem, cpu_count, run_batch
from harness.inputs.scenarios import load_scenario
from harness.simulation.system import Column, Component, Input, Port, System

#: The JSON keys this module adds to `bench --json` (native_fmus_us_per_step: the FMUs' own cost in the same run).
KEYS = ("native_loop_us_per_step", "native_fmus_us_per_step", "batch_runs_per_s", "fmpy_ssp_runs_per_s",
        "dask_speedup_2_workers")
B_HAT = 206294.3672391279
BOUNDARY_LAYER = {"phi_bl": 50.0, "sigma_phi": 50.0 * B_HAT}
LOOP_SECONDS = 10.0
BATCH_RUNS = 200
SSP_RUNS_PER_CORE = 3
DASK_RUNS = 2000
CHUNK = 100


def _stats(samples: list[float]) -> dict[str, float]:
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples), "n": len(samples)}


def _replay_system(component: str, inputs: tuple[str, ...], outputs: tuple[str, ...]) -> System:
    """One component of the excavator system alone, every input exogenous, the given outputs recorded."""
    fmu = SYSTEM.component(component).fmu
    return System(name=f"{component}_replay", step=SYSTEM.step, components=(Component(name=component, fmu=fmu),),
                  inputs=tuple(Input(signal=i, target=Port(component, i)) for i in inputs),
                  columns=(Column("time", "time", "s"),) + tuple(Column(o, f"{component}.{o}") for o in outputs))


def native_loop(repeats: int) -> tuple[dict, dict]:
    """native_loop_us_per_step and native_fmus_us_per_step (see the module docstring), timed in alternated rounds
    (one loop and one replay per round), so that a change of the machine's speed hits both alike; the loop / FMUs
    ratio is the median of the rounds' ratios ('ratio' in the first figure's stats)."""
    scenario = dataclasses.replace(load_scenario("free_motion"), duration=LOOP_SECONDS)
    runs = 3
    sets = [{}] * runs
    run_batch(scenario, "fsmc", sets[:1])  # warm-up: library, extraction
    frame = run_batch(scenario, "fsmc", sets[:1], traces=True).loc[0, "trace"]
    times = frame["time"].to_numpy()
    plant = NativeSystem(_replay_system("plant", ("u", "F_ext"), ("x", "v", "a", "p_L")), DIST)
    controller = NativeSystem(_replay_system("controller", ("x_ref", "v_ref", "a_ref", "x", "v", "a"),
                                             ("u", "u_eq", "u_sw", "u_fuzzy", "s")), DIST)
    u_applied = frame["u"].to_numpy()
    plant_starts = [{"plant": {"x0": scenario.plant["x0"], "u": u_applied[0], "F_ext": 0.0}}] * runs
    controller_starts = [{"controller": {"fuzzy_mode": 1, **{n: float(frame[n].iloc[0]) for n in
                                                             ("x_ref", "v_ref", "a_ref", "x", "v", "a")}}}] * runs
    loop, fmus = [], []
    try:
        for _ in range(repeats):
            start = time.perf_counter()
            table = run_batch(scenario, "fsmc", sets)
            loop.append((time.perf_counter() - start) / (runs * scenario.n_steps) * 1e6)
            assert table["complete"].all()
            start = time.perf_counter()
            out = plant.run(times, {"u": u_applied, "F_ext": frame["F_ext"].to_numpy()}, plant_starts,
                            scenario.plant_step)
            out2 = controller.run(times, {n: frame[n].to_numpy() for n in ("x_ref", "v_ref", "a_ref", "x", "v", "a")},
                                  controller_starts, scenario.plant_step)
            fmus.append((time.perf_counter() - start) / (runs * scenario.n_steps) * 1e6)
            assert (out["status"] == 0).all() and (out2["status"] == 0).all()
    finally:
        plant.close()
        controller.close()
    ratio = statistics.median(a / b for a, b in zip(loop, fmus))
    return {**_stats(loop), "ratio": ratio}, _stats(fmus)


def _batch_sets(n: int) -> list[dict]:
    return [{"controller": dict(BOUNDARY_LAYER)} for _ in range(n)]


def batch(repeats: int) -> dict:
    """batch_runs_per_s (see the module docstring)."""
    scenario, cores = load_scenario("free_motion"), cpu_count()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        table = run_batch(scenario, "fsmc", _batch_sets(BATCH_RUNS), jobs=cores)
        samples.append(BATCH_RUNS / (time.perf_counter() - start))
        assert table["complete"].all()
    return _stats(samples)


def _ssp_run(_: int) -> float:
    from fmpy.ssp.simulation import simulate_ssp

    packaging = runpy.run_path(str(ROOT / "fmu_src" / "loop_packaging.py"))
    ssp = DIST / "excavator_axis.ssp"
    parameters = packaging["fmpy_parameter_set"](ssp, "FSMC", BOUNDARY_LAYER)
    from fmpy.ssp.ssd import Parameter

    parameters.parameters.append(Parameter(name="plant.x0", type="Real", value="0.144"))
    scenario = load_scenario("free_motion")
    final = float(scenario.reference["final"])
    start = time.perf_counter()
    simulate_ssp(str(ssp), stop_time=scenario.duration, step_size=scenario.plant_step, parameter_set=parameters,
                 input={"x_ref": lambda t: final, "v_ref": lambda t: 0.0, "a_ref": lambda t: 0.0,
                        "F_ext": lambda t: 0.0})
    return time.perf_counter() - start


def fmpy_ssp(repeats: int) -> dict | None:
    """fmpy_ssp_runs_per_s (see the module docstring), or None without dist/excavator_axis.ssp."""
    if not (DIST / "excavator_axis.ssp").is_file():
        return None
    cores = cpu_count()
    runs = SSP_RUNS_PER_CORE * cores
    samples = []
    with ProcessPoolExecutor(max_workers=cores) as pool:
        list(pool.map(_ssp_run, range(cores)))  # warm-up: imports in every worker
        for _ in range(repeats):
            start = time.perf_counter()
            list(pool.map(_ssp_run, range(runs)))
            samples.append(runs / (time.perf_counter() - start))
    return _stats(samples)


def _dask_ratio(repeats: int, config: dict) -> dict:
    """The 1-worker / 2-worker wall-time ratio of the DASK_RUNS batch on two LocalClusters started under `config`,
    alternated `repeats` times (so that a change of the machine's load hits both alike)."""
    import dask
    from distributed import Client, LocalCluster

    from harness.simulation.batches import run_chunks

    scenario, sets = load_scenario("free_motion"), _batch_sets(DASK_RUNS)
    walls: dict[int, list[float]] = {1: [], 2: []}
    with dask.config.set(config), \
            LocalCluster(n_workers=1, processes=True, threads_per_worker=1, dashboard_address=":0") as one, \
            LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0") as two, \
            Client(one) as client_one, Client(two) as client_two:
        clients = {1: client_one, 2: client_two}
        for workers, client in clients.items():
            run_chunks(scenario, "fsmc", sets[:2 * workers], chunk_size=1, scheduler=client)  # warm-up
        for _ in range(repeats):
            for workers, client in clients.items():
                start = time.perf_counter()
                run_chunks(scenario, "fsmc", sets, chunk_size=CHUNK, scheduler=client)
                walls[workers].append(time.perf_counter() - start)
    ratios = [a / b for a, b in zip(walls[1], walls[2])]
    return {**_stats(ratios), "wall_1_worker_s": _stats(walls[1]), "wall_2_workers_s": _stats(walls[2])}


def dask_speedup(repeats: int) -> dict | None:
    """dask_speedup_2_workers (see the module docstring), or None if distributed is not installed."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return None
    from harness.simulation.batches import BATCH_DASK_CONFIG

    return {**_dask_ratio(repeats, BATCH_DASK_CONFIG), "config": BATCH_DASK_CONFIG,
            "default_config": _dask_ratio(repeats, {})}


def native_benchmarks(repeats: int) -> dict[str, dict | None]:
    """Every figure of this module, keyed as in the module docstring."""
    loop, fmus = native_loop(repeats)
    return {"native_loop_us_per_step": loop, "native_fmus_us_per_step": fmus, "batch_runs_per_s": batch(repeats),
            "fmpy_ssp_runs_per_s": fmpy_ssp(repeats), "dask_speedup_2_workers": dask_speedup(repeats)}


def native_ratios(results: dict[str, dict | None]) -> dict[str, float | None]:
    """The module's three ratios, None where a figure is missing: native_loop / native_fmus_us_per_step (the
    median of the alternated rounds' ratios), batch_runs_per_s / fmpy_ssp_runs_per_s (of the medians) and
    dask_speedup_2_workers (its median)."""
    loop, fmus = results.get("native_loop_us_per_step"), results.get("native_fmus_us_per_step")
    runs, ssp = results.get("batch_runs_per_s"), results.get("fmpy_ssp_runs_per_s")
    dask = results.get("dask_speedup_2_workers")
    return {"native_loop / native_fmus_us_per_step":
            loop.get("ratio", loop["median"] / fmus["median"]) if loop and fmus else None,
            "batch_runs_per_s / fmpy_ssp_runs_per_s": runs["median"] / ssp["median"] if runs and ssp else None,
            "dask_speedup_2_workers": dask["median"] if dask else None}


def print_table(results: dict[str, dict | None], targets: dict[str, str] | None = None) -> None:
    """The figures and the three ratios of native_ratios, each followed by targets[its name] (the target and its
    verdict, given by harness/bench/timing.py) where given."""
    targets = targets or {}
    for key in KEYS:
        stat = results.get(key)
        if stat is None:
            print(f"{key:34s} {'n/a':>10s}")
            continue
        print(f"{key:34s} {stat['median']:10.4g} {stat['min']:10.4g} {stat['max']:10.4g}")
    ratios = native_ratios(results)

    def notes(name: str, before: str = "", after: str = "") -> str:
        """' (before; target ...; after)' with the parts that are there, or ''."""
        parts = [part for part in (before, f"target {targets[name]}" if targets.get(name) else "", after) if part]
        return f" ({'; '.join(parts)})" if parts else ""

    loop = ratios["native_loop / native_fmus_us_per_step"]
    if loop is not None:
        print(f"  native loop / FMUs' own cost: {loop:.3f}"
              + notes("native_loop / native_fmus_us_per_step", before="median of alternated rounds"))
    batch = ratios["batch_runs_per_s / fmpy_ssp_runs_per_s"]
    if batch is not None:
        print(f"  batch / fmpy ssp: {batch:.1f}x" + notes("batch_runs_per_s / fmpy_ssp_runs_per_s"))
    dask = results.get("dask_speedup_2_workers")
    if dask:
        default = dask["default_config"]
        print(f"  dask 2 workers / 1 worker: {dask['median']:.3f}"
              + notes("dask_speedup_2_workers", after=f"with Dask's default settings {default['median']:.3f}, "
                                                      f"{default['min']:.3f} - {default['max']:.3f}"))
