"""Regression test: every claim's verdict as `fsmc-harness validate` reports it, pinned in
tests/reference/claim_verdicts.toml together with the numbers behind each cell of the report's claims table.

What it pins, per claim of reference_data/claims.toml (in that file's order):

* the verdict (reproduced / reproduced with other parameters only / not reproduced / not evaluated);
* per setting (a column of the claims table, harness.reproduction.claims.SETTINGS) whether the claim holds there; a setting
  where it is not evaluated is absent;
* per scenario evaluated at a setting, the cell's status (holds / fails / n/a) and its key number: the left-hand
  side of the predicate's first comparison that fails (of its first comparison where every one holds), named by
  the comparison's text and equal to the table's `value` within its relative tolerance `rtol` (inf only to inf);
  the reason of an n/a cell; the cell's text for the claim evaluated from the design-space study's table.

It is evaluated on the runs validate makes (tests/claim_runs.py, the session fixture claims_validation: every
scenario run and the FSMC sweeps), so it fails when a change of the FMUs, the master, the metrics, the claims file
or their evaluation moves a verdict or a number, e.g. every claim turning 'not evaluated'. It does not judge the
results: a claim that is not reproduced is pinned as not reproduced.

After a deliberate change of the results: run `fsmc-harness validate`, check the new report's claims table, rewrite
the table with `.venv/bin/python tests/test_claim_verdicts.py --write`, and commit it with the change (its diff
shows what moved).
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tomllib
from pathlib import Path

from harness.reproduction.claim_predicates import Clause, Term, evaluate_clauses, load_claims
from harness.reproduction.claims import SETTINGS, ClaimOutcome, _metrics_for, evaluate_all
from harness.reproduction.validate import Validation

TABLE = Path(__file__).resolve().parent / "reference" / "claim_verdicts.toml"
#: Relative tolerance written into a rewritten table: far above the differences between two runs of the same build
#: (none) and between the Python and native metrics (1e-12 for u_hf_power_fraction), far below any result's change.
RTOL = 1e-6
VERDICTS = ("reproduced", "reproduced with other parameters only", "not reproduced", "not evaluated")
#: One scenario's part of a cell: "<scenario>: holds (...)", "<scenario>: fails at ...", "<scenario>: n/a (<reason>)".
PART = re.compile(r"^(?P<scenario>[A-Za-z0-9_]+): (?P<status>holds|fails|n/a)\b ?(?P<rest>.*)$")


def key_term(clauses: list[Clause]) -> Term:
    """The first comparison of the predicate that fails, or its first comparison if all hold."""
    terms = [t for c in clauses for t in c.terms]
    return next((t for t in terms if not t.holds), terms[0])


def shown(value: float) -> str:
    """A number as the claims table shows it (3 significant digits, inf as inf)."""
    return "inf" if math.isinf(value) else f"{value:.3g}"


def claim_rows(val: Validation, outcomes: list[ClaimOutcome]) -> list[dict]:
    """The pinned fields (module docstring) of every claim: from the outcomes of evaluate_all(val), and for each
    cell the key comparison evaluated on the metrics the cell was evaluated on (its number must be the one the cell
    shows)."""
    claims = {c.id: c for c in load_claims()}
    variants = {label: variant for label, variant, _ in SETTINGS}
    rows = []
    for outcome in outcomes:
        claim = claims[outcome.id]
        row = {"id": outcome.id, "verdict": outcome.verdict,
               "holds": {label: flag for label, flag in outcome.holds.items() if flag is not None}, "cell": []}
        for label, _, _ in SETTINGS:
            text = outcome.results[label]
            if text == "-":
                continue
            if claim.study is not None:
                status = {True: "holds", False: "fails", None: "n/a"}[outcome.holds[label]]
                row["cell"].append({"setting": label, "scenario": "study", "status": status, "text": text})
                continue
            for part in text.split("<br>"):
                match = PART.match(part)
                assert match, f"{outcome.id}, {label}: a cell part that is not '<scenario>: <status> ...': {part!r}"
                cell = {"setting": label, "scenario": match["scenario"], "status": match["status"]}
                if match["status"] == "n/a":
                    cell["reason"] = match["rest"].removeprefix("(").removesuffix(")")
                else:
                    env = _metrics_for(val, variants[label], match["scenario"])
                    term = key_term(evaluate_clauses(claim.predicate, env))
                    assert shown(term.left) in part, f"{outcome.id}, {label}: {term.text} = {term.left} not in {part!r}"
                    cell["term"], cell["value"] = term.text, term.left
                row["cell"].append(cell)
        rows.append(row)
    return rows


def _same_number(got: float, want: float, rtol: float) -> bool:
    if math.isnan(got) or math.isnan(want):
        return math.isnan(got) and math.isnan(want)
    if math.isinf(got) or math.isinf(want):
        return got == want
    return abs(got - want) <= rtol * abs(want)


def differences(got: list[dict], want: list[dict], rtol: float) -> list[str]:
    """One line per pinned field of `want` that `got` does not reproduce (an empty list if all agree)."""
    if [r["id"] for r in got] != [r["id"] for r in want]:
        return [f"claims {[r['id'] for r in got]} != the table's {[r['id'] for r in want]}"]
    lines = []
    for g, w in zip(got, want):
        claim = g["id"]
        if g["verdict"] != w["verdict"]:
            lines.append(f"{claim}: verdict {g['verdict']!r}, table {w['verdict']!r}")
        if g["holds"] != w.get("holds", {}):
            lines.append(f"{claim}: holds {g['holds']}, table {w.get('holds', {})}")
        cells = {(c["setting"], c["scenario"]): c for c in g["cell"]}
        pinned = {(c["setting"], c["scenario"]): c for c in w.get("cell", [])}
        if set(cells) != set(pinned):
            lines.append(f"{claim}: cells {sorted(cells)}, table {sorted(pinned)}")
        for key in sorted(set(cells) & set(pinned)):
            c, p = cells[key], pinned[key]
            for field in ("status", "term", "reason", "text"):
                if c.get(field) != p.get(field):
                    lines.append(f"{claim}, {key[0]}, {key[1]}: {field} {c.get(field)!r}, table {p.get(field)!r}")
            if "value" in p and ("value" not in c or not _same_number(c["value"], p["value"], rtol)):
                lines.append(f"{claim}, {key[0]}, {key[1]}: {p.get('term')} = {c.get('value')!r}, table "
                             f"{p['value']!r} (rtol {rtol:g})")
    return lines


def test_claim_verdicts_are_pinned(claims_validation: Validation) -> None:
    """Every claim has a verdict and a cell per setting, and the verdicts, per-setting outcomes and key numbers are
    those of tests/reference/claim_verdicts.toml (the module docstring says how to update it)."""
    outcomes = evaluate_all(claims_validation)
    assert [o.id for o in outcomes] == [c.id for c in load_claims()]
    for outcome in outcomes:
        assert outcome.verdict in VERDICTS and set(outcome.results) == {label for label, _, _ in SETTINGS}
    table = tomllib.loads(TABLE.read_text(encoding="utf-8"))
    assert table["schema_version"] == 1 and 0 < table["rtol"] <= RTOL
    problems = differences(claim_rows(claims_validation, outcomes), table["claim"], table["rtol"])
    assert not problems, (f"{len(problems)} pinned claim results changed:\n  " + "\n  ".join(problems) +
                          "\nif the change is deliberate: .venv/bin/python tests/test_claim_verdicts.py --write")


def _toml(value: object) -> str:
    """A TOML value: a bool, a number (inf, nan, or the shortest repr), or a string (JSON escapes are TOML's)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    return json.dumps(value, ensure_ascii=False)


def write_table(rows: list[dict], path: Path = TABLE, rtol: float = RTOL) -> None:
    """Write the pinned fields of `rows` (claim_rows) as the table this test reads."""
    lines = ["# Regression table of tests/test_claim_verdicts.py: each claim's verdict as `fsmc-harness validate`",
             "# reports it, whether it holds per setting, and per evaluated cell its status and key number (the",
             "# left-hand side of the first comparison that fails, or of the first one if all hold). Rewritten by",
             "# `.venv/bin/python tests/test_claim_verdicts.py --write` after a deliberate change; not by hand.",
             "schema_version = 1", f"rtol = {_toml(rtol)}  # relative tolerance of every value (inf only to inf)", ""]
    for row in rows:
        lines += ["[[claim]]", f"id = {_toml(row['id'])}", f"verdict = {_toml(row['verdict'])}", ""]
        if row["holds"]:
            lines += ["[claim.holds]"] + [f"{_toml(k)} = {_toml(v)}" for k, v in row["holds"].items()] + [""]
        for cell in row["cell"]:
            lines += ["[[claim.cell]]"] + [f"{k} = {_toml(v)}" for k, v in cell.items()] + [""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    """`--write`: compute the claims' inputs as validate does and rewrite the table from them."""
    parser = argparse.ArgumentParser(description="Rewrite tests/reference/claim_verdicts.toml from a fresh "
                                     "evaluation of the claims (after a deliberate change of the results).")
    parser.add_argument("--write", action="store_true", help="rewrite the table")
    args = parser.parse_args(argv)
    if not args.write:
        parser.error("nothing to do without --write (the test itself runs under pytest)")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from claim_runs import claims_validation_inputs

    val = claims_validation_inputs()
    write_table(claim_rows(val, evaluate_all(val)))
    print(f"wrote {TABLE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
