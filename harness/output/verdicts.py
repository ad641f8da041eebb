"""The verdicts of `accept --scenario`: a text table (criterion x plant) and JUnit XML (one testcase per criterion
and plant set: the nominal plant, the vertices, the draws).

A verdict is one criterion on one plant: the value, the limit, met or failed. In the table the nominal plant and
every vertex get a row of their own (up to MAX_LISTED_VERTICES vertices; beyond, the worst vertex and the count),
the draws one row: the worst draw and how many failed.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

from harness.analysis.criteria import Criterion, met
from harness.analysis.robust_set import KINDS, Plant

#: Up to this many vertices are listed one by one in the table.
MAX_LISTED_VERTICES = 16


@dataclass(frozen=True)
class Verdict:
    """One criterion on one plant."""

    criterion: Criterion
    plant: Plant
    value: float

    @property
    def met(self) -> bool:
        """value <= limit (and finite)."""
        return met(self.value, self.criterion.limit)


def _sets(verdicts: list[Verdict]) -> list[tuple[Criterion, str, list[Verdict]]]:
    """(criterion, plant kind, its verdicts) in criterion order, then nominal, vertex, draw."""
    order: dict[str, Criterion] = {}
    for v in verdicts:
        order.setdefault(v.criterion.name, v.criterion)
    out = []
    for name, criterion in order.items():
        for kind in KINDS:
            group = [v for v in verdicts if v.criterion.name == name and v.plant.kind == kind]
            if group:
                out.append((criterion, kind, group))
    return out


def _worst(group: list[Verdict]) -> Verdict:
    """The verdict of the set furthest beyond (or nearest to) its limit."""
    return max(group, key=lambda v: (not v.met, v.value if v.value == v.value else float("inf")))


def _fmt(value: float) -> str:
    return f"{value:.6g}"


def verdict_table(verdicts: list[Verdict], nominal: dict[str, float] | None = None) -> str:
    """The verdicts as a text table: criterion, plant, value, limit, unit, met/FAILED."""
    rows: list[tuple[str, str, str, str, str, str]] = []
    for criterion, kind, group in _sets(verdicts):
        if kind == "vertex" and len(group) <= MAX_LISTED_VERTICES or kind == "nominal":
            shown = [(v, v.plant.describe(nominal)) for v in group]
        else:
            worst = _worst(group)
            failed = sum(not v.met for v in group)
            shown = [(worst, f"worst of {len(group)} {kind}s ({failed} failed): {worst.plant.describe(nominal)}")]
        for v, plant in shown:
            rows.append((criterion.name, plant, _fmt(v.value), _fmt(criterion.limit), criterion.unit,
                         "met" if v.met else "FAILED"))
    head = ("criterion", "plant", "value", "limit", "unit", "verdict")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    return "\n".join(lines)


def junit_xml(verdicts: list[Verdict], properties: dict[str, str], nominal: dict[str, float] | None = None,
              seconds: float = 0.0) -> str:
    """JUnit XML: one testsuite, one testcase '<criterion> on <plant set>' per criterion and plant set, a <failure>
    naming every failing plant (up to 20) with its parameters and values, the worst first."""
    sets = _sets(verdicts)
    failures = sum(any(not v.met for v in group) for _, _, group in sets)
    suite = ET.Element("testsuite", name="fsmc-harness accept --scenario", tests=str(len(sets)),
                       failures=str(failures), errors="0", skipped="0", time=f"{seconds:.3f}")
    props = ET.SubElement(suite, "properties")
    for name, value in properties.items():
        ET.SubElement(props, "property", name=name, value=str(value))
    for criterion, kind, group in sets:
        label = {"nominal": "the nominal plant", "vertex": "the vertices", "draw": "the draws"}[kind]
        case = ET.SubElement(suite, "testcase", classname="fsmc_harness.accept_scenario",
                             name=f"{criterion.name} on {label}", time=f"{seconds / max(1, len(sets)):.3f}")
        bad = sorted((v for v in group if not v.met), key=lambda v: -v.value if v.value == v.value else 0.0)
        worst = _worst(group)
        if bad:
            message = (f"{criterion.name} {_fmt(bad[0].value)} {criterion.unit} > limit {_fmt(criterion.limit)} "
                       f"at {bad[0].plant.describe(nominal)}; {len(bad)} of {len(group)} plants failed")
            failure = ET.SubElement(case, "failure", message=message, type="AcceptanceCriterionFailed")
            failure.text = "\n".join(f"{v.plant.describe(nominal)}: {_fmt(v.value)} {criterion.unit}"
                                     for v in bad[:20])
        else:
            ET.SubElement(case, "system-out").text = (
                f"worst {_fmt(worst.value)} {criterion.unit} <= {_fmt(criterion.limit)} at "
                f"{worst.plant.describe(nominal)} ({len(group)} plants)")
    root = ET.Element("testsuites", tests=str(len(sets)), failures=str(failures))
    root.append(suite)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
