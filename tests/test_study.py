"""The study package: design space, fronts, diagnosis helpers, the claim's predicate, and a reduced study run
through the command line."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.analysis import sweep
from harness.cli.main import main
from harness.inputs.scenarios import load_scenario
from harness.study import claim, diagnosis, pareto, rule, run, space
from harness.study.parts import points_for


def test_pareto_mask_keeps_exactly_the_non_dominated_points() -> None:
    a = np.array([1.0, 2.0, 3.0, 2.0, 0.5, np.inf, 1.0])
    b = np.array([5.0, 2.0, 1.0, 3.0, 9.0, 0.1, 5.0])
    # (1,5) and its duplicate: the first one is kept; (2,3) is dominated by (2,2); inf is never on the front
    assert list(pareto.pareto_mask(a, b)) == [True, True, True, False, True, False, False]


def test_beats_reports_points_smc_does_not_dominate() -> None:
    base = pd.DataFrame({"x": [1.0, 2.0, 4.0], "y": [4.0, 2.0, 1.0]})
    cand = pd.DataFrame({"x": [2.0, 3.0, 0.5], "y": [1.5, 3.0, 10.0]})
    win = pareto.beats(cand, base, "x", "y")
    assert sorted(win["x"]) == [0.5, 2.0]
    row = win[win["x"] == 2.0].iloc[0]
    assert row["y_baseline_at_x"] == 2.0 and row["y_ratio"] == pytest.approx(0.75)
    assert math.isnan(win[win["x"] == 0.5]["y_ratio"].iloc[0])


def test_sample_is_seeded_and_inside_the_ranges() -> None:
    variant = space.VARIANTS["fsmc"]
    first, again, other = space.sample(variant, 16, 7), space.sample(variant, 16, 7), space.sample(variant, 16, 8)
    assert first == again and first != other
    for point in first:
        for name, value in point.items():
            lo, hi = space.RANGES[name]
            assert lo <= value <= hi
    # a Latin hypercube: each of 16 equal log-bins of every factor holds exactly one point
    for name in variant.factors:
        lo, hi = space.RANGES[name]
        bins = np.floor(16 * np.log(np.array([p[name] for p in first]) / lo) / np.log(hi / lo)).astype(int)
        assert sorted(bins) == list(range(16))


def test_controller_params_map_the_factors() -> None:
    p = space.controller_params(space.VARIANTS["fsmc"], {"phi_bl": 20.0, "u_Fm": 0.2, "w_phi": 40.0})
    assert p == {"fuzzy_mode": 1, "phi_bl": 20.0, "u_Fm": 0.2, "sigma_phi": 40.0 * rule.B_HAT}
    assert space.slope(p) == pytest.approx(rule.switching_gain_at_rest() / 20.0 + 0.2 / 40.0)
    q = space.controller_params(space.VARIANTS["fsmc_sgn"], {"u_Fm": 0.2, "w_phi": 40.0})
    assert q["phi_bl"] == 0.0 and math.isinf(space.slope(q))
    g = space.controller_params(space.VARIANTS["fsmc25"], {"phi_bl": 20.0, "k_gamma": 1e-3})
    assert g["fuzzy_mode"] == 3 and g["gamma_m"] * rule.B_HAT == pytest.approx(1e-3)


def _row(**kw: object) -> pd.Series:
    base = {"complete": True, "x_min": 0.07, "x_max": 0.17, "tail_flip_share": 0.0, "tail_max_error": 0.0,
            "settling_time": 1.0}
    return pd.Series({**base, **kw})


@pytest.mark.parametrize("kw, outcome", [
    ({}, "stable"), ({"complete": False}, "incomplete"), ({"x_min": 0.0}, "end_stop"),
    ({"x_max": 0.4415}, "end_stop"), ({"tail_flip_share": 0.9}, "oscillating"), ({"tail_max_error": 0.05}, "slow"),
    ({"settling_time": float("inf")}, "unsettled")])
def test_classify_outcome(kw: dict, outcome: str) -> None:
    assert diagnosis.classify_outcome(_row(**kw)) == outcome


def test_best_stump_names_the_planted_parameter() -> None:
    rng = np.random.default_rng(1)
    table = pd.DataFrame({"E": rng.uniform(-0.3, 0.3, 200), "f_M": rng.uniform(0.7, 1.3, 200)})
    table["outcome"] = np.where(table["E"] > 0.1, "end_stop", "stable")
    stumps = diagnosis.best_stump(table, ["f_M", "E"])
    assert stumps["parameter"][0] == "E" and stumps["accuracy"][0] == 1.0 and stumps["failed_when"][0] == "above"
    bins = diagnosis.parameter_bins(table, ["E"], bins=3)
    assert bins["failed_share"].iloc[0] == 0.0 and bins["failed_share"].iloc[-1] == 1.0


def _designs(tv: list[float], iae: list[float]) -> pd.DataFrame:
    names = ["fsmc_literal"] + [f"fsmc_sgn-{i}" for i in range(len(tv) - 1)]
    return pd.DataFrame({"design": names, "variant": ["fsmc"] + ["fsmc_sgn"] * (len(tv) - 1),
                         "scenario": "free_motion", "period": "10ms", "reference": [True] + [False] * (len(tv) - 1),
                         "u_total_variation_nominal": tv, "iae_nominal": iae})


def test_claim_predicate() -> None:
    holds = claim.evaluate_claim(_designs([100.0, 40.0, 10.0], [0.1, 0.105, 0.5]))
    assert holds.holds and holds.best_design == "fsmc_sgn-0" and holds.best_tv == 40.0
    fails = claim.evaluate_claim(_designs([100.0, 60.0, 10.0], [0.1, 0.105, 0.5]))
    assert not fails.holds
    with pytest.raises(KeyError):
        claim.evaluate_claim(_designs([100.0], [0.1]).assign(design="x"))


def test_study_plants_put_the_extreme_gain_errors_first() -> None:
    plants = run.study_plants(2)
    assert list(plants["plant"]) == [0, 1, 2]
    assert plants["E"][1] > 0.29 and plants["E"][2] < -0.27


def _relative(plant: dict) -> tuple[float, float]:
    """A vertex's (K_v, C_d) relative to the nominal plant's."""
    nominal = sweep.nominal_parameters(run.VERTEX_PARAMETERS)
    return plant["params"]["K_v"] / nominal["K_v"], plant["params"]["C_d"] / nominal["C_d"]


def test_matched_vertices_are_the_box_cut_by_the_matching_bound() -> None:
    """The admissible set in (K_v, C_d): the +-30 % box cut by |E| <= epsilon = 0.3 of (3b), E = K_v C_d - 1
    (relative) by (30). Its 6 vertices: the 2 box corners with E = 1.3 * 0.7 - 1 and the 4 points where
    K_v C_d = 0.7 and 1.3 cross the box's edges (x = 0.7 / 0.7 = 1.0 and so on); each on the bound or a box corner,
    each with |E| <= epsilon, counter-clockwise around the nominal plant."""
    vertices = run.matched_vertices()
    eps = load_scenario("digging").sweep.variation
    assert eps == 0.3 and len(vertices) == 6
    points = [_relative(v) for v in vertices]
    expected = [(1.3, 1.0), (1.0, 1.3), (0.7, 1.3), (0.7, 1.0), (1.0, 0.7), (1.3, 0.7)]
    assert np.allclose(points, expected, rtol=0, atol=1e-12)
    for (x, y), v in zip(points, vertices):
        assert abs(v["E"]) <= eps + 1e-12
        assert v["E"] == pytest.approx(x * y - 1.0, abs=1e-12)  # b is proportional to K_v C_d (30)
        on_bound = abs(abs(v["E"]) - eps) < 1e-12
        on_corner = all(abs(abs(c - 1.0) - eps) < 1e-12 for c in (x, y))
        assert on_bound or on_corner
        assert all(1.0 - eps - 1e-12 <= c <= 1.0 + eps + 1e-12 for c in (x, y))
    assert sorted(round(v["E"], 12) for v in vertices) == [-0.3, -0.3, -0.09, -0.09, 0.3, 0.3]
    angles = [np.arctan2(y - 1.0, x - 1.0) % (2 * np.pi) for x, y in points]
    assert angles == sorted(angles)


def test_box_corners_are_the_raw_corners_of_the_box() -> None:
    """The second judgement: the box's 4 corners, E = (1 -+ 0.3)(1 -+ 0.3) - 1, two of them outside the bound."""
    corners = run.box_corners()
    assert np.allclose([_relative(c) for c in corners], [(0.7, 0.7), (1.3, 0.7), (0.7, 1.3), (1.3, 1.3)],
                       rtol=0, atol=1e-12)
    assert [round(c["E"], 12) for c in corners] == [round(0.7 * 0.7 - 1, 12), round(1.3 * 0.7 - 1, 12),
                                                    round(0.7 * 1.3 - 1, 12), round(1.3 * 1.3 - 1, 12)]
    assert all(set(c["params"]) == {"K_v", "C_d"} for c in corners)


