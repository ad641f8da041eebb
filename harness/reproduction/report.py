"""report.md: the reproduction report written by `python -m harness validate`.

The report is built from parts that report_html.py renders too: each section's text as Markdown lines, and each
table as a header and rows of Markdown-inline cells (code spans, bold), with the command that reproduces it.
"""
from __future__ import annotations

import datetime as dt
import math
from typing import TYPE_CHECKING

import numpy as np

from harness.analysis.endstops import CONTACT_TOLERANCE
from harness.analysis.metrics import HF_CUTOFF_HZ, METRIC_UNITS, REACHING_BAND, SETTLING_BAND
from harness.output.results import UNBOUNDED_METRICS
from harness.inputs.scenarios import PAPER_SCENARIOS, load_scenario
from harness.analysis.sweep import SweepResult
from harness.reproduction.claims import VERDICTS

if TYPE_CHECKING:
    from harness.reproduction.evidence import Validation

VARIANT_TEXT = {
    "literal": "the paper's Section III-C constants as printed (pure sgn in (35), sigma_t = 100)",
    "boundary_layer": "the same constants with a boundary layer phi_bl = 50 m/s2 on u_sw and the fuzzy tanh width "
                      "sigma_phi = phi_bl * b_hat (the same width in s)",
}


#: The file holding the named controller parameter sets used in this report (`--params NAME`).
PARAMETER_SETS_FILE = "reference_data/parameter_sets.toml"
CONTROLLERS = ("smc", "fsmc")


def cell(text: object) -> str:
    """Text made safe for one cell of a Markdown table: `|` escaped as `\\|` (which GitHub-flavoured Markdown
    also honours inside code spans) and line breaks as spaces."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def table(header: list[str], rows: list[list[object]]) -> list[str]:
    """A Markdown table: header, separator and rows, every cell escaped by cell(); every row has len(header)
    cells."""
    out = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        if len(row) != len(header):
            raise ValueError(f"table row has {len(row)} cells, header {len(header)}: {row!r}")
        out.append("| " + " | ".join(cell(c) for c in row) + " |")
    return out


def run_command(scenario: str, controller: str, variant: str) -> str:
    """The command line that reproduces one run of the report."""
    return f"python -m harness run {scenario} --controller {controller} --params {variant}"


def sweep_command(scenario: str, controller: str, variant: str, runs: int, seed: int) -> str:
    """The command line that reproduces one sweep of the report."""
    return (f"python -m harness sweep {scenario} --controller {controller} --params {variant} --runs {runs} "
            f"--seed {seed}")


def _fmt(value: float, metric: str | None = None) -> str:
    """A number with 3 significant digits; NaN/None as "n/a"; +inf as the metric's meaning ("never settled")."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, float) and math.isinf(value):
        return UNBOUNDED_METRICS.get(metric or "", "inf")
    if value == 0:
        return "0"
    return f"{value:.3g}" if abs(value) >= 1e-3 else f"{value:.2e}"


def metrics_columns(val: "Validation", scenario: str) -> list[tuple[str, str]]:
    """(parameter set, controller) of each run of `scenario` in the validation, in the report's column order."""
    return [(v, c) for v in ("literal", "boundary_layer") for c in CONTROLLERS if (scenario, v, c) in val.metrics]


def metrics_table_data(val: "Validation", scenario: str) -> tuple[list[str], list[list[object]]]:
    """Header and rows of the metrics table of one scenario: a column per parameter set and controller."""
    columns = metrics_columns(val, scenario)
    rows = [[name, unit, *[_fmt(val.metrics[(scenario, v, c)].get(name, float("nan")), name) for v, c in columns]]
            for name, unit in METRIC_UNITS.items()]
    return ["metric", "unit", *[f"{c.upper()} {v}" for v, c in columns]], rows


def _metrics_table(val: "Validation", scenario: str) -> list[str]:
    """The metrics of one scenario, a column per parameter set and controller, and the command of each column."""
    lines = table(*metrics_table_data(val, scenario))
    lines += ["", "Reproduce a column:", ""]
    lines += [f"- {c.upper()} {v}: `{run_command(scenario, c, v)}`" for v, c in metrics_columns(val, scenario)]
    return lines


