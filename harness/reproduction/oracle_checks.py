"""Acceptance checks: numerics (FMU closed loop and controller vs the independent oracle) and physics (plain SMC
at a fine sample period follows the ideal sliding trajectory). A failing check fails `validate` and CI.

Every comparison also goes through harness.analysis.compare.compare_signal (the cross-check band), reported as notes.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from harness.analysis.compare import compare_signal, read_reference_csv
from harness.simulation.fmu import Fmu
from harness.paths import ROOT
from harness.simulation.excavator import DIST, ClosedLoop
from harness.analysis.metrics import REACHING_BAND, SETTLING_BAND, compute_metrics
from harness.inputs.scenarios import load_scenario

REFERENCE = ROOT / "reference_data"
#: Closed loop vs oracle, same sample period and parameters, well-posed settings [m].
X_TOLERANCE = 1e-6
#: Controller outputs vs the oracle's law for identical inputs [V].
U_TOLERANCE = 1e-9
#: s of (32) vs the oracle's for identical inputs, relative to the magnitude of its terms |c1 e1| + |c2 e2| + |e3|.
S_TOLERANCE = 1e-9
#: Oracle cases with a well-posed sampled loop (boundary layer at 1 ms, or pure sgn SMC at 10 us).
WELL_POSED = ("free_motion_smc_bl50", "free_motion_fsmc_bl50", "digging_smc_bl50", "digging_fsmc_bl50",
              "free_motion_fine_smc_bl0")
#: Oracle cases compared for information only: the FSMC relay tanh(b_hat s/100) at 10 us switches on sign
#: decisions at |s| ~ 1e-4 m/s2, where two correct integrators may legitimately take different branches.
INFORMATIONAL = ("free_motion_fine_fsmc_bl0",)
#: Physics: the ideal-sliding prediction must hold to this share of the step size.
IDEAL_SHARE = 0.01
#: Physics: the measured 2% settling time may differ from the ideal one by at most this much [s].
SETTLING_TOLERANCE = 0.02


@dataclass
class CheckResult:
    """One acceptance check: passed or not, one line of numbers, and informational notes."""

    name: str
    passed: bool
    summary: str
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _reference_module(file_name: str):
    """A script of reference_data/ loaded by path (the harness does not rely on the working directory)."""
    name = "fsmc_reference_" + Path(file_name).stem
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REFERENCE / file_name)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def load_oracle_module():
    """reference_data/oracle.py as a module (it is a script, not a package)."""
    return _reference_module("oracle.py")


def compare_digitized(frames: dict[tuple[str, str, str], pd.DataFrame],
                      directory: Path = REFERENCE / "digitized") -> list[str]:
    """Every digitized trace found in `directory` against the literal run of its figure's scenario and controller,
    by the same band comparison as the oracle and ideal-sliding references; one line per trace (informational:
    a figure read off by hand is not a numerical reference)."""
    traces = _reference_module("digitized_loader.py").load_directory(directory)
    if not traces:
        return [f"no digitized traces in {directory.relative_to(ROOT) if directory.is_relative_to(ROOT) else directory}"
                " (none are shipped: the paper's figures were not available)"]
    notes = []
    for (figure, panel, signal), trace in sorted(traces.items()):
        frame = frames.get((trace.scenario, "literal", trace.controller))
        if frame is None:
            notes.append(f"{figure} {panel} {signal}: run {trace.scenario}/{trace.controller} not available")
            continue
        y = frame["x"] - frame["x_ref"] if signal == "e" else frame[signal]
        band = compare_signal(frame["time"], y, trace.time, trace.value)
        notes.append(f"{figure} ({trace.scenario}, {trace.controller}) {panel} {signal}: {band.summary()}")
    return notes


def _case(stem: str) -> tuple[str, str, float]:
    """'<scenario>_<controller>_bl<phi>' -> (scenario, controller, phi_bl)."""
    *scenario, controller, variant = stem.split("_")
    return "_".join(scenario), controller, float(variant[2:].replace("p", "."))


def _aligned(frame: pd.DataFrame, oracle: pd.DataFrame, step: float) -> pd.DataFrame:
    index = np.round(frame["time"].to_numpy() / step).astype(np.int64)
    wanted = np.round(oracle["time"].to_numpy() / step).astype(np.int64)
    return frame.set_index(index).loc[wanted].reset_index(drop=True)


def check_closed_loop_vs_oracle(loop: ClosedLoop) -> CheckResult:
    """max |x_FMU - x_oracle| over every well-posed oracle case, same scenario, sample period and parameters."""
    worst, notes, parts = 0.0, [], []
    for stem in WELL_POSED + INFORMATIONAL:
        path = REFERENCE / "oracle" / f"{stem}.csv"
        _, oracle = read_reference_csv(path)
        name, controller, phi_bl = _case(stem)
        scenario = load_scenario(name)
        steps = int(round(oracle["time"].iloc[-1] / scenario.plant_step))
        scenario = dataclasses.replace(scenario, duration=steps * scenario.plant_step)
        frame = loop.run(scenario, controller, controller_params={"phi_bl": phi_bl}).frame
        mine = _aligned(frame, oracle, scenario.plant_step)
        dx = float(np.max(np.abs(mine["x"].to_numpy() - oracle["x"].to_numpy())))
        band = compare_signal(mine["time"], mine["x"], oracle["time"], oracle["x"])
        notes.append(f"{stem}: max|dx| = {dx:.2e} m; band {band.summary()}")
        if stem in WELL_POSED:
            worst = max(worst, dx)
            parts.append(f"{stem} {dx:.1e}")
    passed = worst < X_TOLERANCE
    return CheckResult("closed loop vs oracle (x)", passed,
                       f"max |x_FMU - x_oracle| = {worst:.2e} m over {len(WELL_POSED)} well-posed cases "
                       f"(tolerance {X_TOLERANCE:g} m): " + ", ".join(parts), notes)


def s_scale(law, x_ref: float, v_ref: float, a_ref: float, x: float, v: float, a: float) -> float:
    """The magnitude s = e3 + c2 e2 + c1 e1 of (32) is compared with: the sum of its terms' magnitudes
    |c1 e1| + |c2 e2| + |e3| (what its rounding is relative to), with e = (x - x_ref, v - v_ref, a - a_ref) and the
    law's c1, c2; never below 1e-300."""
    return float(max(abs(law.c1 * (x - x_ref)) + abs(law.c2 * (v - v_ref)) + abs(a - a_ref), 1e-300))