def test_study_plants_with_vertices() -> None:
    """--vertices adds the 6 matched vertices (kind vertex; 2 of them box corners) and the 2 box corners outside
    the bound (kind box_corner); the nominal plant and the draws come first as before."""
    plants = run.study_plants(2, vertices=True)
    assert list(plants["kind"]) == ["nominal", "draw", "draw"] + ["vertex"] * 6 + ["box_corner"] * 2
    assert list(plants["plant"]) == list(range(11))
    assert plants["box_corner"].sum() == 4
    assert plants.loc[plants["kind"] == "box_corner", "E"].round(12).tolist() == [-0.51, 0.69]
    assert sorted(plants.loc[plants["box_corner"], "E"].round(12)) == [-0.51, -0.09, -0.09, 0.69]
    assert all(set(p) == {"K_v", "C_d"} for p in plants["params"][3:])
    assert run.study_plants(2).drop(columns="box_corner").equals(plants.iloc[:3].drop(columns="box_corner"))


def test_designs_table_judges_matched_vertices_and_box_corners_apart() -> None:
    """A design failing only on a box corner outside the bound is robust (on the matched vertices) but not
    robust_on_box_corners, and its objectives leave that corner out; one failing on a shared corner is neither."""
    plants = run.study_plants(2, vertices=True)
    rows = []
    for design, failing in (("a", 10), ("b", 5), ("c", None)):
        for p in plants.itertuples():
            fail = p.plant == failing
            rows.append({"design": design, "variant": "smc", "period": "1ms", "scenario": "free_motion",
                         "plant": p.plant, "kind": p.kind, "box_corner": p.box_corner, "E": p.E,
                         **{f: np.nan for f in space.RANGES}, "k_eff": 1e-3, "fuzzy_mode": 0,
                         "u_total_variation": 100.0 if fail else 1.0, "u_hf_power_fraction": 0.0, "iae": 0.1,
                         "settling_time": 1.0, "failed": fail, "failed_bounded": fail, "rule_stable": True,
                         "outcome": "end stop" if fail else "converged"})
    designs = run.designs_table(pd.DataFrame(rows)).set_index("design")
    assert designs["robust"].tolist() == [True, False, True]
    assert designs["robust_bounded"].tolist() == [True, False, True]
    assert designs["robust_on_matched_vertices"].tolist() == [True, False, True]
    assert designs["robust_on_box_corners"].tolist() == [False, False, True]
    assert designs["robust_without_vertices"].tolist() == [True, True, True]
    assert designs["failed_box_corners"].tolist() == [1, 1, 0] and designs["failed_vertices"].tolist() == [0, 1, 0]
    assert designs["u_total_variation"].tolist() == [1.0, 100.0, 1.0] and designs["plants"].tolist() == [9, 9, 9]