def _limit_cycle_text(val: "Validation") -> list[str]:
    """Plain statements of what the literal design does at each sample period, from the recorded runs."""
    out = []
    for scenario, period in (("free_motion", "1 ms"), ("free_motion_10ms", "10 ms"), ("free_motion_fine", "10 us")):
        frame = val.frames.get((scenario, "literal", "smc"))
        if frame is None:
            continue
        m = val.metrics[(scenario, "literal", "smc")]
        tail = frame.iloc[int(0.8 * len(frame)):]
        u_tail = tail["u"].to_numpy()
        out.append(f"- Literal SMC at a {period} controller sample period: x goes from {frame['x'].iloc[0]:.3f} m "
                   f"to {frame['x'].iloc[-1]:.4f} m in {frame['time'].iloc[-1]:.2f} s (target "
                   f"{frame['x_ref'].iloc[-1]:.3f} m); "
                   + (f"settling time {_fmt(m['settling_time'])} s" if math.isfinite(m["settling_time"])
                      else "it never settles") + "; over the last 20% of the run u spans "
                   f"[{u_tail.min():.3f}, {u_tail.max():.3f}] V with {_fmt(m['s_sign_changes'])} sign changes of s "
                   f"per second and {_fmt(100 * m['u_hf_power_fraction'])}% of u's power above {HF_CUTOFF_HZ:g} Hz.")
    return out


def _on_stop(res: SweepResult):
    """The rows of a sweep's runs whose piston touched an end stop."""
    runs = res.runs
    if "lower_stop_time" not in runs:
        return runs.iloc[0:0]
    return runs[(runs["lower_stop_time"] > 0) | (runs["upper_stop_time"] > 0)]


SWEEP_HEADER = ["parameter set", "controller", "runs", "complete", "settling_time median / worst [s]",
                "steady_state_error worst [m]", "rms_error worst [m]", "u_total_variation median [V/s]",
                "runs on an end stop", "reproduce"]


def sweep_rows(val: "Validation") -> list[list[object]]:
    """One row per sweep, in the order of val.sweeps: counts, worst metrics, end-stop contacts, and the command
    that reproduces it."""
    rows = []
    for (variant, controller), res in val.sweeps.items():
        runs = res.runs
        complete = runs[runs["complete"]]
        rows.append([variant, controller.upper(), len(runs), len(complete),
                     f"{_fmt(float(complete['settling_time'].median()), 'settling_time')} / "
                     f"{_fmt(float(complete['settling_time'].max()), 'settling_time')}",
                     _fmt(float(complete["steady_state_error"].max())), _fmt(float(complete["rms_error"].max())),
                     _fmt(float(complete["u_total_variation"].median())), len(_on_stop(res)),
                     f"`{sweep_command(res.scenario, controller, variant, len(runs), res.seed)}`"])
    return rows


def sweep_stem(res: SweepResult, variant: str, controller: str) -> str:
    """The file stem of a sweep's CSVs in runs/ (`<stem>_runs.csv`, `<stem>_envelope.csv`)."""
    return f"sweep_{res.scenario}_{variant}_{controller}"


def _sweep_table(val: "Validation") -> list[str]:
    """One row per sweep: counts, worst metrics, end-stop contacts, and the command that reproduces it."""
    return table(SWEEP_HEADER, sweep_rows(val))


#: A sweep's plants on an end stop are listed one by one up to this many; beyond, the report summarizes them.
MAX_LISTED_STOP_RUNS = 30


def sweep_stop_lines(val: "Validation") -> list[str]:
    """Which swept plants put the piston on an end stop, with their parameters (as % of nominal)."""
    out = []
    for (variant, controller), res in val.sweeps.items():
        hits = _on_stop(res)
        params = list(res.nominal)
        head = f"- {variant} {controller.upper()}: {len(hits)} of {len(res.runs)} plants touched an end stop"
        if hits.empty:
            out.append(head + ".")
            continue
        lower = int((hits["lower_stop_time"] > 0).sum())
        upper = int((hits["upper_stop_time"] > 0).sum())
        out.append(head + f" ({lower} the lower one, x = 0; {upper} the upper one, x = L).")
        if len(hits) > MAX_LISTED_STOP_RUNS:
            spread = ", ".join(f"{p} {100 * hits[p].min() / res.nominal[p] - 100:+.0f}..."
                               f"{100 * hits[p].max() / res.nominal[p] - 100:+.0f}%" for p in params)
            out.append(f"  Over these plants the parameters range over {spread} (deviation from nominal); the "
                       "run-by-run list is in "
                       f"`runs/{sweep_stem(res, variant, controller)}_runs.csv` "
                       "(columns lower_stop_time, upper_stop_time, first_stop_contact).")
            continue
        out.append("")
        rows = [[int(r["run"]), *[f"{100 * r[p] / res.nominal[p] - 100:+.1f}" for p in params],
                 _fmt(float(r["lower_stop_time"])), _fmt(float(r["upper_stop_time"])),
                 _fmt(float(r["first_stop_contact"])), _fmt(float(r["steady_state_error"]))]
                for _, r in hits.iterrows()]
        out += ["  " + line for line in table(["run", *[f"{p} vs nominal [%]" for p in params],
                                                "on lower stop [s]", "on upper stop [s]", "first contact [s]",
                                                "steady_state_error [m]"], rows)]
        out.append("")
    return out


