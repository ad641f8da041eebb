"""What realistic sensing changes: one factor at a time around the experiment scenarios of Section III-D.

The baseline is each experiment scenario (harness/scenarios/experiment_*.toml: 10 ms, encoder L/4096, estimator 1,
one sample of delay, servo valve at 250 rad/s). Each row changes one factor and keeps the others at the baseline:

    x_resolution  1x, 4x, 16x L/4096        estimator  0 (ideal v, a), 1, 2, 3
    delay_samples 0, 1, 2                   valve_wn   0 (ideal valve), 125, 250, 500 rad/s

for SMC and FSMC with the boundary-layer parameter set (with the literal set the 10 ms loop is a limit cycle even
with ideal sensing, so settling is never reached and the table would carry no information: the report's
experiment runs show the literal set). Metrics as in harness/analysis/metrics.py: settling time, steady-state error and
the total variation of u per second (chattering).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from harness.simulation.excavator import ClosedLoop  # noqa: E402
from harness.analysis.metrics import compute_metrics  # noqa: E402
from harness.inputs.parameter_sets import load_parameter_sets  # noqa: E402
from harness.inputs.scenarios import EXPERIMENT_SCENARIOS, Scenario, load_scenario  # noqa: E402

#: The parameter set of the table.
PARAMETER_SET = "boundary_layer"
METRICS = ("settling_time", "steady_state_error", "u_total_variation")
#: Units of the table's columns (for the CSV's sidecar).
UNITS = {"scenario": "-", "factor": "-", "level": "-", "controller": "-", "complete": "-", "settling_time": "s",
         "steady_state_error": "m", "u_total_variation": "V/s"}


def factors(scenario: Scenario) -> list[tuple[str, str, dict, dict]]:
    """(factor, level label, sensor start values, plant start values) for every row, baseline first."""
    q = float(scenario.sensors["x_resolution"])
    rows = [("baseline", "", {}, {})]
    rows += [("x_resolution", f"{k}x L/4096", {"x_resolution": k * q}, {}) for k in (4, 16)]
    rows += [("estimator", str(e), {"estimator": e}, {}) for e in (0, 2, 3)]
    rows += [("delay_samples", str(d), {"delay_samples": d}, {}) for d in (0, 2)]
    rows += [("valve_wn", f"{w:g} rad/s", {}, {"valve_wn": w}) for w in (0.0, 125.0, 500.0)]
    return rows


def sensitivity_table(loop: ClosedLoop, names: tuple[str, ...] = EXPERIMENT_SCENARIOS) -> pd.DataFrame:
    """One row per (scenario, factor, level, controller) with the metrics; `complete` False for a failed run."""
    params = load_parameter_sets()[PARAMETER_SET].controller
    rows = []
    for name in names:
        base = load_scenario(name)
        for factor, level, sensors, plant in factors(base):
            scenario = dataclasses.replace(base, sensors={**base.sensors, **sensors}, plant={**base.plant, **plant})
            for controller in ("smc", "fsmc"):
                result = loop.run(scenario, controller, controller_params=params)
                metrics = compute_metrics(result.frame) if result.complete else {}
                rows.append({"scenario": name, "factor": factor, "level": level or "baseline",
                             "controller": controller, "complete": result.complete,
                             **{m: metrics.get(m, np.nan) for m in METRICS}})
    return pd.DataFrame(rows)


def figure(table: pd.DataFrame, path: Path) -> None:
    """Settling time and chattering per factor level, SMC and FSMC, one column per scenario."""
    names = list(dict.fromkeys(table["scenario"]))
    fig, axes = plt.subplots(2, len(names), figsize=(6.5 * len(names), 7), squeeze=False)
    for col, name in enumerate(names):
        part = table[table["scenario"] == name]
        labels = list(dict.fromkeys(part["factor"] + ": " + part["level"]))
        y = np.arange(len(labels))
        for k, controller in enumerate(("smc", "fsmc")):
            rows = part[part["controller"] == controller]
            for row, metric in enumerate(("settling_time", "u_total_variation")):
                values = rows[metric].to_numpy(dtype=float)
                shown = np.where(np.isfinite(values), values, np.nan)
                axes[row, col].barh(y + 0.2 * (1 - 2 * k), shown, height=0.4, label=controller.upper())
                for yy, v in zip(y, values):
                    if not np.isfinite(v):
                        axes[row, col].text(0, yy + 0.2 * (1 - 2 * k), " never", va="center", fontsize=6)
        for row, label in enumerate(("settling time [s]", "total variation of u [V/s]")):
            axes[row, col].set_yticks(y, labels, fontsize=7)
            axes[row, col].set_xlabel(label)
            axes[row, col].grid(alpha=0.3, axis="x")
            axes[row, col].invert_yaxis()
        axes[0, col].set_title(name, fontsize=9)
        axes[0, col].legend(fontsize=7)
    fig.suptitle(f"Sensing, one factor at a time (parameter set {PARAMETER_SET})", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fmt(value: float, unit: str) -> str:
    if not np.isfinite(value):
        return "never" if np.isinf(value) else "failed"
    return f"{value:.3g}{unit}"


def section(table: pd.DataFrame, figure_path: str) -> str:
    """The report's Markdown section: the table, the figure and what realistic sensing changes, in numbers."""
    lines = ["## Sensing, estimation and delay (Section III-D)", "",
             "The experiment scenarios run the loop of the machine: 10 ms sampling, x quantized to L/4096, v and a "
             "estimated from x (estimator 1), one sample of delay and a servo valve at 250 rad/s "
             "(`harness/scenarios/experiment_*.toml`, system `harness/systems/excavator_axis_sensed.toml`). "
             "Their runs and the claims evaluated on them are in the tables above (columns \"experiment\"). Here "
             "each factor changes alone around that baseline, for SMC and FSMC with the boundary-layer set "
             "(`harness/analysis/sensing.py`; with the literal set the 10 ms loop is a limit cycle even with ideal "
             "sensing).", "",
             "| scenario | factor | level | controller | settling time | steady-state error | TV of u |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for row in table.itertuples():
        lines.append(f"| {row.scenario} | {row.factor} | {row.level} | {row.controller.upper()} | "
                     f"{_fmt(row.settling_time, ' s')} | {_fmt(row.steady_state_error * 1e3, ' mm')} | "
                     f"{_fmt(row.u_total_variation, ' V/s')} |")
    lines += ["", f"![sensing sensitivity]({figure_path})", ""]
    base = table[table["factor"] == "baseline"]
    ideal = table[(table["factor"] == "estimator") & (table["level"] == "0")]
    for name in dict.fromkeys(table["scenario"]):
        for controller in ("smc", "fsmc"):
            b = base[(base["scenario"] == name) & (base["controller"] == controller)].iloc[0]
            i = ideal[(ideal["scenario"] == name) & (ideal["controller"] == controller)].iloc[0]
            lines.append(f"- {name}, {controller.upper()}: with the machine's sensing, settling "
                         f"{_fmt(b.settling_time, ' s')} and a total variation of u of "
                         f"{_fmt(b.u_total_variation, ' V/s')}; with ideal v and a (estimator 0, the rest as the "
                         f"baseline) {_fmt(i.settling_time, ' s')} and {_fmt(i.u_total_variation, ' V/s')}.")
    tv_base, tv_ideal = base["u_total_variation"], ideal["u_total_variation"]
    lines += ["", "What realistic sensing changes, in these numbers: the estimator decides the loop. With ideal v and "
              f"a but the delay, the quantized x and the valve kept, the boundary-layer loop chatters (total "
              f"variation of u {tv_ideal.min():.3g} to {tv_ideal.max():.3g} V/s); estimator 1, whose 20 Hz "
              f"low-pass removes gain near the sampled loop's oscillation, brings it down to {tv_base.min():.3g} to "
              f"{tv_base.max():.3g} V/s. The pressure-based estimators 2 and 3 do not (their held pressure sample "
              "aliases the hydraulic resonance, about 59 Hz, above the 50 Hz Nyquist rate). A coarser encoder "
              "raises the chattering, a longer delay lengthens settling, and the valve bandwidth matters least "
              "in the range tried.", ""]
    return "\n".join(lines)