def check_controller_vs_oracle(oracle_module, samples: int = 400, fmu_path: Path | None = None) -> CheckResult:
    """The FMU's outputs against the oracle's law (32)-(36) for identical inputs: the oracle traces' rows and
    random draws, for SMC and FSMC, with and without a boundary layer. Each output in its own unit: the largest
    |output_FMU - output_oracle| over u, u_eq, u_sw, u_fuzzy [V] (tolerance U_TOLERANCE), and over s the largest
    |s_FMU - s_oracle| / (|c1 e1| + |c2 e2| + |e3|) (s_scale; tolerance S_TOLERANCE). Passes if both hold.
    fmu_path: the controller FMU (default dist/fsmc.fmu)."""
    plant = oracle_module.PlantParams.from_paper()
    rng = np.random.default_rng(2001)
    rows = []
    for stem in WELL_POSED:
        _, oracle = read_reference_csv(REFERENCE / "oracle" / f"{stem}.csv")
        pick = oracle.iloc[rng.integers(0, len(oracle), samples)]
        rows.append(pick[["x_ref", "v_ref", "a_ref", "x", "v", "a"]].to_numpy())
    rows.append(np.column_stack([rng.uniform(0, 0.44, samples), rng.normal(0, 0.2, samples),
                                 rng.normal(0, 20, samples), rng.uniform(0, 0.44, samples),
                                 rng.normal(0, 0.2, samples), rng.normal(0, 20, samples)]))
    inputs = np.vstack(rows)
    names = ("x_ref", "v_ref", "a_ref", "x", "v", "a")
    outputs = ("u", "u_eq", "u_sw", "u_fuzzy", "s")
    worst_u = worst_s = 0.0
    fmu = Fmu(fmu_path or DIST / "fsmc.fmu", "acceptance")
    try:
        for mode in (0, 1):
            for phi_bl in (0.0, 50.0):
                law = oracle_module.ControllerParams.from_paper(plant, fuzzy_mode=mode, phi_bl=phi_bl)
                fmu.reset()
                fmu.initialize({"fuzzy_mode": mode, "phi_bl": phi_bl})
                for row in inputs:
                    fmu.slave.setReal([fmu.vr(n) for n in names], list(row))
                    got = fmu.slave.getReal([fmu.vr(n) for n in outputs])
                    expected = oracle_module.control_law(law, *row)
                    worst_u = max(worst_u, max(abs(g - e) for g, e in zip(got[:4], expected[:4])))
                    worst_s = max(worst_s, abs(got[4] - expected[4]) / s_scale(law, *row))
    finally:
        fmu.close()
    passed = bool(worst_u <= U_TOLERANCE and worst_s <= S_TOLERANCE)
    return CheckResult("controller vs oracle (identical inputs)", passed,
                       f"max |u_FMU - u_oracle| over u, u_eq, u_sw, u_fuzzy = {worst_u:.2e} V (tolerance "
                       f"{U_TOLERANCE:g} V); max |s_FMU - s_oracle| / (|c1 e1| + |c2 e2| + |e3|) = {worst_s:.2e} "
                       f"(tolerance {S_TOLERANCE:g}); for {len(inputs)} input vectors x 4 settings")