#: The metrics whose worst plant the report names per sweep.
WORST_METRICS = ("settling_time", "steady_state_error", "rms_error", "u_total_variation")
SWEEP_WORST_INTRO = ("The worst plant of each sweep per metric, with its parameters (deviation from nominal; `draw N` "
                     "is row `run` = N of the sweep's `_runs.csv`; an incomplete run counts as the worst):")


def sweep_worst_lines(val: "Validation") -> list[str]:
    """Per sweep, per metric of WORST_METRICS: the worst plant with its parameters (harness.analysis.sweep
    .worst_plants)."""
    from harness.analysis.robust_set import format_parameters
    from harness.analysis.sweep import worst_plants

    out = []
    for (variant, controller), res in val.sweeps.items():
        worst = worst_plants(res, WORST_METRICS)
        parts = [f"{m} {_fmt(w['value'], m)}{'' if math.isinf(w['value']) else ' ' + res.units.get(m, '')} at "
                 f"{w['plant']} "
                 f"({format_parameters(w['parameters'], res.nominal)})" for m, w in worst.items()]
        out.append(f"- {variant} {controller.upper()}: " + "; ".join(parts) + ".")
    return out


END_STOP_HEADER = ["scenario", "parameter set", "controller", "on lower stop (x = 0) [s]", "on upper stop (x = L) [s]",
                   "first contact [s]", "largest distance from that stop afterwards [mm]", "steady_state_error [m]",
                   "reproduce"]
NO_END_STOP = "No scenario run put the piston on an end stop."


def end_stop_rows(val: "Validation") -> list[list[object]]:
    """The scenario runs whose piston touched an end stop, a row each with the command of the run."""
    return [[name, variant, controller.upper(), _fmt(c.lower_time), _fmt(c.upper_time), _fmt(c.first_contact),
             _fmt(1e3 * c.distance_after), _fmt(val.metrics[(name, variant, controller)]["steady_state_error"]),
             f"`{run_command(name, controller, variant)}`"]
            for (name, variant, controller), c in val.contacts.items() if c.touched]


def _end_stop_text(val: "Validation") -> list[str]:
    """The scenario runs whose piston touched an end stop, as a table with the command of each run."""
    rows = end_stop_rows(val)
    return table(END_STOP_HEADER, rows) if rows else [NO_END_STOP]


#: A run whose x stays within this distance of the stop after first touching it is reported as kept there [m].
PINNED_DISTANCE = 0.005


def _end_stop_conclusion(val: "Validation") -> list[str]:
    """Conclusion bullets for the literal runs at the paper's sample periods that ended on or hit an end stop."""
    out = []
    for (name, variant, controller), c in val.contacts.items():
        if variant != "literal" or not c.touched or name.endswith("_fine"):
            continue
        m = val.metrics[(name, variant, controller)]
        pinned = c.distance_after <= PINNED_DISTANCE
        out.append(f"- Literal {controller.upper()} in `{name}`: "
                   + (f"drives the piston into the {'lower' if c.lower_time > 0 else 'upper'} end stop and keeps it "
                      "there: " if pinned else "the piston hits an end stop: ")
                   + f"{c.describe()}; steady-state error {_fmt(m['steady_state_error'])} m, settling: "
                   f"{_fmt(m['settling_time'], 'settling_time')}.")
    return out


def _claims_table(val: "Validation") -> list[str]:
    if not val.claims:
        return ["No claims were evaluated."]
    settings = list(val.claims[0].results)
    rows = [[c.id, f"\"{c.quote}\" ({c.location})", f"`{c.predicate}`" if not c.predicate.startswith("not testable")
             else c.predicate, *[c.results[s] for s in settings], f"**{c.verdict}**"] for c in val.claims]
    return table(["claim", "quote (location)", "predicate", *settings, "verdict"], rows)


