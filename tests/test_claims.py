"""harness/reproduction/claim_predicates.py and reference_data/claims.toml: loading, validation, safe evaluation, sweep aggregates."""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import pytest


from harness.reproduction import claim_predicates as C
from tools import require_paper
from reference_data.generate_ideal_sliding import settling_time

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {p.stem: p for p in (ROOT / "harness" / "scenarios").glob("*.toml")}


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip()


@pytest.fixture(scope="module")
def claims() -> list[C.Claim]:
    return C.load_claims(known_scenarios=SCENARIOS)


# ------------------------------------------------------------------------------------------ the claims file
def test_claims_file_loads_and_covers_all_result_sections(claims: list[C.Claim]) -> None:
    sections = {c.section.split(".")[0] for c in claims}
    assert {"Abstract", "I", "III-C", "III-D", "IV"} <= sections
    assert len({c.id for c in claims}) == len(claims)
    assert sum(c.testable for c in claims) >= 12


def test_every_quote_is_verbatim_from_the_paper(claims: list[C.Claim]) -> None:
    """Against the user's copy of the paper ($FSMC_PAPER; .ci/run names one): skipped without it, failed under CI."""
    paper = _norm(require_paper().read_text(encoding="utf-8"))
    for c in claims:
        assert _norm(c.quote) in paper, c.id


def test_every_claim_has_rationale_and_figures_exist(claims: list[C.Claim]) -> None:
    for c in claims:
        assert len(c.rationale) > 20, c.id
        for f in c.figures:
            assert re.fullmatch(r"Fig\. [1-9]", f), (c.id, f)


def test_sweep_predicates_only_on_scenarios_with_a_sweep(claims: list[C.Claim]) -> None:
    for c in claims:
        if c.predicate and "sweep." in c.predicate:
            for sc in c.scenarios:
                with open(SCENARIOS[sc], "rb") as fh:
                    assert "sweep" in tomllib.load(fh), (c.id, sc)


def test_threshold_constants_match_their_derivation() -> None:
    # 0.875 s = 1.5 x the 2% settling time of e'' + 20 e' + 100 e = 0 (rationale of the 'fast tracking' claims)
    t_ideal = settling_time(100.0, 20.0)
    assert t_ideal == pytest.approx(0.58339, abs=1e-5)
    assert 1.5 * t_ideal == pytest.approx(0.875, abs=0.001)
    text = (ROOT / "reference_data" / "claims.toml").read_text()
    assert "T_ideal = 0.5834 s" in text


def test_metric_names_documented_match_the_code() -> None:
    with open(ROOT / "reference_data" / "claims.toml", "rb") as fh:
        doc = tomllib.load(fh)
    assert set(doc["metrics"]) - {"square_wave_note"} == set(C.METRICS)
    assert tuple(doc["sweep"]["aggregates"]) == C.SWEEP_AGGREGATES
    assert set(doc["sweep"]["extras"]) == set(C.SWEEP_EXTRAS)


# ------------------------------------------------------------------------------------------ predicate language
@pytest.mark.parametrize("bad", [
    "__import__('os').system('true')",
    "smc.__class__",
    "fsmc.settling_time.real < 1",
    "smc['settling_time'] < 1",
    "settling_time < 1",
    "'a' < 'b'",
    "(lambda: 1)() < 2",
    "abs(x=1) < 2",
    "2 ** 3 < 9",
    "True",
    "fsmc.settling_tme < 1",
    "sweep.settling_time < 1",
    "sweep.settling_time_p99 < 1",
    "smc.settling_time_max < 1",
    "open('f') < 1",
    "[1][0] < 2",
    "fsmc.iae if 1 else 2",
    "1 in (1, 2)",
    "fsmc.iae < 1; 2",
    "",
])
def test_disallowed_predicates_are_rejected(bad: str) -> None:
    with pytest.raises(C.PredicateError):
        C.parse_predicate(bad)


ENV = {
    "smc": {"settling_time": 0.9, "u_total_variation": 10.0, "iae": 0.02},
    "fsmc": {"settling_time": 0.6, "u_total_variation": 3.0, "iae": 0.018, "overshoot": float("nan"),
             "reaching_time": math.inf},
    "sweep": {"iae_max": 0.021, "n_failed": 0.0},
}