def check_ideal_sliding(frame: pd.DataFrame) -> CheckResult:
    """Plain SMC, literal constants, 10 us: after reaching, |x - x_ideal| <= IDEAL_SHARE * |step| and the 2%
    settling time within SETTLING_TOLERANCE of the ideal one. The bound is also compared with the rigorous one:
    e'' + c2 e' + c1 e = s(t) gives |e - e_ideal| <= max|s| * integral |h| = max|s| / c1 for the repeated pole
    at -10 (h(t) = t exp(-10 t), integral 1/100)."""
    _, ideal = read_reference_csv(REFERENCE / "ideal_sliding" / "free_motion_fine.csv")
    metrics = compute_metrics(frame)
    t, x, s = frame["time"].to_numpy(), frame["x"].to_numpy(), frame["s"].to_numpy()
    x_ideal = np.interp(t, ideal["time"].to_numpy(), ideal["x_ideal"].to_numpy())
    step = abs(float(frame["x_ref"].iloc[0] - frame["x"].iloc[0]))
    if not np.isfinite(metrics["reaching_time"]):
        return CheckResult("SMC at 10 us follows ideal sliding", False,
                           f"the run never reaches the sliding surface (|s| stays above {100 * REACHING_BAND:g}% of |s(0)|)")
    after = t >= metrics["reaching_time"]
    deviation = float(np.max(np.abs(x - x_ideal)[after]))
    bibo = float(np.max(np.abs(s[after]))) / 100.0
    e_ideal = np.abs(ideal["x_ideal"].to_numpy() - ideal["x_ref"].to_numpy())
    ts_ideal = float(ideal["time"].to_numpy()[np.flatnonzero(e_ideal > SETTLING_BAND * step)[-1] + 1])
    passed = deviation <= IDEAL_SHARE * step and abs(metrics["settling_time"] - ts_ideal) <= SETTLING_TOLERANCE
    band = compare_signal(t, x, ideal["time"], ideal["x_ideal"])
    return CheckResult(
        "SMC at 10 us follows ideal sliding", passed,
        f"max |x - x_ideal| after reaching (t >= {metrics['reaching_time']:.2e} s) = {deviation:.2e} m "
        f"({100 * deviation / step:.2f}% of the step; limit {100 * IDEAL_SHARE:g}%, rigorous bound max|s|/c1 = "
        f"{bibo:.2e} m); settling {metrics['settling_time']:.3f} s vs ideal {ts_ideal:.3f} s "
        f"(limit +-{SETTLING_TOLERANCE} s)", [f"band vs ideal sliding: {band.summary()}"])


def run_checks(frames: dict[tuple[str, str, str], pd.DataFrame]) -> list[CheckResult]:
    """Every acceptance check. frames must hold the validate run ("free_motion_fine", "literal", "smc")."""
    oracle_module = load_oracle_module()
    with ClosedLoop() as loop:
        closed = check_closed_loop_vs_oracle(loop)
    return [closed, check_controller_vs_oracle(oracle_module),
            check_ideal_sliding(frames[("free_motion_fine", "literal", "smc")])]