#: The kept summary of the full design-space study (python -m harness study; reference_data/study/README.md).
STUDY_SUMMARY = "reference_data/study/full/summary.md"


def study_lines() -> list[str]:
    """The study section: the study's answer, from its kept summary (its headings one level down), or a note
    that it is missing."""
    from harness.paths import ROOT

    path = ROOT / STUDY_SUMMARY
    head = ["## Where does the fuzzy term beat SMC, and the other sliding-mode laws? The design-space study", "",
            "The full study (at least 10,000 closed-loop runs over phi_bl, u_Fm, sigma_phi and gamma_m for SMC and the "
            "FSMC laws, and over the parameters of the constant-rate and exponential-rate reaching laws with a boundary "
            "layer, super-twisting and the discrete-time reaching law, on the paper's surface (32), at 1 ms and 10 ms, free motion and digging, on the nominal plant, the +-30 % draws with the "
            "largest and smallest input-gain error and the 6 vertices of the plants the design assumes in K_v and C_d (the +-30 % box "
            "cut by the matching bound |E| <= 0.3 of (3b); the box's 2 corners outside it, E = -0.51 and +0.69, judged "
            "apart) runs by its own command; its summary is kept in "
            f"`{STUDY_SUMMARY}` (the command and seed in its first lines) and shown here. The sampling-aware design "
            "rule it is checked against is derived in `docs/sampling-rule.md`.", ""]
    if not path.is_file():
        return head + [f"(`{STUDY_SUMMARY}` is missing: run `python -m harness study`.)", ""]
    body = path.read_text(encoding="utf-8").splitlines()
    return head + ["##" + line if line.startswith("#") else line for line in body] + [""]


def by_verdict(val: "Validation") -> dict[str, list]:
    """The claims by verdict: every verdict of VERDICTS (in that order, empty lists included), then any other."""
    out: dict[str, list] = {v: [] for v in VERDICTS}
    for c in val.claims:
        out.setdefault(c.verdict, []).append(c)
    return out


#: The report's title.
TITLE = "Reproduction report: fuzzy sliding-mode control of an excavator arm axis"


def header_lines(val: "Validation") -> list[str]:
    """The title and what the report is about, with when and how fast it was generated."""
    now = dt.datetime.now(dt.timezone.utc).replace(microsecond=0).isoformat()
    return [
        f"# {TITLE}",
        "",
        "Ha, Nguyen, Rye, Durrant-Whyte, \"Fuzzy Sliding-Mode Controllers with Applications\", IEEE Trans. Ind. "
        "Electron. 48(1), 2001, Section III: the controller FMU `dist/fsmc.fmu` closed around the plant FMU "
        f"`dist/hydraulic_axis.fmu` by the harness. Generated by `python -m harness validate` at {now} "
        f"in {val.timings.get('total', float('nan')):.1f} s.",
    ]


def conclusion_lines(val: "Validation") -> list[str]:
    """The conclusion's bullets: the checks, the claims by verdict, what the literal design does, what to do."""
    failed = [c for c in val.checks if not c.passed]
    verdicts = by_verdict(val)
    reproduced, other, nowhere, untested = (verdicts[v] for v in VERDICTS)
    return [
        f"- Numerics: {len(val.checks) - len(failed)} of {len(val.checks)} acceptance checks pass"
        + (" (failed: " + ", ".join(c.name for c in failed) + ")." if failed else "."),
        f"- Claims: of {len(val.claims)} claims, {len(reproduced)} reproduce with the literal design at the "
        f"paper's sample periods, {len(other)} only with other parameters (boundary layer, or a 10 us sample "
        f"period), {len(nowhere)} nowhere, and {len(untested)} are not testable from the runs; see the claims "
        "table for which and with what numbers."
        + (" Reproduced with other parameters only: " + ", ".join(f"`{c.id}`" for c in other) + "." if other else ""),
        *_limit_cycle_text(val),
        *_end_stop_conclusion(val),
        "- What to do with this: with the printed constants the law is a high-gain relay (b_hat ~ 2.1e5, so "
        "tanh(b_hat s / 100) switches within |s| ~ 5e-4 m/s2), and its sampled-data behaviour is set by the "
        "controller's sample period, not by the sliding surface. At the paper's 1 ms and 10 ms it chatters in a "
        "limit cycle instead of sliding; at 10 us it slides as designed. For a sampled implementation use a "
        "boundary layer (phi_bl of tens of m/s2 at 1 ms; the runs below use 50 m/s2) and widen sigma_phi "
        "accordingly, or sample far faster than 1 ms.",
    ]


