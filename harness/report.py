"""report.md: the reproduction report written by `python -m harness validate`."""
from __future__ import annotations

import datetime as dt
import math
from typing import TYPE_CHECKING

import numpy as np

from .metrics import HF_CUTOFF_HZ, METRIC_UNITS, REACHING_BAND, SETTLING_BAND
from .scenarios import PAPER_SCENARIOS, load_scenario

if TYPE_CHECKING:
    from .validate import Validation

VARIANT_TEXT = {
    "literal": "the paper's Section III-C constants as printed (pure sgn in (35), sigma_t = 100)",
    "boundary_layer": "the same constants with a boundary layer phi_bl = 50 m/s2 on u_sw and the fuzzy tanh width "
                      "sigma_phi = phi_bl * b_hat (the same width in s)",
}


def _fmt(value: float) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, float) and math.isinf(value):
        return "not reached"
    if value == 0:
        return "0"
    return f"{value:.3g}" if abs(value) >= 1e-3 else f"{value:.2e}"


def _metrics_table(val: "Validation", scenario: str) -> list[str]:
    variants = [v for v in ("literal", "boundary_layer") if (scenario, v, "smc") in val.metrics]
    head = "| metric | unit | " + " | ".join(f"SMC {v} | FSMC {v}" for v in variants) + " |"
    lines = [head, "|" + "---|" * (2 + 2 * len(variants))]
    for name, unit in METRIC_UNITS.items():
        cells = []
        for v in variants:
            for c in ("smc", "fsmc"):
                cells.append(_fmt(val.metrics.get((scenario, v, c), {}).get(name, float("nan"))))
        lines.append(f"| {name} | {unit} | " + " | ".join(cells) + " |")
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
        out.append(f"- Literal SMC at a {period} controller sample period: x goes from 0.144 m to "
                   f"{frame['x'].iloc[-1]:.4f} m in {frame['time'].iloc[-1]:.2f} s (target 0.070 m); "
                   + (f"settling time {_fmt(m['settling_time'])} s" if math.isfinite(m["settling_time"])
                      else "it never settles") + "; over the last 20% of the run u spans "
                   f"[{u_tail.min():.3f}, {u_tail.max():.3f}] V with {_fmt(m['s_sign_changes'])} sign changes of s "
                   f"per second and {_fmt(100 * m['u_hf_power_fraction'])}% of u's power above {HF_CUTOFF_HZ:g} Hz.")
    return out


def _sweep_table(val: "Validation") -> list[str]:
    lines = ["| parameter set | controller | runs | complete | settling_time median / worst [s] | "
             "steady_state_error worst [m] | rms_error worst [m] | u_total_variation median [V/s] |",
             "|---|---|---|---|---|---|---|---|"]
    for (variant, controller), res in val.sweeps.items():
        runs = res.runs
        complete = runs[runs["complete"]]
        lines.append(f"| {variant} | {controller.upper()} | {len(runs)} | {len(complete)} | "
                     f"{_fmt(float(complete['settling_time'].median()))} / "
                     f"{_fmt(float(complete['settling_time'].max()))} | "
                     f"{_fmt(float(complete['steady_state_error'].max()))} | "
                     f"{_fmt(float(complete['rms_error'].max()))} | "
                     f"{_fmt(float(complete['u_total_variation'].median()))} |")
    return lines


def _claims_table(val: "Validation") -> list[str]:
    if not val.claims:
        return ["No claims were evaluated."]
    settings = list(val.claims[0].results)
    lines = ["| claim | quote (location) | predicate | " + " | ".join(settings) + " | verdict |",
             "|" + "---|" * (4 + len(settings))]
    for c in val.claims:
        cells = [c.results[s] for s in settings]
        quote = c.quote.replace("|", "/")
        lines.append(f"| {c.id} | \"{quote}\" ({c.location}) | `{c.predicate}` | " + " | ".join(cells)
                     + f" | **{c.verdict}** |")
    return lines


