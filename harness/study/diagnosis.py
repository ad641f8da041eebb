"""Why the +-30 % sweep sends boundary-layer runs to the end stops: outcome of every swept draw, per-parameter
bins, a one-parameter threshold classifier, and the rule's prediction for each draw.

A draw's outcome (classify_outcome): 'end_stop' (x within END_STOP_MARGIN of 0 or L), 'oscillating' (tail_flip_share
above OSCILLATION_SHARE), 'slow' (tail_max_error above SLOW_ERROR: still far from the reference in the second half
of a segment), 'unsettled' (settling_time infinite), 'incomplete', else 'stable'. 'incomplete', 'end_stop' and
'oscillating' are the failures (FAILED); 'slow' and 'unsettled' are stable but poor tracking. The bounded reading
(bounded_failure) does not count an oscillation whose position error stays within BOUNDED_ERROR.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from harness.inputs.scenarios import Scenario
from harness.analysis.sweep import TABLE_I, draw_parameters, matrix_entries, nominal_parameters
from harness.study import rule
from harness.study.evaluate import RunSpec, evaluate

#: Distance to an end stop (0 or L = 0.442 m) that counts as reaching it [m].
END_STOP_MARGIN = 1e-3
#: tail_flip_share above this is a sustained oscillation (a converging loop gives about 0, a period-2T cycle 1).
OSCILLATION_SHARE = 0.2
#: tail_max_error above this [m] (10 % of the digging stroke 0.1 m): the loop is far from the reference late in a
#: segment.
SLOW_ERROR = 0.01
FAILED = ("incomplete", "end_stop", "oscillating")
#: The bounded reading of a failure (bounded_failure): a sustained sign flip of s whose tail error stays within this
#: [m] is a quasi-sliding band, not a failure (the reaching laws that keep s in a small band flip its sign at every
#: sample or two by design: super-twisting, the discrete law).
BOUNDED_ERROR = 1e-3
#: Stroke L [m] (plant FMU start value).
STROKE = 0.442


def classify_outcome(row: pd.Series) -> str:
    """'incomplete', 'end_stop', 'oscillating', 'slow', 'unsettled' or 'stable' for one row of evaluate()."""
    if not row["complete"]:
        return "incomplete"
    if row["x_min"] <= END_STOP_MARGIN or row["x_max"] >= STROKE - END_STOP_MARGIN:
        return "end_stop"
    if row["tail_flip_share"] > OSCILLATION_SHARE:
        return "oscillating"
    if row["tail_max_error"] > SLOW_ERROR:
        return "slow"
    if not math.isfinite(row["settling_time"]):
        return "unsettled"
    return "stable"


def bounded_failure(outcome: str, tail_max_error: float) -> bool:
    """A failure in the bounded reading: 'incomplete', 'end_stop', or 'oscillating' with tail_max_error above
    BOUNDED_ERROR (an oscillation of s inside a band of at most 1 mm of position error late in every segment is
    not one; its chattering is still measured by the objectives)."""
    if outcome in ("incomplete", "end_stop"):
        return True
    return outcome == "oscillating" and not tail_max_error <= BOUNDED_ERROR


def draw_table(scenario: Scenario, runs: int | None = None, seed: int | None = None) -> pd.DataFrame:
    """The scenario's swept draws (harness.analysis.sweep.draw_parameters, as run_sweep draws them): one row per draw with
    each swept parameter as a factor of its nominal value (column f_<name>), the entries a1, a2, a3, b of (29),
    E = b / b_hat - 1, the input-gain error the sampled loop sees, and E_v = (b / b_hat) / (a2 / a2_hat) - 1, the error
    of the valve's velocity gain b / a2 (beta and M cancel in it), which sets the robustness bound."""
    sweep = scenario.sweep
    nominal = nominal_parameters(tuple(dict.fromkeys(TABLE_I + sweep.parameters)))
    draws, _ = draw_parameters(sweep, nominal, sweep.runs if runs is None else runs,
                               sweep.seed if seed is None else seed)
    rows = []
    for i, d in enumerate(draws):
        a1, a2, a3, b = matrix_entries({**nominal, **d})
        rows.append({"run": i, **{f"f_{p}": d[p] / nominal[p] for p in sweep.parameters}, "a1": a1, "a2": a2,
                     "a3": a3, "b": b, "E": b / rule.B_HAT - 1.0,
                     "E_v": (b / rule.B_HAT) / (a2 / rule.A2_HAT) - 1.0, "params": d})
    return pd.DataFrame(rows)