def parameters_lines() -> list[str]:
    """The plant, the controller, the parameter sets and the metric definitions (no heading)."""
    return [
        "Plant: Table I in SI (`fmu_src/hydraulic_axis/model.toml`, cited value by value in "
        "`reference_data/paper.toml`), friction smoothing v_s = 1e-3 m/s, end stops at 0 and L. Controller: "
        "c1 = 100, c2 = 20 (eigenvalues {-10, -10}), a_i_hat and b_hat by (30), delta_i = 0.3 a_i_hat/b_hat, "
        "epsilon = 0.3, v = 0.11, u_Fm = 0.3, sigma_t = 100, u_max = 10 V. SMC is fuzzy_mode 0 ((13)+(35)); "
        f"FSMC is fuzzy_mode 1 ((34)+(35)+(36)). Parameter sets (named data in `{PARAMETER_SETS_FILE}`, chosen "
        "with `--params NAME` on `run` and `sweep`):",
        "",
        *[f"- `{k}`: {t}." for k, t in VARIANT_TEXT.items()],
        "",
        f"Metric definitions (`harness/analysis/metrics.py`): settling within {SETTLING_BAND:.0%} of each step; reaching "
        f"when |s| first falls to {REACHING_BAND:.0%} of its value at the step; chattering as the total variation "
        f"of u per second, the share of u's power above {HF_CUTOFF_HZ:g} Hz, and sign changes of s per second. "
        "Square-wave runs report the worst segment. A metric that is infinite is shown as what it means: "
        "\"never settled\" (a segment ended outside the settling band), \"never reached\" (|s| never fell "
        "into its band).",
    ]


#: What each scenario figure shows (the introduction of "Results by scenario").
FIGURES_TEXT = (
    "Each figure shows, per controller, x against x_ref, the tracking error e = x - x_ref, u, p_L and the "
    "switching function s(t) of (32); for the literal parameter set also a zoom on e at the end of the run "
    "(its peak-to-peak value and median change per sample are written above it); and two phase portraits. "
    "\"e against de/dt\" draws e1 = x - x_ref against e2 = v - v_ref with the line c1 e1 + c2 e2 = 0, which "
    "is only the section of the sliding surface s = e3 + c2 e2 + c1 e1 = 0 at e3 = 0 (the axis is third "
    "order: the surface is a plane in (e1, e2, e3)). \"Sliding line\" draws e3 = a - a_ref against "
    "c1 e1 + c2 e2 (computed as s - e3 from the recorded s): this projection maps the surface s = 0 exactly "
    "onto the line e3 = -(c1 e1 + c2 e2), and a point's vertical distance from the line is its s, so "
    "reaching, sliding and chattering across the surface are read directly.")


def scenario_figures(val: "Validation", name: str) -> list[str]:
    """The parameter sets of `name` that have a figure, figures/<name>_<set>.png."""
    return [v for v in ("literal", "boundary_layer") if (name, v, "smc") in val.metrics]


def scenario_intro(name: str) -> list[str]:
    """A scenario's heading, source and interpretation."""
    scenario = load_scenario(name)
    lines = [f"### {scenario.title}", "", f"Source: {scenario.source}", ""]
    if scenario.interpretation:
        lines += [f"Interpretation: {scenario.interpretation}", ""]
    return lines


def end_stops_intro(val: "Validation") -> str:
    """What the end-stop table lists."""
    return (f"Runs in which the piston touched an end stop of the cylinder (x within {CONTACT_TOLERANCE:g} m "
            f"of 0 or of L = {val.stroke:g} m; the stops are inelastic, `harness/analysis/endstops.py`). Time on a "
            "stop is the number of samples there times the sample period.")


#: The heading of the robustness section.
ROBUSTNESS_TITLE = "Robustness: +-30% plant parameters, digging scenario"


def robustness_intro(val: "Validation") -> str:
    """How the sweeps draw their plants, and how many draws they took."""
    return ("Each run draws M, B_v, F_c, G, C_ip, K_v, C_d and beta independently and uniformly within +-30% "
            "of Table I and keeps the draw only if a1, a2, a3 and b of (29), by (30), stay within +-30% of "
            "nominal (Section III-C: \"the elements of the state equation (29) may fluctuate by 30% around "
            "their nominal values\"); the controller keeps the nominal design. "
            + (f"Keeping {len(next(iter(val.sweeps.values())).runs)} runs took "
               f"{next(iter(val.sweeps.values())).draws} draws." if val.sweeps else ""))


