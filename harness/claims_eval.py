"""The claims of reference_data/claims.toml evaluated on a validation's runs, per setting.

Settings: the literal design at the paper's 1 ms simulation step and 10 ms experiment rate; then the other
parameterizations tried here: the boundary-layer set at 1 ms and 10 ms, and the literal design at 10 us. A claim
listed for a scenario is evaluated on that scenario's counterpart at each setting's sample period.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

from .claims import HOLDS, NOT_EVALUATED, evaluate_claim, load_claims, sweep_aggregates

if TYPE_CHECKING:
    from .validate import Validation

#: (column label, parameter set, scenario-name suffix for that sample period)
SETTINGS = (
    ("literal 1 ms", "literal", ""),
    ("literal 10 ms", "literal", "_10ms"),
    ("boundary layer 1 ms", "boundary_layer", ""),
    ("boundary layer 10 ms", "boundary_layer", "_10ms"),
    ("literal 10 us", "literal", "_fine"),
)
LITERAL = ("literal 1 ms", "literal 10 ms")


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
    return scenario


def _number(value: float) -> str:
    return "inf" if math.isinf(value) else f"{value:.3g}"


def _metrics_for(val: "Validation", variant: str, scenario: str) -> dict[str, dict[str, float]] | None:
    smc, fsmc = val.metrics.get((scenario, variant, "smc")), val.metrics.get((scenario, variant, "fsmc"))
    if smc is None or fsmc is None:
        return None
    env = {"smc": smc, "fsmc": fsmc}
    sweep = val.sweeps.get((variant, "fsmc")) if scenario == "digging" else None
    if sweep is not None:
        runs = sweep.runs[sweep.runs["complete"]]
        metric_rows = runs.drop(columns=["run", "complete", *sweep.nominal]).to_dict("records")
        env["sweep"] = sweep_aggregates(metric_rows, n_failed=int((~sweep.runs["complete"]).sum()))
    return env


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
        for label, variant, suffix in SETTINGS:
            cells, flags = [], []
            for base in bases:
                scenario = base + suffix
                env = _metrics_for(val, variant, scenario)
                if env is None:
                    continue
                result = evaluate_claim(claim, scenario, {scenario: env})
                if result.status == NOT_EVALUATED:
                    cells.append(f"{scenario}: n/a ({result.reason})")
                    continue
                terms = "; ".join(f"{_number(t.left)} vs {_number(t.right)}" for t in result.terms)
                cells.append(f"{scenario}: {'holds' if result.status == HOLDS else 'fails'} ({terms})")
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