def predicted_stable(draws: pd.DataFrame, k: float, period: float, b_ctrl: float = rule.B_HAT) -> np.ndarray:
    """For each draw, whether the exact sampled linear loop (rule.spectral_radius with the draw's a1, a2, a3 and E,
    moving piston: friction saturated; the controller's u_eq divided by b_ctrl) is stable at slope k."""
    return np.array([rule.spectral_radius(period, k, r.E, r.a3, r.a1, r.a2, b_ctrl) < 1.0
                     for r in draws.itertuples()])


def summarise(table: pd.DataFrame, columns: list[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per (scenario, setting) of a diagnosis table: parameter_bins and best_stump over `columns`, stacked."""
    bins, stumps = [], []
    for (scenario, setting), g in table.groupby(["scenario", "setting"], sort=False):
        for part, frame in ((bins, parameter_bins(g, columns)), (stumps, best_stump(g, columns))):
            frame.insert(0, "setting", setting)
            frame.insert(0, "scenario", scenario)
            part.append(frame)
    return pd.concat(bins, ignore_index=True), pd.concat(stumps, ignore_index=True)


def run_draws(scenario: Scenario, controller: str, controller_params: dict, draws: pd.DataFrame,
              jobs: int | None = None) -> pd.DataFrame:
    """evaluate() every draw with one controller setting; the draw table joined with the metrics and 'outcome'."""
    specs = [RunSpec(scenario, controller, dict(p), dict(controller_params)) for p in draws["params"]]
    metrics = evaluate(specs, jobs=jobs)
    out = pd.concat([draws.drop(columns=["params"]).reset_index(drop=True), metrics], axis=1)
    out["outcome"] = [classify_outcome(r) for _, r in metrics.iterrows()]
    return out


def parameter_bins(table: pd.DataFrame, columns: list[str], bins: int = 3) -> pd.DataFrame:
    """Share of failed draws (outcome in FAILED) per equal-width bin of each column: rows (parameter, bin low, bin
    high, draws, failed share)."""
    bad = table["outcome"].isin(FAILED)
    rows = []
    for col in columns:
        edges = np.linspace(table[col].min(), table[col].max(), bins + 1)
        which = np.clip(np.digitize(table[col], edges[1:-1]), 0, bins - 1)
        for j in range(bins):
            sel = which == j
            rows.append({"parameter": col, "low": edges[j], "high": edges[j + 1], "draws": int(sel.sum()),
                         "failed_share": float(bad[sel].mean()) if sel.any() else float("nan")})
    return pd.DataFrame(rows)


def best_stump(table: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    """For each column, the single threshold (and side) that best separates failed draws (outcome in FAILED) from
    the others, and its accuracy, sorted best first: a one-feature classifier that names the parameter driving the
    outcome. 'baseline' is the accuracy of predicting the majority outcome for every draw: a stump only says
    something where its accuracy exceeds it."""
    bad = table["outcome"].isin(FAILED).to_numpy()
    baseline = float(max(bad.mean(), 1.0 - bad.mean())) if len(bad) else float("nan")
    rows = []
    for col in columns:
        values = table[col].to_numpy()
        best = (0.0, float("nan"), "")
        for thr in np.unique(values):
            for side, pred in (("above", values > thr), ("below", values < thr)):
                acc = float(np.mean(pred == bad))
                if acc > best[0] + 1e-12:
                    best = (acc, float(thr), side)
        rows.append({"parameter": col, "accuracy": best[0], "baseline": baseline, "threshold": best[1],
                     "failed_when": best[2]})
    return pd.DataFrame(rows).sort_values("accuracy", ascending=False).reset_index(drop=True)