SWEEP_STOPS_INTRO = ("Swept plants that put the piston on an end stop (each parameter as its deviation from nominal, "
                     "in %; `run` is the row of the sweep's `_runs.csv`):")
#: The sweep figures, figures/sweep_digging_<set>.png.
SWEEP_FIGURES = ("literal", "boundary_layer")
CHECKS_INTRO = ("Reproduce this table: `python -m harness validate` (the checks run on the scenario runs above and "
                "on the independent oracle in `reference_data/`).")
CHECKS_HEADER = ["check", "result", "numbers"]


def checks_rows(val: "Validation") -> list[list[object]]:
    """A row per acceptance check: its name, pass or FAIL, its numbers."""
    return [[c.name, "pass" if c.passed else "**FAIL**", c.summary] for c in val.checks]


def checks_notes(val: "Validation") -> list[str]:
    """The informational comparisons and the digitized traces, as Markdown."""
    lines = ["Informational comparisons (not pass/fail):", ""]
    for check in val.checks:
        for note in check.notes:
            lines.append(f"- {check.name}: {note}")
    lines += ["", "Digitized figure traces (`reference_data/digitized/`, same band comparison):", ""]
    lines += [f"- {note}" for note in val.digitized]
    return lines


CLAIMS_INTRO = ("Each claim quoted from the paper, turned into a predicate on the metrics "
                "(`reference_data/claims.toml`), and evaluated per setting. A claim that does not hold is reported "
                "as not reproduced with its numbers; that is a result, not a test failure. A failing cell names "
                "the clauses of the predicate's top-level `and` that fail (\"fails at\"), then those that hold; "
                "each with the values of its comparisons (left vs right). Reproduce this table: "
                "`python -m harness validate` (the claims are evaluated on the runs and sweeps above, each "
                "reproduced by the command under its table).")
REPRODUCING_TEXT = ("`make validate` (or `python -m harness validate`) regenerates this page, "
                    "the CSV of every run in `runs/` and the figures in `figures/`. Each metrics and sweep table above "
                    "gives the `run` or `sweep` command that reproduces it alone, with the parameter set by name "
                    f"(`--params NAME`, from `{PARAMETER_SETS_FILE}`). Every CSV has a sidecar "
                    "`<name>.csv-metadata.json` (CSV on the Web) with the unit of each column; in the JSON files a "
                    "metric that never settled or never reached is null and listed under `never_reached`.")


def render_report(val: "Validation") -> str:
    """The whole report as Markdown."""
    lines = [*header_lines(val), "", "## Conclusion", "", *conclusion_lines(val), "",
             "## Parameters", "", *parameters_lines(), "", "## Results by scenario", "", FIGURES_TEXT, ""]
    for name in PAPER_SCENARIOS:
        lines += scenario_intro(name)
        lines += _metrics_table(val, name) + [""]
        for variant in scenario_figures(val, name):
            lines.append(f"![{name} {variant}](figures/{name}_{variant}.png)")
        lines.append("")
    lines += ["## End stops", "", end_stops_intro(val), ""]
    lines += _end_stop_text(val) + [""]
    lines += [f"## {ROBUSTNESS_TITLE}", "", robustness_intro(val), ""]
    lines += _sweep_table(val) + [""]
    lines += [SWEEP_STOPS_INTRO, ""]
    lines += sweep_stop_lines(val) + [""]
    lines += [SWEEP_WORST_INTRO, ""] + sweep_worst_lines(val) + [""]
    for variant in SWEEP_FIGURES:
        lines.append(f"![sweep {variant}](figures/sweep_digging_{variant}.png)")
    lines += ["", "## Acceptance checks", "", CHECKS_INTRO, ""]
    lines += table(CHECKS_HEADER, checks_rows(val))
    lines += ["", *checks_notes(val)]
    lines += ["", "## Claims of the paper", "", CLAIMS_INTRO, ""]
    lines += [f"- `{c.id}`: **{c.verdict}**" for c in val.claims] + [""]
    lines += _claims_table(val)
    if val.sensing:
        lines += ["", val.sensing.rstrip()]
    lines += ["", *study_lines()]
    if val.designs:
        lines += ["", val.designs.rstrip()]
    if val.incomplete:
        lines += ["", "## Incomplete runs", ""] + [f"- {item}" for item in val.incomplete]
    lines += ["", "## Reproducing", "", REPRODUCING_TEXT, ""]
    return "\n".join(lines)
