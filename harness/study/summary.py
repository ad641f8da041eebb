"""The study's answer in numbers: fronts per controller, where a fuzzy variant beats SMC, and the check against the
sampling rule."""
from __future__ import annotations

import numpy as np
import pandas as pd

from harness.study import rule
from harness.study.pareto import PAIRS, beats, front
from harness.study.run import PERIODS
from harness.study.space import RANGES

BASELINE = "smc"


def fronts_table(designs: pd.DataFrame) -> pd.DataFrame:
    """Every robust design point on the front of its (variant, period, scenario) for each pair of PAIRS, with the
    pair's names in columns x_metric, y_metric."""
    parts = []
    robust = designs[designs["robust"]]
    for (variant, period, scenario), group in robust.groupby(["variant", "period", "scenario"], sort=True):
        for x, y in PAIRS:
            f = front(group, x, y).copy()
            f["x_metric"], f["y_metric"] = x, y
            parts.append(f)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def dominance_table(designs: pd.DataFrame) -> pd.DataFrame:
    """For each period, scenario, pair and fuzzy variant: robust design points and front points of the variant and
    of SMC, how many of the variant's front points no SMC point weakly dominates ('beating'), the best ratio of the
    variant's tracking objective to SMC's best at no more chattering (best_y_ratio < 1: better tracking at equal
    chattering), and the factor ranges of the beating points."""
    rows = []
    robust = designs[designs["robust"]]
    for (period, scenario), cell in robust.groupby(["period", "scenario"], sort=True):
        base = cell[(cell["variant"] == BASELINE) & ~cell["reference"]]
        for variant, group in cell.groupby("variant"):
            if variant == BASELINE:
                continue
            group = group[~group["reference"]]
            for x, y in PAIRS:
                row = {"period": period, "scenario": scenario, "variant": variant, "x_metric": x, "y_metric": y,
                       "robust_points": len(group), "smc_robust_points": len(base)}
                if len(group) == 0:
                    rows.append(row)
                    continue
                if len(base) == 0:
                    row.update({"front_points": len(front(group, x, y)), "beating": len(front(group, x, y))})
                    rows.append(row)
                    continue
                win = beats(group, base, x, y)
                finite = win["y_ratio"][np.isfinite(win["y_ratio"])]
                row.update({"front_points": len(front(group, x, y)), "beating": len(win),
                            "best_y_ratio": float(finite.min()) if len(finite) else float("nan")})
                for f in RANGES:
                    vals = win[f].dropna()
                    if len(vals):
                        row[f"{f}_min"], row[f"{f}_max"] = float(vals.min()), float(vals.max())
                rows.append(row)
    return pd.DataFrame(rows)


def observed_oscillation(runs: pd.DataFrame) -> pd.Series:
    """A run oscillates in the sampled sense: a sustained sign flip of s (outcome 'oscillating') or more than half
    of the power of u above 20 Hz."""
    return (runs["outcome"] == "oscillating") | (runs["u_hf_power_fraction"] > 0.5)


def rule_agreement(runs: pd.DataFrame) -> pd.DataFrame:
    """Per period, variant and the rule's verdict (run.rule_prediction: stable / oscillates / drifts): runs, and how
    many of them were observed oscillating (observed_oscillation), at an end stop, not converged (outcome other than
    'stable': slow, unsettled, end stop, oscillating) and 'agreeing': oscillating for 'oscillates', not 'stable' for
    'drifts', neither oscillating nor at an end stop for 'stable'."""
    osc = observed_oscillation(runs)
    rows = []
    for (period, variant, verdict), g in runs.groupby(["period", "variant", "rule"], sort=True):
        o = osc[g.index]
        end = g["outcome"] == "end_stop"
        unconverged = g["outcome"] != "stable"
        if verdict not in ("oscillates", "drifts", "stable"):
            continue  # 'n/a': a law the rule does not model
        agree = {"oscillates": o, "drifts": unconverged, "stable": ~o & ~end}[verdict]
        rows.append({"period": period, "variant": variant, "rule": verdict, "runs": len(g),
                     "observed_oscillating": int(o.sum()), "observed_end_stop": int(end.sum()),
                     "observed_not_converged": int(unconverged.sum()), "agreeing": int(agree.sum())})
    return pd.DataFrame(rows)


def front_rule_check(fronts: pd.DataFrame) -> pd.DataFrame:
    """For each period: front points, and how many have k_eff below the rule's exact bound for the nominal plant
    (rule.stable_interval at E = 0): a front of robust, non-oscillating points must sit below it."""
    rows = []
    fronts = fronts[np.isfinite(fronts["k_eff"])] if len(fronts) else fronts  # the laws the rule models
    for period, g in fronts.groupby("period"):
        k_hi = rule.stable_interval(PERIODS[period], 0.0)[1]
        rows.append({"period": period, "k_hi_nominal": k_hi, "front_points": len(g),
                     "below_bound": int((g["k_eff"] < k_hi).sum()), "largest_k_eff": float(g["k_eff"].max())})
    return pd.DataFrame(rows)


