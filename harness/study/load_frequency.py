"""The load_frequency design's controller on the nonlinear area plant, with and without its nonlinearities.

The system harness/systems/load_frequency_area.toml: dist/load_frequency.fmu (the controller of
designs/load_frequency.toml) on dist/load_frequency_area.fmu (fmu_src/load_frequency_area: the single-area plant
with a generation-rate constraint and a governor backlash), under the load step of the design scenario
designs/scenarios/load_frequency_step_load.toml (dP_L = 0.2 pu from t = 1 s, 10 ms). The four plant variants are the
wiring file's parameter sets: linear (both off), grc, backlash, both.

    from harness.study.load_frequency import table
    print(table("dist", duration=30.0))
"""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from harness.analysis.metrics import u_hf_power_fraction, u_total_variation
from harness.design.metrics import design_metrics
from harness.simulation.master import Master, Recording
from harness.simulation.system import named_system

SYSTEM = "load_frequency_area"
VARIANTS = ("linear", "grc", "backlash", "both")
#: The design scenario's load step (pu) and its time (s), and its step (s).
LOAD_STEP, STEP_TIME, STEP = 0.2, 1.0, 0.01
#: Settling band of the frequency: a fraction of the largest |d_omega| of the run.
FREQUENCY_BAND = 0.02
#: The plant's states in the order of the design's x[1..4].
STATES = ("d_omega", "dP_m", "dP_V", "int_d_omega")


def run_variant(variant: str, dist: Path | str, duration: float = 30.0, load: float = LOAD_STEP) -> Recording:
    """One run of the system with the plant's parameter set `variant` and a step of the load to `load` pu at
    STEP_TIME, over `duration` s at STEP."""
    system = named_system(SYSTEM)
    times = np.arange(int(round(duration / STEP)) + 1) * STEP
    signals = {"dP_L": np.where(times >= STEP_TIME - 1e-12, load, 0.0)}
    starts = {component: dict(values) for component, values in system.parameter_sets[variant].items()}
    with Master.load(system, Path(dist)) as master:
        return master.run(times, signals, starts)


def variant_metrics(rec: Recording, phi_bl: float = 1e-3) -> dict[str, float]:
    """The metrics of one run:

    - settling_time, reaching_time, u_total_variation_per_s, s_sign_changes_per_s: harness.design.metrics
      .design_metrics on the states as x[1..4] (x_ref = 0), cut at the load step, with the design's phi_bl;
    - u_total_variation: harness.analysis.metrics.u_total_variation of u over the whole run (pu/s);
    - u_hf_power_fraction: harness.analysis.metrics.u_hf_power_fraction of u over the second half (share of the
      power of u - mean(u) above 20 Hz);
    - nadir: the smallest d_omega (pu); final_d_omega: |d_omega| at the end (pu); final_dP_m: dP_m at the end;
    - late_amplitude: max |d_omega| over the last third of the run (pu); late_sign_changes: the sign changes of
      d_omega there (a limit cycle shows as both non-zero);
    - frequency_settling: the time from the load step until |d_omega| stays within FREQUENCY_BAND of |nadir| to
      the end (s; inf if the last sample is outside): the settling of the frequency to its set point 0, which
      design_metrics' settling_time (relative to the run's end state) does not see when the run ends unsettled.
    """
    rows = rec.rows
    columns = {"time": rec.columns["time"][:rows], "u[1]": rec.columns["u"][:rows], "s[1]": rec.columns["s"][:rows],
               "phi[1]": rec.columns["phi"][:rows]}
    for i, name in enumerate(STATES, start=1):
        columns[f"x[{i}]"] = rec.columns[name][:rows]
        columns[f"x_ref[{i}]"] = np.zeros(rows)
    out = design_metrics(SimpleNamespace(columns=columns, rows=rows), len(STATES), 1, [STEP_TIME], np.array([phi_bl]))
    t, u = columns["time"], columns["u[1]"]
    half = rows // 2
    d_omega = np.abs(rec.columns["d_omega"][:rows])
    outside = np.flatnonzero(d_omega > FREQUENCY_BAND * d_omega.max())
    settle = (math.inf if len(outside) and outside[-1] == rows - 1 else
              max(0.0, float(t[outside[-1] + 1]) - STEP_TIME) if len(outside) else 0.0)
    late = rec.columns["d_omega"][:rows][2 * rows // 3:]
    out.update(late_amplitude=float(np.abs(late).max()),
               late_sign_changes=float(np.count_nonzero(np.diff(np.sign(late)) != 0)),
               frequency_settling=settle, u_total_variation=u_total_variation(t, u),
               u_hf_power_fraction=u_hf_power_fraction(t[half:], u[half:]),
               nadir=float(np.min(rec.columns["d_omega"][:rows])),
               final_d_omega=float(abs(rec.columns["d_omega"][rows - 1])),
               final_dP_m=float(rec.columns["dP_m"][rows - 1]))
    return out


def table(dist: Path | str, duration: float = 30.0, load: float = LOAD_STEP) -> str:
    """A markdown table of variant_metrics for every variant."""
    head = ("| plant | nadir d_omega (pu) | final abs(d_omega) (pu) | final dP_m (pu) | frequency settling (s) | "
            "settling_time (s) | u TV (pu/s) | u TV, 2nd half (pu/s) | u power > 20 Hz, 2nd half | "
            "s sign changes, 2nd half (1/s) |")
    lines = [head, "|" + " --- |" * (head.count("|") - 1)]
    for variant in VARIANTS:
        rec = run_variant(variant, dist, duration, load)
        if not rec.complete:
            lines.append(f"| {variant} | failed: {rec.error} |")
            continue
        m = variant_metrics(rec)
        settle = "not settled" if math.isinf(m["settling_time"]) else f"{m['settling_time']:.2f}"
        frequency = "not settled" if math.isinf(m["frequency_settling"]) else f"{m['frequency_settling']:.2f}"
        lines.append(f"| {variant} | {m['nadir']:.4g} | {m['final_d_omega']:.2e} | {m['final_dP_m']:.4g} | "
                     f"{frequency} | {settle} | "
                     f"{m['u_total_variation']:.3g} | {m['u_total_variation_per_s']:.3g} | "
                     f"{m['u_hf_power_fraction']:.3g} | {m['s_sign_changes_per_s']:.3g} |")
    return "\n".join(lines)
