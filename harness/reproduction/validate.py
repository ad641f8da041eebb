"""`python -m harness validate`: every paper scenario for SMC and FSMC, the acceptance checks, the claims, the
figures, report.md and report.html (the same report as one self-contained page), written into out/.

Everything is produced in a staging folder next to out/ and moved into out/ file by file only at the end, so a
failed or interrupted validation never leaves out/ half-written nor destroys an earlier good result.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path


from harness.reproduction import oracle_checks as acceptance
from harness.reproduction.evidence import Validation
from harness.reproduction.figures import paper_layout, sweep_envelope
from harness.analysis.endstops import end_stop_contact
from harness.simulation.fmu import Fmu
from harness.simulation.excavator import DIST, RunResult
from harness.analysis.metrics import compute_metrics
from harness.inputs.parameter_sets import load_parameter_sets
from harness.output.progress import Phases
from harness.output.results import atomic_write, write_csv_metadata, write_json, write_run
from harness.inputs.scenarios import PAPER_SCENARIOS, load_scenario
from harness.analysis.sweep import nominal_parameters, run_in_worker, run_sweep, worker_pool, write_sweep

#: Controller parameter sets by name, from reference_data/parameter_sets.toml (each with its description there):
#: "literal" is the paper's Section III-C design as printed, "boundary_layer" the well-posed variant found in this
#: reproduction. `run|sweep --params NAME` reproduces any run of validate.
VARIANTS: dict[str, dict[str, float]] = {name: s.controller for name, s in load_parameter_sets().items()}
SWEEP_SCENARIO = "digging"


def run_keys() -> list[tuple[str, str, str]]:
    """(scenario, parameter set, controller) of every scenario run: each paper scenario for both controllers and
    every parameter set, except free_motion_fine, which is run with the literal set only."""
    return [(name, variant, controller) for name in PAPER_SCENARIOS for variant in VARIANTS
            if name != "free_motion_fine" or variant == "literal" for controller in ("smc", "fsmc")]


def _run_all(stage: Path, val: Validation, pool, advance=lambda n=1: None) -> None:
    """Every run of run_keys(), in the worker pool; advance() per run."""
    keys = run_keys()
    scenarios = {name: load_scenario(name) for name in PAPER_SCENARIOS}
    futures = [pool.submit(run_in_worker, (scenarios[name], controller, {}, VARIANTS[variant]))
               for name, variant, controller in keys]
    val.stroke = stroke = nominal_parameters(("L",))["L"]
    for key, future in zip(keys, futures):
        name, variant, controller = key
        result: RunResult = future.result()
        metrics = compute_metrics(result.frame) if result.complete else {}
        write_run(stage / "runs", result, metrics, stem=f"{name}_{variant}_{controller}")
        advance()
        if not result.complete:
            val.incomplete.append(f"{name}/{variant}/{controller}: {result.error}")
            continue
        val.metrics[key] = metrics
        val.frames[key] = result.frame
        frame = result.frame
        val.contacts[key] = end_stop_contact(frame["time"].to_numpy(), frame["x"].to_numpy(), stroke)


def controller_start_values(names: tuple[str, ...]) -> dict[str, float]:
    """Start values of the named parameters in dist/fsmc.fmu."""
    fmu = Fmu(DIST / "fsmc.fmu", "start values")
    try:
        return {name: fmu.start_value(name) for name in names}
    finally:
        fmu.close()


def _run_figures(stage: Path, val: Validation, pool, advance=lambda n=1: None) -> None:
    """One figure per scenario and parameter set (SMC and FSMC side by side), one per sweep parameter set, drawn
    in the worker pool; advance() per figure."""
    jobs = []
    defaults = controller_start_values(("c1", "c2"))
    for name in PAPER_SCENARIOS:
        scenario = load_scenario(name)
        for variant, params in VARIANTS.items():
            frames = {c.upper(): val.frames[(name, variant, c)] for c in ("smc", "fsmc")
                      if (name, variant, c) in val.frames}
            if frames:
                c = {**defaults, **scenario.controller, **params}  # c1, c2 of (32) as the run used them
                jobs.append(pool.submit(paper_layout, frames, f"{scenario.title} ({variant.replace('_', ' ')})",
                                        stage / "figures" / f"{name}_{variant}.png", zoom=variant == "literal",
                                        c=(float(c["c1"]), float(c["c2"]))))
    scenario = load_scenario(SWEEP_SCENARIO)
    for variant in VARIANTS:
        results = [val.sweeps[(variant, c)] for c in ("smc", "fsmc") if (variant, c) in val.sweeps]
        if results:
            jobs.append(pool.submit(sweep_envelope, results, f"{scenario.title}, {variant.replace('_', ' ')}: "
                                    f"+-{scenario.sweep.variation:.0%} plant parameters",
                                    stage / "figures" / f"sweep_{scenario.name}_{variant}.png"))
    for job in jobs:
        job.result()
        advance()


def _run_sweeps(stage: Path, val: Validation, runs: int | None, jobs: int | None, pool,
                advance=lambda n=1: None, engine: str = "native", scheduler: object = None) -> None:
    """The robustness sweep of SWEEP_SCENARIO for every parameter set and controller, by `engine` (on the Dask
    `scheduler` if given); advance() per drawn run."""
    scenario = load_scenario(SWEEP_SCENARIO)
    for variant, params in VARIANTS.items():
        for controller in ("smc", "fsmc"):
            res = run_sweep(scenario, controller, runs=runs, jobs=jobs, controller_params=params, pool=pool,
                            label=variant, on_run=advance, engine=engine, scheduler=scheduler)
            val.sweeps[(variant, controller)] = res
            write_sweep(stage / "runs", res, f"sweep_{scenario.name}_{variant}_{controller}")


def _publish(stage: Path, out: Path) -> None:
    """Move every staged file into out/ (os.replace per file), then drop the staging folder."""
    for path in sorted(stage.rglob("*")):
        if path.is_file():
            target = out / path.relative_to(stage)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(path, target)
    shutil.rmtree(stage, ignore_errors=True)


def validate(out: Path, runs: int | None = None, jobs: int | None = None, engine: str = "native",
             scheduler: object = None) -> int:
    """Run the whole validation into out/ (the sweeps with `engine`, on the Dask `scheduler` if given); return 0 if
    every acceptance check passed, else 1."""
    from harness.reproduction.claims import evaluate_all
    from harness.reproduction.report import render_report
    from harness.reproduction.report_html import write_html

    out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}-staging-", dir=out.parent))
    val = Validation()
    phases = Phases("validate")
    sweep_runs = runs if runs is not None else load_scenario(SWEEP_SCENARIO).sweep.runs
    try:
        start = time.perf_counter()
        with worker_pool(jobs) as pool:
            with phases.phase("scenario runs", total=len(run_keys()), unit="runs") as advance:
                _run_all(stage, val, pool, advance)
            with phases.phase("sweeps", total=2 * len(VARIANTS) * sweep_runs, unit="runs",
                              detail=f"{2 * len(VARIANTS)} x {sweep_runs} drawn plants, each + nominal") as advance:
                _run_sweeps(stage, val, runs, jobs, pool, advance, engine, scheduler)
            with phases.phase("figures", total=len(run_keys()) // 2 + len(VARIANTS), unit="figures") as advance:
                _run_figures(stage, val, pool, advance)
        with phases.phase("sensing sensitivity"):
            from harness.analysis import sensing
            from harness.simulation.excavator import ClosedLoop

            with ClosedLoop(DIST) as loop:
                table = sensing.sensitivity_table(loop)
            csv_path = stage / "runs" / "sensing_sensitivity.csv"
            atomic_write(csv_path, lambda f: table.to_csv(f, index=False))
            write_csv_metadata(csv_path, list(table.columns), sensing.UNITS, title="sensing sensitivity")
            sensing.figure(table, stage / "figures" / "sensing_sensitivity.png")
            val.sensing = sensing.section(table, "figures/sensing_sensitivity.png")
        with phases.phase("design examples"):
            from harness.design.report_section import build as design_examples

            val.designs, _ = design_examples(stage, DIST)
        with phases.phase("acceptance checks and claims"):
            val.checks = acceptance.run_checks(val.frames)
            val.digitized = acceptance.compare_digitized(val.frames)
            val.claims = evaluate_all(val)
        with phases.phase("report"):
            val.timings.update(phases.timings)
            val.timings["total"] = time.perf_counter() - start
            atomic_write(stage / "report.md", lambda f: f.write(render_report(val)))
            write_html(val, stage)
            write_json(stage / "summary.json", {
                "checks": [c.as_dict() for c in val.checks],
                "claims": [c.as_dict() for c in val.claims],
                "digitized": val.digitized,
                "incomplete_runs": val.incomplete,
                "timings_s": val.timings,
            })
            _publish(stage, out)
        val.timings.update(phases.timings)
        val.timings["total"] = time.perf_counter() - start
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    failed = [c for c in val.checks if not c.passed]
    for check in val.checks:
        print(f"{'PASS' if check.passed else 'FAIL'}  {check.name}: {check.summary}")
    verdicts = {v: sum(1 for c in val.claims if c.verdict == v) for v in dict.fromkeys(c.verdict for c in val.claims)}
    print("claims: " + ", ".join(f"{n} {v}" for v, n in verdicts.items())
          + f" (see {out / 'report.md'} or {out / 'report.html'})")
    print(f"validate: {len(val.metrics)} runs, {len(val.sweeps)} sweeps in {val.timings['total']:.1f} s -> {out}")
    if val.incomplete:
        print("incomplete runs:\n  " + "\n  ".join(val.incomplete))
    return 1 if failed or val.incomplete else 0
