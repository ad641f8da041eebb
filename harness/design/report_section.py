"""The design examples in the report: every design scenario run with plain SMC and with the design's fuzzy law,
a figure per scenario and one Markdown section (the design's matrices and poles, the metrics, the commands)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from harness.simulation.master import Recording  # noqa: E402
from harness.design.scenario import SCENARIOS, DesignScenario, load_design_scenario, run_design_scenario  # noqa: E402
from harness.design.summary import pole_errors  # noqa: E402

#: The two controllers every design scenario is run with: plain SMC (fuzzy_mode 0) and the design file's law.
VARIANTS = ("smc", "design")


@dataclass
class DesignRun:
    """One design scenario under one controller variant."""

    scenario: DesignScenario
    variant: str
    recording: Recording
    metrics: dict[str, float]


def shipped_scenarios() -> list[str]:
    """Names of the design scenarios in designs/scenarios/."""
    return sorted(p.stem for p in SCENARIOS.glob("*.toml"))


def run_all(dist: Path, names: list[str] | None = None) -> list[DesignRun]:
    """Every design scenario (default: all shipped) with both variants."""
    runs = []
    for name in names or shipped_scenarios():
        scenario = load_design_scenario(name)
        for variant in VARIANTS:
            overrides = {"fuzzy_mode": 0} if variant == "smc" else {}
            rec = run_design_scenario(scenario, dist, overrides)
            metrics = scenario.metrics(rec) if rec.complete else {}
            runs.append(DesignRun(scenario, variant, rec, metrics))
    return runs


def figure(runs: list[DesignRun], path: Path) -> None:
    """Relative state errors e_i / max|e_i| (output errors y_j - r_j for a design that tracks y = C_y x), inputs
    u_j and sliding functions s_j against time, one column per variant; legends with the design's state and input
    names and units."""
    fig, axes = plt.subplots(3, len(runs), figsize=(5.5 * len(runs), 7.5), sharex=True, squeeze=False)
    for col, run in enumerate(runs):
        rec, design = run.recording, run.scenario.design
        t = rec.columns["time"][:rec.rows]
        if run.scenario.tracks_outputs:  # the outputs y = C_y x against r
            errors = [(f"y{j}", f"y[{j}]", f"r[{j}]", "") for j in range(1, design.m + 1)]
        else:
            errors = [(design.state_names[i - 1], f"x[{i}]", f"x_ref[{i}]", design.state_units[i - 1])
                      for i in range(1, design.n + 1)]
        for name, value, reference, unit in errors:
            e = rec.columns[value][:rec.rows] - rec.columns[reference][:rec.rows]
            peak = np.abs(e).max()
            unit = f" {unit}" if unit else ""
            axes[0, col].plot(t, e / peak if peak > 0 else e, lw=1, label=f"{name} error / {peak:.3g}{unit}")
        for j in range(1, design.m + 1):
            unit = f" [{design.input_units[j - 1]}]" if design.input_units[j - 1] else ""
            axes[1, col].plot(t, rec.columns[f"u[{j}]"][:rec.rows], lw=0.8, label=f"{design.input_names[j - 1]}{unit}")
            axes[2, col].plot(t, rec.columns[f"s[{j}]"][:rec.rows], lw=0.8, label=f"s{j} ({design.input_names[j - 1]})")
        law = "SMC (fuzzy_mode 0)" if run.variant == "smc" else f"design law: fuzzy '{design.fuzzy_law}'"
        axes[0, col].set_title(law, fontsize=9)
        for row, label in enumerate(("relative error", "u", "s")):
            axes[row, col].set_ylabel(label)
            axes[row, col].grid(alpha=0.3)
            axes[row, col].legend(fontsize=7, loc="best")
        axes[2, col].set_xlabel("time [s]")
    fig.suptitle(runs[0].scenario.raw.scenario.title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fmt(value: float) -> str:
    if isinstance(value, float) and math.isinf(value):
        return "never"
    if isinstance(value, float) and math.isnan(value):  # overshoot of a run whose reference asks no step
        return "n/a"
    return f"{value:.4g}"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def section(runs: list[DesignRun], figures: dict[str, str]) -> str:
    """The report's Markdown section on the design examples."""
    lines = ["## Section II as a product: the design examples", "",
             "Each design file in `designs/` is built into a controller FMU and a plant FMU "
             "(`python build_fmu.py --design designs/NAME.toml`) and run on its scenario in `designs/scenarios/` by "
             "the generic master, with plain SMC (fuzzy_mode 0) and with the design file's fuzzy law. The plant is "
             "the design's linear model (1), integrated exactly; settling and reaching are defined in "
             "`harness/design/metrics.py` (settling, overshoot and steady-state error of the scenario's output of "
             "interest: settled within 2 % of its step of where each transient ends, overshoot in % of the step, the "
             "mean error over the last 10 % of the run; reaching: |phi| within its boundary layer or 1 % of its "
             "largest value).", ""]
    by_scenario: dict[str, list[DesignRun]] = {}
    for run in runs:
        by_scenario.setdefault(run.scenario.name, []).append(run)
    for name, group in by_scenario.items():
        scenario = group[0].scenario
        design = scenario.design
        lines += [f"### {_cell(scenario.raw.scenario.title)}", "",
                  f"Design `{design.path.name}` (n = {design.n}, m = {design.m}): {_cell(design.description)}", "",
                  f"Scenario `{scenario.path.name}`: {_cell(scenario.raw.scenario.source)}", ""]
        errors = pole_errors(design)
        if errors:
            lines.append("Sliding poles requested / achieved (eigenvalues of A - B K_E): " + ", ".join(
                f"{r:.4g} / {a:.6g}" for r, a, _ in errors) + ".")
        else:
            lines.append("C given; sliding poles: " + ", ".join(f"{p:.6g}" for p in design.sliding_poles()) + ".")
        units = scenario.metric_units()
        lines += ["", f"Output of interest: {scenario.output_label()[0]}.", "",
                  "| controller | " + " | ".join(f"{k} [{units[k]}]" for k in units) + " |",
                  "| --- | " + " | ".join("---" for _ in units) + " |"]
        for run in group:
            label = "SMC" if run.variant == "smc" else f"FSMC ({design.fuzzy_law})"
            if not run.recording.complete:
                lines.append(f"| {label} | failed: {_cell(str(run.recording.error))} |" + " |" * (len(units) - 1))
                continue
            lines.append(f"| {label} | " + " | ".join(_fmt(run.metrics[k]) for k in units) + " |")
        lines += ["", f"![{name}]({figures[name]})", "",
                  f"Reproduce: `python build_fmu.py --design designs/{design.path.name}` then "
                  f"`python -m harness run-design {name}`.", ""]
    return "\n".join(lines)


def build(out: Path, dist: Path, figure_dir: str = "figures") -> tuple[str, list[DesignRun]]:
    """Run every design scenario whose two FMUs are in dist, write the figures under out/figure_dir, return the
    section (which names the scenarios left out for want of their FMUs) and the runs."""
    ready, missing = [], []
    for name in shipped_scenarios():
        design = load_design_scenario(name).design.name
        built = all((Path(dist) / f"{d}.fmu").is_file() for d in (design, f"{design}_plant"))
        (ready if built else missing).append((name, design))
    runs = run_all(dist, [name for name, _ in ready]) if ready else []
    figures = {}
    by_scenario: dict[str, list[DesignRun]] = {}
    for run in runs:
        by_scenario.setdefault(run.scenario.name, []).append(run)
    for name, group in by_scenario.items():
        figure(group, out / figure_dir / f"design_{name}.png")
        figures[name] = f"{figure_dir}/design_{name}.png"
    text = section(runs, figures)
    if missing:
        text += "\nNot run (their FMUs are not in the FMU folder; build them with `python build_fmu.py --design "
        text += "designs/NAME.toml`): " + ", ".join(f"`{n}` (design `{d}`)" for n, d in missing) + ".\n"
    return text, runs
