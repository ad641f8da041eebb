"""The claims of reference_data/claims.toml evaluated on a validation's runs, per setting.

Settings: the literal design at the paper's 1 ms simulation step and 10 ms experiment rate; then the other
parameterizations tried here: the boundary-layer set at 1 ms and 10 ms, and the literal design at 10 us. A claim
listed for a scenario is evaluated on that scenario's counterpart at each setting's sample period.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

from harness.reproduction.claim_predicates import HOLDS, NOT_EVALUATED, Clause, evaluate_claim, evaluate_clauses, load_claims, sweep_aggregates

if TYPE_CHECKING:
    from harness.reproduction.evidence import Validation

#: (column label, parameter set, scenario name for that setting from the claim's base scenario). The experiment
#: columns run the Section III-D loop with measured and estimated signals (harness/scenarios/experiment_*.toml);
#: only the claims of Section III-D and those whose evidence includes the experiment are evaluated there.
SETTINGS = (
    ("literal 1 ms", "literal", "{}"),
    ("literal 10 ms", "literal", "{}_10ms"),
    ("boundary layer 1 ms", "boundary_layer", "{}"),
    ("boundary layer 10 ms", "boundary_layer", "{}_10ms"),
    ("literal 10 us", "literal", "{}_fine"),
    ("experiment literal 10 ms", "literal", "experiment_{}"),
    ("experiment boundary layer 10 ms", "boundary_layer", "experiment_{}"),
)
EXPERIMENT = ("experiment literal 10 ms", "experiment boundary layer 10 ms")
#: The settings at the paper's own parameters: the simulation at 1 ms and 10 ms and the sensed experiment loop.
LITERAL = ("literal 1 ms", "literal 10 ms", "experiment literal 10 ms")
#: The verdicts of evaluate_all, from the best to no verdict.
VERDICTS = ("reproduced", "reproduced with other parameters only", "not reproduced", "not evaluated")


@dataclass
class ClaimOutcome:
    """One claim across the settings: a cell of text per setting and a verdict."""

    id: str
    quote: str
    location: str
    predicate: str
    results: dict[str, str] = field(default_factory=dict)
    holds: dict[str, bool | None] = field(default_factory=dict)
    verdict: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


def _base(scenario: str) -> str:
    for suffix in ("_10ms", "_fine"):
        if scenario.endswith(suffix):
            return scenario[: -len(suffix)]
    return scenario.removeprefix("experiment_")


def _number(value: float) -> str:
    return "inf" if math.isinf(value) else f"{value:.3g}"


def _clause_text(clause: Clause) -> str:
    """`clause` (left vs right, ...) with the values of every comparison in it."""
    values = ", ".join(f"{_number(t.left)} vs {_number(t.right)}" for t in clause.terms)
    return f"`{clause.text}` ({values})"


def describe_outcome(holds: bool, clauses: list[Clause]) -> str:
    """The text of one evaluated cell. A failing predicate names its failing top-level clauses first, then the
    ones that hold: 'fails at `a < 1` (2 vs 1); holds at `b < 1` (0 vs 1)'. A holding one lists every clause's
    values: 'holds (0.5 vs 1; 0 vs 1)'. A predicate of one clause gives 'fails (2 vs 1)' / 'holds (0 vs 1)'."""
    if len(clauses) == 1:  # the clause is the whole predicate, shown in its own column
        return f"{'holds' if holds else 'fails'} (" + ", ".join(
            f"{_number(t.left)} vs {_number(t.right)}" for t in clauses[0].terms) + ")"
    if holds:
        return "holds (" + "; ".join(", ".join(f"{_number(t.left)} vs {_number(t.right)}" for t in c.terms)
                                   for c in clauses) + ")"
    failing = [_clause_text(c) for c in clauses if not c.holds]
    holding = [_clause_text(c) for c in clauses if c.holds]
    return "fails at " + ", ".join(failing) + ("; holds at " + ", ".join(holding) if holding else "")


def _metrics_for(val: "Validation", variant: str, scenario: str) -> dict[str, dict[str, float]] | None:
    smc, fsmc = val.metrics.get((scenario, variant, "smc")), val.metrics.get((scenario, variant, "fsmc"))
    if smc is None or fsmc is None:
        return None
    env = {"smc": smc, "fsmc": fsmc}
    sweep = val.sweeps.get((variant, "fsmc")) if scenario == "digging" else None
    if sweep is not None:
        drawn = sweep.runs[sweep.runs["plant"] == "draw"] if "plant" in sweep.runs else sweep.runs  # the claims
        runs = drawn[drawn["complete"]]                                                               # read draws
        metric_rows = runs.drop(columns=["run", "plant", "complete", *sweep.nominal],
                                errors="ignore").to_dict("records")
        env["sweep"] = sweep_aggregates(metric_rows, n_failed=int((~drawn["complete"]).sum()))
    return env


def _from_study(claim, outcome: ClaimOutcome) -> ClaimOutcome:
    """A claim evaluated from the design-space study's table (harness/study/claim.py): its strict reading in the
    literal 10 ms column (the paper's sgn kept), the broad one (the boundary layer may change) beside it."""
    import pandas as pd

    from harness.paths import ROOT
    from harness.study import claim as study_claim

    outcome.predicate = f"from the study (`{claim.study}`): {claim.rationale.split(': ', 1)[-1]}"
    outcome.results = {label: "-" for label, _, _ in SETTINGS}
    outcome.holds = {label: None for label, _, _ in SETTINGS}
    path = ROOT / claim.study
    if not path.is_file():
        outcome.verdict = "not evaluated"
        outcome.results["literal 10 ms"] = f"n/a (no study table {claim.study}: run `python -m harness study`)"
        return outcome
    designs = pd.read_csv(path)
    strict, broad = study_claim.evaluate_claim(designs, "fsmc_sgn"), study_claim.evaluate_claim(designs, "fsmc")
    outcome.results["literal 10 ms"] = f"{strict.text()}<br>{broad.text()}"
    outcome.holds["literal 10 ms"] = strict.holds
    outcome.verdict = "reproduced" if strict.holds else (
        "reproduced with other parameters only" if broad.holds else "not reproduced")
    return outcome


def evaluate_all(val: "Validation") -> list[ClaimOutcome]:
    """Every claim at every setting, with the verdict:
    'reproduced' (holds at both literal settings wherever evaluated there), 'reproduced with other parameters
    only', 'not reproduced' (held nowhere), or 'not evaluated'."""
    outcomes = []
    for claim in load_claims():
        outcome = ClaimOutcome(id=claim.id, quote=claim.quote, location=f"{claim.section}; "
                               f"{', '.join(claim.figures) or 'no figure'}", predicate=claim.predicate or
                               f"not testable: {claim.not_testable_reason}")
        bases = sorted({_base(s) for s in claim.scenarios})
        if claim.study is not None:
            outcomes.append(_from_study(claim, outcome))
            continue
        if not claim.testable:  # the reason is given once, in the predicate column
            outcome.results = {label: "-" for label, _, _ in SETTINGS}
            outcome.holds = {label: None for label, _, _ in SETTINGS}
            outcome.verdict = "not evaluated"
            outcomes.append(outcome)
            continue
        for label, variant, template in SETTINGS:
            cells, flags = [], []
            if label in EXPERIMENT and not (claim.id.startswith("IIID-") or "experiment" in claim.evidence):
                outcome.results[label], outcome.holds[label] = "-", None
                continue
            for base in bases:
                scenario = template.format(base)
                env = _metrics_for(val, variant, scenario)
                if env is None:
                    continue
                result = evaluate_claim(claim, scenario, {scenario: env})
                if result.status == NOT_EVALUATED:
                    cells.append(f"{scenario}: n/a ({result.reason})")
                    continue
                clauses = evaluate_clauses(claim.predicate or "", env)
                cells.append(f"{scenario}: {describe_outcome(result.status == HOLDS, clauses)}")
                flags.append(result.holds)
            outcome.results[label] = "<br>".join(cells) if cells else "-"
            outcome.holds[label] = None if not flags else all(flags)
        literal = [outcome.holds[s] for s in LITERAL if outcome.holds[s] is not None]
        other = [outcome.holds[s] for s, _, _ in SETTINGS if s not in LITERAL and outcome.holds[s] is not None]
        if not claim.testable or not (literal or other):
            outcome.verdict = "not evaluated"
        elif literal and all(literal):
            outcome.verdict = "reproduced"
        elif any(other):
            outcome.verdict = "reproduced with other parameters only"
        else:
            outcome.verdict = "not reproduced"
        outcomes.append(outcome)
    return outcomes
