"""The figures of a design run (`fsmc-harness run-design`), labelled with the design's state and input names and
units (harness.design.naming):

- STEM_states.png: every state x_i against its reference x_ref,i (one row each; the output of interest marked);
  for a design that tracks outputs ([tracking] mode 'output' or 'model'), first each output y_j = (C_y x)_j
  against its reference r_j, then the states alone (their x_ref is made inside the FMU and not recorded);
- STEM_control.png: each input u_j with its saturation +-u_max,j, and each sliding function s_j (4);
- STEM_phase.png: the phase portrait of the first two states' errors e_1 = x_1 - x_ref,1 against e_2, with the
  sliding line s = c_1 e_1 + c_2 e_2 = 0 when n = 2 (for a design that tracks outputs: x_1 against x_2).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from harness.design import naming  # noqa: E402
from harness.design.scenario import DesignScenario  # noqa: E402
from harness.simulation.master import Recording  # noqa: E402
from harness.output.results import save_figure  # noqa: E402


def _save(fig: plt.Figure, path: Path) -> None:
    """Save a PNG atomically at 100 dpi (harness.output.results.save_figure)."""
    save_figure(fig, path, dpi=100)


def _labels(fig: plt.Figure) -> list[str]:
    return [text for ax in fig.axes for text in (ax.get_xlabel(), ax.get_ylabel()) if text]


def design_run_figures(rec: Recording, scenario: DesignScenario, folder: Path, stem: str,
                       title: str) -> dict[Path, list[str]]:
    """Write the three figures of one run into folder (STEM_states.png, STEM_control.png, STEM_phase.png);
    return each path with its axis labels."""
    design = scenario.design
    rows = rec.rows
    t = rec.columns["time"][:rows]

    def col(name: str) -> np.ndarray:
        return rec.columns[name][:rows]

    x_units, u_units = naming.units(design, "x"), naming.units(design, "u")
    written: dict[Path, list[str]] = {}

    tracks = scenario.tracks_outputs
    rows_out = design.m if tracks else 0
    fig, axes = plt.subplots(rows_out + design.n, 1, figsize=(7.5, 1.9 * (rows_out + design.n) + 0.8), sharex=True,
                             squeeze=False)
    for j in range(rows_out):  # y_j = (C_y x)_j against r_j
        ax = axes[j, 0]
        ax.plot(t, col(f"y[{j + 1}]"), lw=1.0, label=f"y{j + 1} = (C_y x)_{j + 1}")
        ax.plot(t, col(f"r[{j + 1}]"), "k--", lw=0.8, label=f"r{j + 1}")
        ax.set_ylabel(f"y{j + 1}")
        ax.legend(fontsize=7, loc="best", title="output of interest" if j == scenario.output else None,
                  title_fontsize=7)
        ax.grid(alpha=0.3)
    for i, ax in enumerate(axes[rows_out:, 0]):
        name = design.state_names[i]
        ax.plot(t, col(f"x[{i + 1}]"), lw=1.0, label=name)
        if not tracks:
            ax.plot(t, col(f"x_ref[{i + 1}]"), "k--", lw=0.8, label=f"{name} reference")
        ax.set_ylabel(naming.label(name, x_units[i]))
        ax.legend(fontsize=7, loc="best", title="output of interest" if i == scenario.output and not tracks else None,
                  title_fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{title}: {'outputs against r, and states' if tracks else 'states and references'}", fontsize=9)
    fig.tight_layout()
    path = folder / f"{stem}_states.png"
    written[path] = _labels(fig)
    _save(fig, path)

    fig, axes = plt.subplots(2 * design.m, 1, figsize=(7.5, 1.9 * 2 * design.m + 0.8), sharex=True, squeeze=False)
    for j in range(design.m):
        name = design.input_names[j]
        ax = axes[2 * j, 0]
        ax.plot(t, col(f"u[{j + 1}]"), lw=0.8, label=name)
        for sign in (1, -1):
            ax.axhline(sign * design.u_max[j], color="r", ls=":", lw=0.8, label="+-u_max" if sign > 0 else None)
        ax.set_ylabel(naming.label(name, u_units[j]))
        ax.legend(fontsize=7, loc="best")
        ax = axes[2 * j + 1, 0]
        ax.plot(t, col(f"s[{j + 1}]"), lw=0.8)
        ax.set_ylabel(f"s[{j + 1}] ({name})")
    for ax in axes[:, 0]:
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{title}: control and sliding function", fontsize=9)
    fig.tight_layout()
    path = folder / f"{stem}_control.png"
    written[path] = _labels(fig)
    _save(fig, path)

    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    e = [col(f"x[{i}]") - (0.0 if tracks else col(f"x_ref[{i}]")) for i in (1, 2)]
    ax.plot(e[0], e[1], lw=0.8)
    ax.plot(e[0][:1], e[1][:1], "go", ms=4, label="start")
    c = design.C[0]
    if design.n == 2 and c[1] != 0 and not tracks:
        span = np.array([e[0].min(), e[0].max()])
        ax.plot(span, -c[0] / c[1] * span, "k--", lw=0.8, label="s = 0")
    kind = "" if tracks else " error"
    ax.set_xlabel(naming.label(f"{design.state_names[0]}{kind}", x_units[0]))
    ax.set_ylabel(naming.label(f"{design.state_names[1]}{kind}", x_units[1]))
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    ax.set_title(f"{title}: phase portrait", fontsize=9)
    fig.tight_layout()
    path = folder / f"{stem}_phase.png"
    written[path] = _labels(fig)
    _save(fig, path)
    return written
