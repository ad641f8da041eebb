"""The simulation check of the sampling rule for any design (harness/study/period_check.py, committed in
reference_data/study/period_check/, docs/sampling-rule.md Part II Sec. 17): the committed table meets the stated
agreement thresholds, its summary and the docs quote it, a few of its rows re-run to the same result, the
trajectory classifier names textbook sequences right, and the design FMUs give the oracle's verdict."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.study import period_check as check

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "reference_data" / "study" / "period_check"
DOCS = (ROOT / "docs" / "sampling-rule.md").read_text(encoding="utf-8")

#: The thresholds the docs state (Part II, Sec. 17): agreement of the rule's verdict with the simulated one over
#: the rows, of converging-or-not over the rows, of the design command's exit code over the cases, and the example
#: designs' rows.
VERDICT, CONVERGING, EXIT_CODE, EXAMPLES = 0.85, 0.92, 0.95, 1.0
#: Rows re-run here: one example case and three random ones (m = 2, 1, 3) whose rows have every disagreement reason.
RERUN = ("two_input T=0.02", "random_33 T=0.1086", "random_04 T=0.06878", "random_30 T=0.1932")


@pytest.fixture(scope="module")
def table() -> pd.DataFrame:
    return check.load_table(OUT / "period_check.csv")


def test_committed_table_meets_the_thresholds(table: pd.DataFrame) -> None:
    rates = check.rates(table)
    assert rates["verdict"] >= VERDICT and rates["converging"] >= CONVERGING
    assert rates["exit_code"] >= EXIT_CODE and rates["examples"] == EXAMPLES
    assert set(table["source"]) == {"example", "random"}
    assert table.loc[table["source"] == "random", "case"].nunique() == 2 * check.RANDOM_DESIGNS
    assert set(table["rule"]) == set(check.sampling.VERDICTS)  # every verdict is tried, drifts included
    assert (table["agree"] == (table["rule"] == table["simulated"])).all()
    assert ((table["why"] == "") == table["agree"]).all()
    fmu = table[table["fmu_verdict"] != ""]
    assert len(fmu) == 10 and (fmu["fmu_verdict"] == fmu["simulated"]).all()


def test_summary_and_docs_quote_the_table(table: pd.DataFrame) -> None:
    """summary.md is what the committed CSV gives, to the character; the docs quote its rates and its confusion
    table (fails when the table is re-made and the docs are not)."""
    assert (OUT / "summary.md").read_text(encoding="utf-8") == check.report_text(table, check.SEED,
                                                                                 check.RANDOM_DESIGNS)
    rates = check.rates(table)
    for key in ("verdict", "converging", "exit_code", "verdict_at_zero", "converging_at_zero"):
        assert f"{rates[key]:.3f}" in DOCS, key
    assert f"{rates['rows']} rows" in DOCS and f"{rates['cases']} cases" in DOCS
    assert check._md_table(check.confusion(table)) in DOCS
    for reason, count in table.loc[table["why"] != "", "why"].value_counts().items():
        assert re.search(rf"\| {reason} \| {count} \|", DOCS), reason
    for threshold in (VERDICT, CONVERGING, EXIT_CODE):
        assert f">= {threshold}" in DOCS


@pytest.mark.parametrize("label", RERUN)
def test_rows_rerun_to_the_committed_result(table: pd.DataFrame, label: str,
                                            tmp_path_factory: pytest.TempPathFactory) -> None:
    """The seeded generator gives the committed designs, and re-running a case gives its committed rows."""
    if label.startswith("random"):
        folder = tmp_path_factory.getbasetemp() / "period_designs"
        folder.mkdir(exist_ok=True)
        cases = {c.label: c for c in check.random_cases(check.SEED, check.RANDOM_DESIGNS, folder)}
        assert sorted(cases) == sorted(table.loc[table["source"] == "random", "case"].unique())
    else:
        cases = {c.label: c for c in check.example_cases()}
    rows = pd.DataFrame(check.check_case(cases[label]))
    old = table[table["case"] == label].reset_index(drop=True)
    assert len(rows) == len(old) > 0
    for column in ("plant", "channel", "rule", "rule_at_zero", "simulated", "why", "samples", "diverged"):
        assert rows[column].tolist() == old[column].tolist(), column
    for column in ("k_eff", "bound", "margin", "lambda_re", "decay", "flip_share"):
        np.testing.assert_allclose(rows[column], old[column], rtol=1e-5, atol=1e-300, err_msg=column)


@pytest.mark.parametrize("sequence, diverged, verdict", [
    (0.6 ** np.arange(200), False, "converges"),
    ((-0.6) ** np.arange(200), False, "alternates"),
    (0.9 ** np.arange(200) * np.cos(2.2 * np.arange(200)), False, "alternates"),   # theta / pi = 0.70 > 1/2
    (0.9 ** np.arange(200) * np.cos(1.0 * np.arange(200)), False, "converges"),    # theta / pi = 0.32
    (np.ones(200), False, "drifts"),
    (1.0 - 0.5 * 0.99 ** np.arange(200), False, "drifts"),                          # settles away from 0
    ((-1.0) ** np.arange(200), False, "oscillates"),                                # period-2T cycle
    (np.cos(np.pi * np.arange(200) / 6), False, "oscillates"),                      # a 12-sample cycle
    (1.5 ** np.arange(40), True, "drifts"),                                         # diverged, monotone
    ((-1.2) ** np.arange(40), True, "oscillates"),                                  # diverged, alternating
    (0.97 ** np.arange(200), False, "converges"),                                   # slow: still decaying
])
def test_classify_trajectory(sequence: np.ndarray, diverged: bool, verdict: str) -> None:
    verdicts, _, _ = check.classify_trajectory(sequence[:, None], diverged)
    assert verdicts == [verdict]


def test_fmu_loop_gives_the_oracle_verdict(table: pd.DataFrame) -> None:
    """The controller and plant FMUs of two example designs, nominal plant, from the oracle run's x0."""
    cases = {c.label: c for c in check.example_cases()}
    for label in ("two_mass_drive T=0.01", "two_input T=0.002"):
        committed = table[(table["case"] == label) & (table["plant"] == "nominal")]["simulated"].tolist()
        assert check.fmu_verdicts(cases[label], ROOT / "dist") == committed
