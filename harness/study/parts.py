"""The parts of `python -m harness study` (options: harness/cli/study.py): the design-space study, the rule check
and the sweep diagnosis.

  study [--runs N] [--seed S] [--out DIR] [--draws P] [--jobs J]     the study (default part `explore`)
  study --part rule-check [--out DIR]                                 the rule's simulation check
  study --part diagnosis [--out DIR]                                  the +-30 % sweep diagnosis and the stable design
  study --part period-check [--seed S] [--out DIR]                    the sampling rule of any design, by simulation

Every file is written atomically; a failed run never overwrites an earlier result.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

from harness.errors import InputError
from harness.output.results import atomic_write
from harness.study import claim, diagnosis, figures, period_check, ranking, rule, rulecheck, run, space, summary


def _csv(path: Path, table: pd.DataFrame) -> None:
    atomic_write(path, lambda f: table.to_csv(f, index=False, float_format="%.6g"))


def _choices(text: str, allowed: list[str] | tuple[str, ...], option: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if not items or bad:
        raise InputError(f"{option} {text!r}: choose from {', '.join(allowed)}")
    return items


def references_for(variants: list[str] | tuple[str, ...]) -> list[str]:
    """The space.REFERENCES settings the study runs with these variants (those of a chosen variant)."""
    return [ref for ref, (variant, _) in space.REFERENCES.items() if variant in variants]


def points_for(runs: int, variants: list[str] | tuple[str, ...], cells: int, plants: int) -> int:
    """The fewest design points per variant with which the study makes at least `runs` runs, the references of
    these variants included (one point per variant at the least)."""
    per_point = cells * plants
    refs = len(references_for(variants)) * per_point
    return max(1, -(-(runs - refs) // (len(variants) * per_point)))


def explore(args: argparse.Namespace) -> int:
    """The study: plan, run, reduce, write runs.csv, designs.csv, fronts.csv, dominance.csv, the figures and
    summary.md into args.out."""
    variants = _choices(args.variants, list(space.VARIANTS), "--variants")
    scenarios = _choices(args.scenarios, ("free_motion", "digging"), "--scenarios")
    periods = _choices(args.periods, tuple(run.PERIODS), "--periods")
    if args.draws < 0:
        raise InputError(f"--draws {args.draws}: must be >= 0")
    vertices = bool(getattr(args, "vertices", False))
    plants = len(run.study_plants(args.draws, vertices))
    points = points_for(args.runs, variants, len(scenarios) * len(periods), plants)
    study = run.plan(points, args.seed, variants, periods, scenarios, args.draws, vertices=vertices)
    print(f"study: {len(study.specs)} runs ({points} design points per variant x {len(variants)} variants + "
          f"{len(references_for(variants))} references, x {len(scenarios) * len(periods)} cells x {plants} plants), "
          f"seed {args.seed}")
    started = time.perf_counter()
    runs = run.execute(study, jobs=args.jobs, engine=args.engine)
    elapsed = time.perf_counter() - started
    _csv(args.out / "runs.csv", runs)
    command = (f"python -m harness study --runs {args.runs} --seed {args.seed} --draws {args.draws} "
               f"--variants {','.join(variants)} --scenarios {','.join(scenarios)} --periods {','.join(periods)}"
               + (" --vertices" if vertices else ""))
    header = (f"# Study: {len(runs)} runs, seed {args.seed}, {elapsed:.0f} s ({len(runs) / elapsed:.2f} runs/s, "
              f"{args.jobs or 'all'} workers)\n\nCommand: `{command}`\n\nDesign points per variant: {points}\n")
    print(report(runs, args.out, header))
    return 0


def report(runs: pd.DataFrame, out: Path, header: str) -> str:
    """From the study's runs table: write designs.csv, fronts.csv, dominance.csv, rule_agreement.csv, ranking.csv
    (harness.study.ranking, both readings of robust), the Pareto figures and summary.md (header + the answer + the claim's verdicts) into `out`; return the summary text."""
    designs = run.designs_table(runs)
    fronts = summary.fronts_table(designs)
    dominance = summary.dominance_table(designs)
    agreement = summary.rule_agreement(runs)
    front_check = summary.front_rule_check(fronts)
    variants = set(runs["variant"])
    verdicts = [claim.evaluate_claim(designs, v) for v in ("fsmc_sgn", "fsmc") if v in variants]
    _csv(out / "designs.csv", designs)
    _csv(out / "fronts.csv", fronts)
    _csv(out / "dominance.csv", dominance)
    _csv(out / "rule_agreement.csv", agreement)
    ranks = pd.concat([ranking.ranking_table(designs, reading) for reading in ranking.READINGS], ignore_index=True)
    _csv(out / "ranking.csv", ranks)
    for x, y in summary.PAIRS:
        figures.pareto_figure(designs, x, y, out / f"pareto_{x}_{y}.png")
    text = (header + f"\nFailed runs: {int(runs['failed'].sum())} of {len(runs)}\n\n"
            + summary.answer_text(dominance, agreement, front_check, designs) + "\n" + ranking.ranking_text(ranks)
            + "\n## Claim IIID-further-tuning\n\n"
            + "".join(f"- {v.text()}\n" for v in verdicts))
    atomic_write(out / "summary.md", lambda f: f.write(text))
    return text


def rule_check(args: argparse.Namespace) -> int:
    """Sweep k_eff through the rule's bounds (rulecheck.run_check) and write rule_check.csv, rule_thresholds.csv and
    rule_check.png."""
    check = rulecheck.run_check(args.points, jobs=args.jobs)
    table = rulecheck.thresholds(check)
    _csv(args.out / "rule_check.csv", check)
    _csv(args.out / "rule_thresholds.csv", table)
    figures.rule_check_figure(check, args.out / "rule_check.png")
    print(table.to_string(index=False))
    return 0


#: The settings the diagnosis compares on the swept draws: the report's boundary layer; the 1 ms design (b_hat raised
#: to b_hat (1 + E_max) = 1.3 b_hat, slope 0.55-0.88 of the 1 ms bound for that b_hat, 8.1e-3); and the stable design
#: for both rates (the same b_hat, slope 0.39-0.56 of that bound).
DIAGNOSIS_SETTINGS = {
    "smc_bl50": ("smc", {"phi_bl": 50.0}),
    "fsmc_bl50": ("fsmc", {"phi_bl": 50.0, "sigma_phi": 50.0 * rule.B_HAT}),
    "smc_1ms": ("smc", {"phi_bl": 35.0, "b_hat": 1.3 * rule.B_HAT}),
    "fsmc_1ms": ("fsmc", {"phi_bl": 50.0, "sigma_phi": 75.0 * 1.3 * rule.B_HAT, "b_hat": 1.3 * rule.B_HAT}),
    "smc_stable": ("smc", {"phi_bl": 50.0, "b_hat": 1.3 * rule.B_HAT}),
    "fsmc_stable": ("fsmc", {"phi_bl": 100.0, "sigma_phi": 100.0 * 1.3 * rule.B_HAT, "b_hat": 1.3 * rule.B_HAT}),
}


def diagnose(args: argparse.Namespace) -> int:
    """Run digging's swept draws with each DIAGNOSIS_SETTINGS entry at 1 ms and 10 ms; write diagnosis_runs.csv,
    diagnosis_bins.csv, diagnosis_stumps.csv and print the outcome counts."""
    from harness.inputs.scenarios import load_scenario

    tables = []
    draws = diagnosis.draw_table(load_scenario("digging"))
    columns = [c for c in draws.columns if c.startswith("f_")] + ["E", "E_v", "a2", "a3"]
    for scenario_name in ("digging", "digging_10ms"):
        scenario = load_scenario(scenario_name)
        for name, (controller, params) in DIAGNOSIS_SETTINGS.items():
            table = diagnosis.run_draws(scenario, controller, params, draws, jobs=args.jobs)
            gains = {k: v for k, v in params.items() if k in ("phi_bl", "u_Fm", "sigma_phi", "gamma_m", "b_hat")}
            k_eff = rule.effective_slope(rule.Gains(fuzzy_mode=0 if controller == "smc" else 1, **gains))
            table["k_eff"] = k_eff
            table["rule_stable"] = diagnosis.predicted_stable(draws, k_eff, scenario.controller_period,
                                                              params.get("b_hat", rule.B_HAT))
            table.insert(0, "setting", name)
            table.insert(0, "scenario", scenario_name)
            tables.append(table)
            failed = table["outcome"].isin(diagnosis.FAILED)
            print(f"{scenario_name} {name}: {table['outcome'].value_counts().to_dict()}; worst tail error "
                  f"{table['tail_max_error'].max():.4f} m; rule predicts {int((~table['rule_stable']).sum())} "
                  f"unstable, {int((~table['rule_stable'] & failed).sum())} of them failed")
    runs = pd.concat(tables, ignore_index=True)
    bins, stumps = diagnosis.summarise(runs, columns)
    _csv(args.out / "diagnosis_runs.csv", runs)
    _csv(args.out / "diagnosis_bins.csv", bins)
    _csv(args.out / "diagnosis_stumps.csv", stumps)
    return 0


def period_rule_check(args: argparse.Namespace) -> int:
    """The sampling rule of any design against simulation (harness.study.period_check): period_check.csv,
    period_check_cases.csv and summary.md into args.out; prints the agreement rates."""
    from harness import paths

    start = time.perf_counter()
    table = period_check.run_check(args.seed, period_check.RANDOM_DESIGNS, dist=paths.dist_dir())
    period_check.write_outputs(table, args.out, args.seed, period_check.RANDOM_DESIGNS)
    r = period_check.rates(table)
    print(f"period check: {r['rows']} rows in {time.perf_counter() - start:.0f} s; verdict agreement "
          f"{r['verdict']:.3f}, converging-or-not {r['converging']:.3f}, worst per (case, channel) "
          f"{r['worst_verdict']:.3f} -> {args.out}")
    return 0