@pytest.mark.parametrize("text, holds", [
    ("fsmc.u_total_variation < 0.5 * smc.u_total_variation", True),
    ("fsmc.u_total_variation < 0.25 * smc.u_total_variation", False),
    ("0.5 < fsmc.settling_time < smc.settling_time", True),
    ("0.7 < fsmc.settling_time < smc.settling_time", False),
    ("fsmc.settling_time > 1 or smc.iae > 0.01", True),
    ("not fsmc.settling_time > 1", True),
    ("abs(fsmc.iae - smc.iae) <= 0.002 + 1e-12", True),
    ("max(fsmc.iae, smc.iae) == smc.iae and min(1, 2, -3) == -3", True),
    ("-fsmc.iae + 1 / 2 >= 0.482 - 1e-12", True),
    ("sweep.iae_max < 1.25 * fsmc.iae and sweep.n_failed == 0", True),
    ("fsmc.reaching_time < 1.0", False),  # inf (never reached) fails an upper bound
])
def test_evaluation(text: str, holds: bool) -> None:
    ok, terms = C.evaluate_predicate(text, ENV)
    assert ok is holds
    assert terms and all(isinstance(t, C.Term) for t in terms)


def test_terms_report_both_sides() -> None:
    ok, terms = C.evaluate_predicate("fsmc.u_total_variation < 0.5 * smc.u_total_variation and fsmc.iae > 1", ENV)
    assert not ok
    assert [(t.text, t.left, t.right, t.holds) for t in terms] == [
        ("fsmc.u_total_variation < 0.5 * smc.u_total_variation", 3.0, 5.0, True),
        ("fsmc.iae > 1", 0.018, 1.0, False),
    ]


@pytest.mark.parametrize("text, reason", [
    ("fsmc.rms_error < 1", "fsmc.rms_error is missing"),
    ("fsmc.overshoot < 5", "fsmc.overshoot is NaN"),
    ("sweep.iae_mean < 1", "sweep.iae_mean is missing"),
    ("fsmc.iae / (smc.iae - 0.02) < 1", "division by zero"),
])
def test_unavailable_metrics(text: str, reason: str) -> None:
    with pytest.raises(C.MetricUnavailable, match=re.escape(reason)):
        C.evaluate_predicate(text, ENV)


def test_evaluate_claims_statuses() -> None:
    mk = lambda **kw: C.Claim(id=kw.get("id", "x"), quote="q", section="s", figures=(), evidence="e",  # noqa: E731
                              scenarios=kw.get("scenarios", ("free_motion",)), rationale="r",
                              predicate=kw.get("predicate"), testable=kw.get("testable", True),
                              not_testable_reason=kw.get("why", ""))
    metrics = {"free_motion": ENV}
    res = C.evaluate_claims([
        mk(id="a", predicate="fsmc.iae < smc.iae"),
        mk(id="b", predicate="fsmc.iae > smc.iae"),
        mk(id="c", predicate="fsmc.overshoot < 5"),
        mk(id="d", predicate="fsmc.iae < 1", scenarios=("digging",)),
        mk(id="e", testable=False, why="no data", scenarios=()),
    ], metrics)
    assert [(r.claim_id, r.scenario, r.status, r.holds) for r in res] == [
        ("a", "free_motion", C.HOLDS, True), ("b", "free_motion", C.FAILS, False),
        ("c", "free_motion", C.NOT_EVALUATED, None), ("d", "digging", C.NOT_EVALUATED, None),
        ("e", "-", C.NOT_EVALUATED, None)]
    assert "NaN" in res[2].reason and "not run" in res[3].reason and "no data" in res[4].reason
    text = C.format_results(res)
    assert "holds" in text and "not evaluated" in text and "0.018 vs 0.02" in text


def test_real_claims_evaluate_on_complete_metrics(claims: list[C.Claim]) -> None:
    run = {m: 0.5 for m in C.METRICS}
    sweep = C.sweep_aggregates([run, run])
    metrics = {sc: {"smc": run, "fsmc": run, "sweep": sweep} for sc in SCENARIOS}
    for r in C.evaluate_claims(claims, metrics):
        claim = next(c for c in claims if c.id == r.claim_id)
        assert (r.status == C.NOT_EVALUATED) == (not claim.testable or claim.study is not None), r


