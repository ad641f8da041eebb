"""Figures of the study: Pareto fronts per controller and the rule check (PNG, matplotlib Agg)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from harness.study.pareto import front  # noqa: E402

COLOURS = {"smc": "tab:blue", "fsmc": "tab:red", "fsmc_sgn": "tab:purple", "fsmc24": "tab:green",
           "fsmc25": "tab:orange", "constant_rate": "tab:cyan", "exponential_rate": "tab:brown",
           "super_twisting": "tab:pink", "discrete": "tab:olive", "discrete_bl": "tab:gray"}
MARKERS = {"smc_literal": "s", "fsmc_literal": "D", "smc_bl50": "^", "fsmc_bl50": "v", "constant_rate_centre": "o",
           "exponential_rate_centre": "p", "super_twisting_centre": "h", "discrete_centre": "P",
           "discrete_bl_centre": "X"}


def _save(fig: plt.Figure, path: Path) -> None:
    """Write the figure to a temporary name next to `path`, then rename it into place."""
    tmp = path.with_name(f".{path.stem}.tmp.png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(tmp, dpi=110)
    tmp.replace(path)
    plt.close(fig)


def pareto_figure(designs: pd.DataFrame, x: str, y: str, path: Path) -> None:
    """A 2 x 2 grid (period x scenario): robust design points of every variant as dots, each variant's front as a
    line, the reference settings (literal constants, report's boundary layer) as markers when robust. Points with
    x <= 0 or a non-finite objective are left out of the (log-x) plot, not of the fronts' CSV."""
    cells = sorted({(p, s) for p, s in zip(designs["period"], designs["scenario"])})
    fig, axes = plt.subplots(2, 2, figsize=(12, 9), squeeze=False)
    for ax, (period, scenario) in zip(axes.flat, cells):
        cell = designs[(designs["period"] == period) & (designs["scenario"] == scenario) & designs["robust"]]
        cell = cell[np.isfinite(cell[x]) & np.isfinite(cell[y]) & (cell[x] > 0)]   # log axis: x > 0 only
        for variant, g in cell[~cell["reference"]].groupby("variant"):
            c = COLOURS.get(variant, "k")
            finite = g
            ax.scatter(finite[x], finite[y], s=6, color=c, alpha=0.25)
            f = front(finite, x, y)
            ax.plot(f[x], f[y], "-o", color=c, ms=3, label=f"{variant} ({len(g)} robust)")
        for ref, g in cell[cell["reference"]].groupby("design"):
            ax.scatter(g[x], g[y], marker=MARKERS.get(ref, "x"), s=60, facecolor="none", edgecolor="k", label=ref)
        if len(cell):
            ax.set_xscale("log")
        ax.set_title(f"{scenario}, {period}: worst over plants")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    _save(fig, path)


def rule_check_figure(check: pd.DataFrame, path: Path) -> None:
    """u_hf_power_fraction and tail_flip_share against k_eff per period and E, with the rule's bounds."""
    periods = sorted(check["period"].unique())
    fig, axes = plt.subplots(1, len(periods), figsize=(6 * len(periods), 4.5), squeeze=False)
    for ax, period in zip(axes.flat, periods):
        for (e, g), c in zip(check[check["period"] == period].groupby("E"), ("tab:blue", "k", "tab:red")):
            ax.plot(g["k_eff"], g["u_hf_power_fraction"], "-o", ms=3, color=c, label=f"E = {e:+.1f}: HF share")
            ax.plot(g["k_eff"], g["tail_flip_share"], ":x", ms=3, color=c, label=f"E = {e:+.1f}: tail flip share")
            if np.isfinite(g["k_hi"].iloc[0]):
                ax.axvline(g["k_hi"].iloc[0], color=c, ls="--", lw=1)
            ax.axvline(g["k_first_order"].iloc[0], color=c, ls="-.", lw=0.8)
        ax.set_xscale("log")
        ax.set_xlabel("k_eff = gain(0)/phi_bl [V/(m/s2)]")
        ax.set_title(f"SMC boundary layer, free motion, {period}: -- exact bound, -. first-order")
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    _save(fig, path)

