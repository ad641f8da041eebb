"""What one validation produced (runs, sweeps, end-stop contacts, checks, claims, the report's sections): the
record `validate` fills and the report and the claims read."""
from __future__ import annotations

from dataclasses import dataclass, field

import pandas as pd

from harness.analysis.endstops import EndStopContact
from harness.analysis.sweep import SweepResult
from harness.reproduction.oracle_checks import CheckResult


@dataclass
class Validation:
    """Everything a validation produced, for the report."""

    metrics: dict[tuple[str, str, str], dict[str, float]] = field(default_factory=dict)  # (scenario, variant, ctl)
    frames: dict[tuple[str, str, str], pd.DataFrame] = field(default_factory=dict)
    incomplete: list[str] = field(default_factory=list)
    sweeps: dict[tuple[str, str], SweepResult] = field(default_factory=dict)               # (variant, ctl)
    contacts: dict[tuple[str, str, str], EndStopContact] = field(default_factory=dict)     # as metrics
    stroke: float = float("nan")                                                           # L [m]
    checks: list[CheckResult] = field(default_factory=list)
    claims: list = field(default_factory=list)
    digitized: list[str] = field(default_factory=list)
    designs: str = ""                                                                      # report section
    sensing: str = ""                                                                      # report section
    timings: dict[str, float] = field(default_factory=dict)