# ------------------------------------------------------------------------------------------ bad files
GOOD = """schema_version = 1
[[claim]]
id = "c1"
quote = "Chattering in the control voltage is practically eliminated."
section = "III-C"
figures = ["Fig. 6"]
evidence = "simulation"
predicate = "fsmc.u_hf_power_fraction < 0.01"
scenarios = ["digging"]
rationale = "because"
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "claims.toml"
    p.write_text(text)
    return p


def test_good_minimal_file(tmp_path: Path) -> None:
    (c,) = C.load_claims(_write(tmp_path, GOOD), known_scenarios=SCENARIOS)
    assert c.id == "c1" and c.scenarios == ("digging",) and c.testable


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace('predicate = "fsmc.u_hf_power_fraction < 0.01"\n', ""), "claim 'c1': field 'predicate'"),
    (lambda s: s.replace("fsmc.u_hf_power_fraction", "fsmc.u_hf_power"), "claim 'c1': field 'predicate': unknown metric"),
    (lambda s: s.replace("< 0.01", "< __import__('os')"), "claim 'c1': field 'predicate'"),
    (lambda s: s.replace('"digging"', '"digging_99"'), "claim 'c1': field 'scenarios': unknown scenario"),
    (lambda s: s.replace('rationale = "because"', 'rationale = ""'), "claim 'c1': field 'rationale'"),
    (lambda s: s.replace('quote = "Chattering', 'colour = 1\nquote = "Chattering'), "claim 'c1': unknown field"),
    (lambda s: s.replace('id = "c1"', 'id = "1 bad"'), "field 'id'"),
    (lambda s: s.replace('id = "c1"\n', ''), "claim #1: field 'id'"),
    (lambda s: s + s.split("\n", 1)[1], "claim 'c1': field 'id' is not unique"),
    (lambda s: s.replace("schema_version = 1", "schema_version = 2"), "schema_version"),
    (lambda s: s.replace('scenarios = ["digging"]', 'scenarios = []'), "claim 'c1': field 'scenarios'"),
    (lambda s: s.replace('figures = ["Fig. 6"]', 'figures = "Fig. 6"'), "claim 'c1': field 'figures'"),
    (lambda s: s.replace("schema_version = 1", "schema_version = = 1"), "not valid TOML"),
    (lambda s: s.replace('predicate = "fsmc.u_hf_power_fraction < 0.01"', 'testable = false'),
     "claim 'c1': field 'not_testable_reason'"),
    (lambda s: s.replace('evidence = "simulation"', 'evidence = "simulation"\ntestable = false\n'
                                                    'not_testable_reason = "x"'),
     "claim 'c1': field 'predicate' must be absent"),
    (lambda s: s.replace('testable', 'x') + 'testable = "yes"\n', "claim 'c1': field 'testable'"),
])
def test_bad_files_name_claim_and_field(tmp_path: Path, edit, message: str) -> None:
    with pytest.raises(C.ClaimsFileError, match=re.escape(message)):
        C.load_claims(_write(tmp_path, edit(GOOD)), known_scenarios=SCENARIOS)


# ------------------------------------------------------------------------------------------ sweep aggregates
def test_sweep_aggregates_known_answers() -> None:
    runs = [{"iae": v, "settling_time": s} for v, s in zip([1.0, 2.0, 3.0, 4.0, 10.0], [0.5, 0.6, 0.7, 0.8, math.inf])]
    agg = C.sweep_aggregates(runs, n_failed=2)
    assert agg["n_runs"] == 5 and agg["n_failed"] == 2
    assert (agg["iae_min"], agg["iae_max"], agg["iae_mean"], agg["iae_median"]) == (1.0, 10.0, 4.0, 3.0)
    assert agg["iae_p95"] == pytest.approx(4.0 + 0.8 * 6.0)  # position 0.95*4 = 3.8 between 4 and 10
    assert agg["settling_time_max"] == math.inf and agg["settling_time_p95"] == math.inf
    assert agg["settling_time_median"] == 0.7
    assert "overshoot_max" not in agg
    nan = C.sweep_aggregates([{"iae": 1.0}, {"iae": math.nan}])
    assert math.isnan(nan["iae_max"])
    assert C.sweep_aggregates([]) == {"n_runs": 0.0, "n_failed": 0.0}


def test_further_tuning_is_evaluated_from_the_study() -> None:
    """IIID-further-tuning comes from the design-space study's table, with the numbers of both readings."""
    from harness.reproduction.claims import _from_study, ClaimOutcome

    claim = next(c for c in C.load_claims() if c.id == "IIID-further-tuning")
    assert claim.testable and claim.study == "reference_data/study/full/designs.csv" and claim.predicate is None
    outcome = _from_study(claim, ClaimOutcome(id=claim.id, quote=claim.quote, location="", predicate=""))
    cell = outcome.results["literal 10 ms"]
    assert "fsmc_sgn" in cell and "literal FSMC u_total_variation" in cell
    assert outcome.verdict in ("reproduced", "reproduced with other parameters only", "not reproduced")
    assert outcome.holds["literal 10 ms"] is (outcome.verdict == "reproduced")