@pytest.mark.parametrize("argv, message", [
    (["--variants", "smc,foo"], "--variants"), (["--draws", "-1"], "--draws"), (["--periods", "5ms"], "--periods"),
    (["--jobs", "0"], "--jobs"), (["--part", "rule-check", "--points", "1"], "--points")])
def test_bad_options_exit_2(argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", "--out", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_runs_below_one_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["study", "--runs", "0"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "--runs" in err and "must be >= 1" in err and len(err.strip().splitlines()) == 1


def test_reduced_study_writes_fronts_that_agree_with_the_rule(tmp_path: Path) -> None:
    """A 40-run study (free motion, 1 and 10 ms, nominal plant and the largest-E draw): every output is written, the
    literal constants oscillate on every plant, and every front point lies below the rule's exact bound."""
    argv = ["study", "--runs", "40", "--draws", "1", "--scenarios", "free_motion", "--variants", "smc,fsmc,fsmc_sgn",
            "--jobs", "2", "--out", str(tmp_path)]
    assert main(argv) == 0
    for name in ("runs.csv", "designs.csv", "fronts.csv", "dominance.csv", "rule_agreement.csv", "summary.md",
                 "pareto_u_total_variation_iae.png", "pareto_u_hf_power_fraction_settling_time.png"):
        assert (tmp_path / name).is_file(), name
    runs = pd.read_csv(tmp_path / "runs.csv")
    assert len(runs) == 40
    designs = pd.read_csv(tmp_path / "designs.csv")
    literal = designs[designs["design"].isin(["smc_literal", "fsmc_literal"])]
    assert len(literal) == 4 and not literal["robust"].any() and literal["oscillating"].all()
    fronts = pd.read_csv(tmp_path / "fronts.csv")
    assert len(fronts) > 0
    for period, g in fronts.groupby("period"):
        assert (g["k_eff"] < rule.stable_interval(run.PERIODS[period])[1]).all()
    assert "IIID-further-tuning (fsmc_sgn)" in (tmp_path / "summary.md").read_text()


def test_stable_design_survives_the_largest_gain_errors_where_the_report_setting_fails() -> None:
    """Digging (one 4 s period, 1 ms) on the three draws of digging's [sweep] with the largest E: the report's
    FSMC boundary layer (phi_bl = 50, sigma_phi = 50 b_hat) fails on each of them, the stable design (b_hat raised to
    1.3 b_hat, phi_bl = 100, sigma_phi = 100 b_hat', k_eff 0.56 of the bound for it) on none."""
    from harness.study.parts import DIAGNOSIS_SETTINGS
    from harness.study.evaluate import RunSpec, evaluate

    draws = diagnosis.draw_table(run.load_scenario("digging")).sort_values("E").tail(3)
    assert (draws["E"] > 0.27).all()
    scenario = run.study_scenario("digging", "1ms")
    specs = [RunSpec(scenario, DIAGNOSIS_SETTINGS[name][0], dict(p), dict(DIAGNOSIS_SETTINGS[name][1]))
             for name in ("fsmc_bl50", "fsmc_stable") for p in draws["params"]]
    table = evaluate(specs, jobs=2)
    outcomes = [diagnosis.classify_outcome(r) for _, r in table.iterrows()]
    assert all(o in diagnosis.FAILED for o in outcomes[:3]), outcomes
    assert not any(o in diagnosis.FAILED for o in outcomes[3:]), outcomes


def test_rule_prediction_categories() -> None:
    """1.2 x the 1 ms bound oscillates at 1 ms (not tested here) but is stable at 10 ms, whose bound is 1.43x
    larger."""
    k_hi = rule.stable_interval(1e-3)[1]
    runs = pd.DataFrame({"period": ["1ms", "1ms", "1ms", "10ms", "1ms"],
                         "E": [0.0, 0.0, 0.3, 0.0, 0.0],
                         "k_eff": [0.5 * k_hi, 2 * k_hi, 1e-3, 1.2 * k_hi, math.inf]})
    assert list(run.rule_prediction(runs)) == ["stable", "oscillates", "drifts", "stable", "oscillates"]


def test_native_and_python_engines_give_the_same_metrics() -> None:
    """The study's two engines on a small mixed batch (two scenarios, both controllers, plant draws): every column
    equal, u_hf_power_fraction to 1e-12 (the native runner computes it by a direct DFT)."""
    from harness.inputs.scenarios import load_scenario
    from harness.study.evaluate import RunSpec, evaluate

    free, dig = load_scenario("free_motion_10ms"), load_scenario("digging")
    batch = [RunSpec(free, "smc", {}, {"phi_bl": 50.0}), RunSpec(dig, "fsmc", {"M": 33.0}, {"phi_bl": 100.0}),
             RunSpec(free, "fsmc", {"K_v": 1.5e-5}, {}), RunSpec(dig, "smc", {"M": -1.0}, {})]
    native, python = evaluate(batch, jobs=2, engine="native"), evaluate(batch, jobs=2, engine="python")
    assert list(native["complete"]) == [True, True, True, False] == list(python["complete"])
    for column in native.columns:
        if column in ("error", "u_hf_power_fraction"):
            continue
        assert native[column].equals(python[column]), column
    assert np.allclose(native["u_hf_power_fraction"], python["u_hf_power_fraction"], rtol=0, atol=1e-12,
                       equal_nan=True)
    assert "M" in native["error"].iloc[3] and "M" in python["error"].iloc[3]


@pytest.mark.parametrize("runs", [1, 40, 9999, 10_000, 10_061])
def test_points_for_gives_the_fewest_points_that_make_at_least_the_runs_asked(runs: int) -> None:
    """--runs N is a floor: the planned study (references included) has at least N runs, and one design point per
    variant fewer would have fewer than N (unless one point is already the least)."""
    names, cells, plants = ["smc", "fsmc", "fsmc_sgn", "fsmc24", "super_twisting"], 4, 3
    variants = len(names)
    refs = sum(variant in names for variant, _ in space.REFERENCES.values()) * cells * plants
    assert refs == 5 * cells * plants  # the paper variants' four settings and the super-twisting centre
    per_point = cells * plants
    points = points_for(runs, names, cells, plants)
    assert refs + points * variants * per_point >= runs
    assert points == 1 or refs + (points - 1) * variants * per_point < runs
    plan = run.plan(points, 1, names, ("1ms", "10ms"), ("free_motion", "digging"), 2)
    assert len(plan.specs) == refs + points * variants * per_point
