"""How claims are rendered: a failing predicate names the clause that failed; a claim that is not testable gives
its reason once per row."""
from __future__ import annotations

from harness.reproduction import claim_predicates as C
from harness.reproduction.claims import SETTINGS, describe_outcome, evaluate_all
from harness.reproduction.report import _claims_table
from harness.reproduction.evidence import Validation

ENV = {"smc": {"settling_time": 0.5, "overshoot": 2.0}, "fsmc": {"settling_time": 0.7, "overshoot": 9.0},
       "sweep": {"n_failed": 0.0}}


def test_clauses_are_the_operands_of_the_top_level_and() -> None:
    clauses = C.evaluate_clauses("sweep.n_failed == 0 and fsmc.overshoot < 5 and "
                                 "(fsmc.settling_time < 1 or smc.overshoot > 100)", ENV)
    assert [c.text for c in clauses] == ["sweep.n_failed == 0", "fsmc.overshoot < 5",
                                         "fsmc.settling_time < 1 or smc.overshoot > 100"]
    assert [c.holds for c in clauses] == [True, False, True]
    # the predicate holds exactly when every clause does
    assert C.evaluate_predicate("sweep.n_failed == 0 and fsmc.overshoot < 5", ENV)[0] is False


def test_a_failing_cell_names_the_failing_clause_first() -> None:
    clauses = C.evaluate_clauses("sweep.n_failed == 0 and fsmc.overshoot < 5", ENV)
    text = describe_outcome(False, clauses)
    assert text == "fails at `fsmc.overshoot < 5` (9 vs 5); holds at `sweep.n_failed == 0` (0 vs 0)"
    single = C.evaluate_clauses("fsmc.settling_time < smc.settling_time", ENV)
    assert describe_outcome(False, single) == "fails (0.7 vs 0.5)"
    assert describe_outcome(True, C.evaluate_clauses("smc.overshoot < 5 and smc.settling_time < 1", ENV)) == \
        "holds (2 vs 5; 0.5 vs 1)"


def test_not_testable_reason_appears_once_per_row() -> None:
    outcomes = evaluate_all(Validation())
    untestable = [c for c in C.load_claims() if not c.testable]
    assert untestable, "claims.toml has claims that are not testable"
    val = Validation()
    val.claims = outcomes
    rows = {line.split(" | ")[0].lstrip("| "): line for line in _claims_table(val)[2:]}
    for claim in untestable:
        outcome = next(o for o in outcomes if o.id == claim.id)
        assert outcome.verdict == "not evaluated"
        assert set(outcome.results.values()) == {"-"} and set(outcome.results) == {s for s, _, _ in SETTINGS}
        assert rows[claim.id].count(claim.not_testable_reason) == 1