def render_report(val: "Validation") -> str:
    """The whole report as Markdown."""
    now = dt.datetime.now(dt.timezone.utc).replace(microsecond=0).isoformat()
    failed = [c for c in val.checks if not c.passed]
    reproduced = [c for c in val.claims if c.verdict == "reproduced"]
    other = [c for c in val.claims if c.verdict == "reproduced with other parameters only"]
    nowhere = [c for c in val.claims if c.verdict == "not reproduced"]
    untested = [c for c in val.claims if c.verdict == "not evaluated"]
    lines = [
        "# Reproduction report: fuzzy sliding-mode control of an excavator arm axis",
        "",
        "Ha, Nguyen, Rye, Durrant-Whyte, \"Fuzzy Sliding-Mode Controllers with Applications\", IEEE Trans. Ind. "
        "Electron. 48(1), 2001, Section III: the controller FMU `dist/fsmc.fmu` closed around the plant FMU "
        f"`dist/hydraulic_axis.fmu` by the harness. Generated by `python -m harness validate` at {now} "
        f"in {val.timings.get('total', float('nan')):.1f} s.",
        "",
        "## Conclusion",
        "",
        f"- Numerics: {len(val.checks) - len(failed)} of {len(val.checks)} acceptance checks pass"
        + (" (failed: " + ", ".join(c.name for c in failed) + ")." if failed else "."),
        f"- Claims: of {len(val.claims)} claims, {len(reproduced)} reproduce with the literal design at the "
        f"paper's sample periods, {len(other)} only with other parameters (boundary layer, or a 10 us sample "
        f"period), {len(nowhere)} nowhere, and {len(untested)} are not testable from the runs; see the claims "
        "table for which and with what numbers."
        + (" Reproduced with other parameters only: " + ", ".join(f"`{c.id}`" for c in other) + "." if other else ""),
        *_limit_cycle_text(val),
        "- What to do with this: with the printed constants the law is a high-gain relay (b_hat ~ 2.1e5, so "
        "tanh(b_hat s / 100) switches within |s| ~ 5e-4 m/s2), and its sampled-data behaviour is set by the "
        "controller's sample period, not by the sliding surface. At the paper's 1 ms and 10 ms it chatters in a "
        "limit cycle instead of sliding; at 10 us it slides as designed. For a sampled implementation use a "
        "boundary layer (phi_bl of tens of m/s2 at 1 ms; the runs below use 50 m/s2) and widen sigma_phi "
        "accordingly, or sample far faster than 1 ms.",
        "",
        "## Parameters",
        "",
        "Plant: Table I in SI (`fmu_src/hydraulic_axis/model.toml`, cited value by value in "
        "`reference_data/paper.toml`), friction smoothing v_s = 1e-3 m/s, end stops at 0 and L. Controller: "
        "c1 = 100, c2 = 20 (eigenvalues {-10, -10}), a_i_hat and b_hat by (30), delta_i = 0.3 a_i_hat/b_hat, "
        "epsilon = 0.3, v = 0.11, u_Fm = 0.3, sigma_t = 100, u_max = 10 V. SMC is fuzzy_mode 0 ((13)+(35)); "
        "FSMC is fuzzy_mode 1 ((34)+(35)+(36)). Parameter sets:",
        "",
        *[f"- `{k}`: {t}." for k, t in VARIANT_TEXT.items()],
        "",
        f"Metric definitions (`harness/metrics.py`): settling within {SETTLING_BAND:.0%} of each step; reaching "
        f"when |s| first falls to {REACHING_BAND:.0%} of its value at the step; chattering as the total variation "
        f"of u per second, the share of u's power above {HF_CUTOFF_HZ:g} Hz, and sign changes of s per second. "
        "Square-wave runs report the worst segment.",
        "",
        "## Results by scenario",
        "",
    ]
    for name in PAPER_SCENARIOS:
        scenario = load_scenario(name)
        lines += [f"### {scenario.title}", "", f"Source: {scenario.source}", ""]
        if scenario.interpretation:
            lines += [f"Interpretation: {scenario.interpretation}", ""]
        lines += _metrics_table(val, name) + [""]
        for variant in ("literal", "boundary_layer"):
            if (name, variant, "smc") in val.metrics:
                lines.append(f"![{name} {variant}](figures/{name}_{variant}.png)")
        lines.append("")
    lines += ["## Robustness: +-30% plant parameters, digging scenario", "",
              "Each run draws M, B_v, F_c, G, C_ip, K_v, C_d and beta independently and uniformly within +-30% "
              "of Table I and keeps the draw only if a1, a2, a3 and b of (29), by (30), stay within +-30% of "
              "nominal (Section III-C: \"the elements of the state equation (29) may fluctuate by 30% around "
              "their nominal values\"); the controller keeps the nominal design. "
              + (f"Keeping {len(next(iter(val.sweeps.values())).runs)} runs took "
                 f"{next(iter(val.sweeps.values())).draws} draws." if val.sweeps else ""), ""]
    lines += _sweep_table(val) + [""]
    for variant in ("literal", "boundary_layer"):
        lines.append(f"![sweep {variant}](figures/sweep_digging_{variant}.png)")
    lines += ["", "## Acceptance checks", "", "| check | result | numbers |", "|---|---|---|"]
    for check in val.checks:
        lines.append(f"| {check.name} | {'pass' if check.passed else '**FAIL**'} | {check.summary} |")
    lines += ["", "Informational comparisons (not pass/fail):", ""]
    for check in val.checks:
        for note in check.notes:
            lines.append(f"- {check.name}: {note}")
    lines += ["", "Digitized figure traces (`reference_data/digitized/`, same band comparison):", ""]
    lines += [f"- {note}" for note in val.digitized]
    lines += ["", "## Claims of the paper", "",
              "Each claim quoted from the paper, turned into a predicate on the metrics "
              "(`reference_data/claims.toml`), and evaluated per setting. A claim that does not hold is reported "
              "as not reproduced with its numbers; that is a result, not a test failure.", ""]
    lines += [f"- `{c.id}`: **{c.verdict}**" for c in val.claims] + [""]
    lines += _claims_table(val)
    if val.incomplete:
        lines += ["", "## Incomplete runs", ""] + [f"- {item}" for item in val.incomplete]
    lines += ["", "## Reproducing", "", "`make validate` (or `python -m harness validate`) regenerates this page, "
              "the CSV of every run in `runs/` and the figures in `figures/`.", ""]
    return "\n".join(lines)
