"""The study's ranking of the switching laws: per cell, which variant tracks best at a given chattering budget.

For each cell (period, scenario), each variant and each chattering budget tau (BUDGETS, in V/s of the total variation
of u), over the variant's sampled design points that are robust (the reading `robust` or `robust_bounded` of
harness.study.run.designs_table; the references are left out):

  best_iae        the smallest IAE [m s] of a point whose u_total_variation <= tau: the variant's front read at tau
                  ("IAE at equal TV of u"); both objectives are the worst over the judged plants
  settling        that point's settling_time [s], the worst over the judged plants (inf: it does not settle within
                  the 2 % band on one of them)
  best_settling   the smallest worst-plant settling_time of any of the variant's robust points with TV <= tau
  iae_vs_best     best_iae / the cell's best best_iae at tau (1 for the best variant)
  iae_vs_fsmc     best_iae / the tanh-law FSMC's best_iae at tau (NaN where the FSMC has no such point)
  rank            1 + the number of variants with a smaller best_iae at tau (variants without a point at tau are
                  not ranked there)

and, per cell and variant, least_tv: the smallest TV of u of any robust point (the front's low-chattering end), with
its IAE.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

#: Chattering budgets [V/s of the total variation of u, worst over the judged plants].
BUDGETS = (1.0, 3.0, 10.0)
#: The variant the ranking compares every other against.
FSMC = "fsmc"
#: The two readings of "robust" the ranking is made for.
READINGS = ("robust", "robust_bounded")


def ranking_table(designs: pd.DataFrame, reading: str = "robust", budgets: tuple[float, ...] = BUDGETS) -> pd.DataFrame:
    """One row per cell, variant and budget (the columns of the module docstring, plus robust_points, least_tv,
    iae_at_least_tv, design: the point giving best_iae, and reading)."""
    rows = []
    sampled = designs[~designs["reference"]]
    for (period, scenario), cell in sampled.groupby(["period", "scenario"], sort=True):
        robust = cell[cell[reading].astype(bool)]
        per_variant = {}
        for variant in sorted(cell["variant"].unique()):
            group = robust[robust["variant"] == variant]
            finite = group[np.isfinite(group["u_total_variation"]) & np.isfinite(group["iae"])]
            least = finite.loc[finite["u_total_variation"].idxmin()] if len(finite) else None
            per_variant[variant] = finite
            for tau in budgets:
                inside = finite[finite["u_total_variation"] <= tau]
                best = inside.loc[inside["iae"].idxmin()] if len(inside) else None
                rows.append({"reading": reading, "period": period, "scenario": scenario, "variant": variant,
                             "budget": tau, "robust_points": len(group),
                             "least_tv": float(least["u_total_variation"]) if least is not None else math.nan,
                             "iae_at_least_tv": float(least["iae"]) if least is not None else math.nan,
                             "best_iae": float(best["iae"]) if best is not None else math.nan,
                             "design": best["design"] if best is not None else "",
                             "tv": float(best["u_total_variation"]) if best is not None else math.nan,
                             "settling": float(best["settling_time"]) if best is not None else math.nan,
                             "best_settling": float(inside["settling_time"].min()) if len(inside) else math.nan})
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    keys = ["period", "scenario", "budget"]
    best = table.groupby(keys)["best_iae"].transform("min")
    fsmc = table[table["variant"] == FSMC].set_index(keys)["best_iae"]
    fsmc_at = [fsmc.get(tuple(k), math.nan) for k in table[keys].itertuples(index=False)]
    with np.errstate(invalid="ignore", divide="ignore"):
        table["iae_vs_best"] = table["best_iae"] / best
        table["iae_vs_fsmc"] = table["best_iae"] / np.array(fsmc_at, float)
    table["rank"] = table.groupby(keys)["best_iae"].rank(method="min")
    return table


def _number(value: float, fmt: str = ".3g") -> str:
    return "-" if not np.isfinite(value) else format(value, fmt)


def ranking_text(table: pd.DataFrame) -> str:
    """Markdown: per reading and cell, the variants ordered by their best IAE at the smallest budget at which they
    have a robust point (then by the next budget), with the IAE at each budget (and its ratio to the FSMC's), the
    least TV reached, and the worst-plant settling time of the point ranked at the middle budget."""
    if table.empty:
        return ""
    budgets = sorted(table["budget"].unique())
    middle = budgets[len(budgets) // 2]
    lines = ["## Ranking of the switching laws at equal chattering (harness/study/ranking.py)", "",
             "Per cell: the best IAE [m s] among a variant's robust points whose total variation of u is at most the "
             "budget (both the worst over the judged plants), in brackets its ratio to the tanh-law FSMC's at the same "
             "budget; the least TV of u [V/s] any robust point reaches; the worst-plant settling time [s] of the "
             f"point giving the IAE at {middle:g} V/s. Ordered by the IAE at the smallest budget a variant reaches.",
             ""]
    for reading in [r for r in READINGS if r in set(table["reading"])]:
        part = table[table["reading"] == reading]
        title = {"robust": "Robust as the study judges it (any sustained sign flip of s is a failure)",
                 "robust_bounded": "Robust in the bounded reading (an oscillation of s with at most 1 mm of late "
                                   "position error is not a failure)"}[reading]
        lines += [f"### {title}", ""]
        for (period, scenario), cell in part.groupby(["period", "scenario"], sort=True):
            at = {(r.variant, r.budget): r for r in cell.itertuples()}
            variants = sorted(cell["variant"].unique())

            def order_key(variant: str) -> tuple:
                for i, tau in enumerate(budgets):
                    value = at[(variant, tau)].best_iae
                    if np.isfinite(value):
                        return (i, value)
                return (len(budgets), 0.0)

            lines += [f"{scenario}, {period}:", "",
                      "| variant | robust points | least TV [V/s] (IAE) | "
                      + " | ".join(f"IAE at TV <= {tau:g}" for tau in budgets)
                      + f" | settling at {middle:g} V/s |",
                      "|---|---|---|" + "---|" * len(budgets) + "---|"]
            for variant in sorted(variants, key=order_key):
                cells = []
                for tau in budgets:
                    row = at[(variant, tau)]
                    text = _number(row.best_iae, ".4g")
                    if np.isfinite(row.best_iae) and np.isfinite(row.iae_vs_fsmc) and variant != FSMC:
                        text += f" ({row.iae_vs_fsmc:.2f}x)"
                    cells.append(text)
                first = at[(variant, budgets[0])]
                lines.append(f"| {variant} | {int(first.robust_points)} | {_number(first.least_tv)} "
                             f"({_number(first.iae_at_least_tv, '.4g')}) | " + " | ".join(cells)
                             + f" | {_number(at[(variant, middle)].settling)} |")
            lines.append("")
    return "\n".join(lines) + "\n"