def robust_counts(designs: pd.DataFrame) -> list[str]:
    """Markdown: the sampled design points per variant and cell that are robust (no failed plant among the nominal
    plant, the draws and, when the study ran vertices, the matched vertices), and then those robust on the nominal
    plant and the draws alone and those robust on the nominal plant, the draws and the 4 raw box corners; then a
    plain sentence for every variant and cell with no robust point, and one for every cell with no point robust on
    the box corners."""
    sampled = designs[~designs["reference"]]
    with_vertices = "robust_without_vertices" in sampled
    keys = ["variant", "scenario", "period"]
    agg = {"points": ("design", "count"), "robust": ("robust", "sum")}
    if with_vertices:
        agg["robust_without_vertices"] = ("robust_without_vertices", "sum")
        agg["robust_on_box_corners"] = ("robust_on_box_corners", "sum")
    table = sampled.groupby(keys, sort=True).agg(**agg).reset_index()
    head = ("| variant | scenario | period | design points | robust"
            + (" (nominal, draws, matched vertices) | robust on the nominal plant and the draws alone | robust on "
               "the nominal plant, the draws and the 4 box corners |" if with_vertices else " |"))
    lines = ["## Robust design points per cell", "", head,
             "|---|---|---|---|---|" + ("---|---|" if with_vertices else "")]
    for r in table.itertuples():
        lines.append(f"| {r.variant} | {r.scenario} | {r.period} | {r.points} | {r.robust} |"
                     + (f" {r.robust_without_vertices} | {r.robust_on_box_corners} |" if with_vertices else ""))
    lines.append("")
    for r in table.itertuples():
        if r.robust == 0:
            lines.append(f"- {r.period} {r.scenario}: no design point of {r.variant} is robust (0 of {r.points}"
                         + (f"; {r.robust_without_vertices} without the vertices)" if with_vertices else ")"))
    if with_vertices:
        for (scenario, period), cell in table.groupby(["scenario", "period"], sort=True):
            if cell["robust_on_box_corners"].sum() == 0:
                lines.append(f"- {period} {scenario}, judged on the 4 raw box corners instead of the matched "
                             f"vertices: no design point of any variant is robust (0 of {int(cell['points'].sum())}; "
                             f"{int(cell['robust'].sum())} on the matched vertices)")
    return lines + [""]


def answer_text(dominance: pd.DataFrame, agreement: pd.DataFrame, front_check: pd.DataFrame,
                designs: pd.DataFrame | None = None) -> str:
    """The study's answer as Markdown: per cell and fuzzy variant, whether it beats SMC and where; with `designs`,
    first the robust points per variant and cell (robust_counts)."""
    lines = robust_counts(designs) if designs is not None else []
    lines += ["## Where does a variant beat SMC? (robust points: no failed plant)", ""]
    main = dominance[dominance["x_metric"] == "u_total_variation"]
    for r in main.itertuples():
        if not getattr(r, "robust_points", 0) or pd.isna(getattr(r, "front_points", np.nan)):
            lines.append(f"- {r.period} {r.scenario} {r.variant}: no robust design point")
            continue
        text = (f"- {r.period} {r.scenario} {r.variant}: {int(r.beating)} of {int(r.front_points)} front points "
                f"(u_total_variation vs iae) not dominated by any SMC point")
        ratio = getattr(r, "best_y_ratio", float("nan"))
        if int(r.beating) and np.isfinite(ratio):
            text += f"; best IAE at no more chattering: {ratio:.3f} x SMC's"
            ranges = [f"{f} {getattr(r, f + '_min'):.3g}..{getattr(r, f + '_max'):.3g}" for f in RANGES
                      if hasattr(r, f + "_min") and not pd.isna(getattr(r, f + "_min"))]
            if ranges:
                text += " (" + ", ".join(ranges) + ")"
        lines.append(text)
    lines += ["", "## Agreement with the sampling rule (every run; the rule's verdict from k_eff, T and E)", "",
              "| period | variant | rule | runs | oscillating | end stop | not converged | agreeing |",
              "|---|---|---|---|---|---|---|---|"]
    for r in agreement.itertuples():
        lines.append(f"| {r.period} | {r.variant} | {r.rule} | {r.runs} | {r.observed_oscillating} | "
                     f"{r.observed_end_stop} | {r.observed_not_converged} | {r.agreeing} ({r.agreeing / r.runs:.0%}) |")
    lines += ["", "| period | exact bound k_hi (E = 0) | front points | below the bound | largest k_eff on a front |",
              "|---|---|---|---|---|"]
    for r in front_check.itertuples():
        lines.append(f"| {r.period} | {r.k_hi_nominal:.4g} | {r.front_points} | {r.below_bound} | {r.largest_k_eff:.4g} |")
    return "\n".join(lines) + "\n"
