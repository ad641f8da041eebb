"""The reaching laws on the excavator axis: the system excavator_axis_laws (dist/excavator.fmu, the design controller
of designs/excavator.toml, on the hydraulic axis), the law designs designs/excavator_<law>.toml, the
study's reaching-law variants and their ranking, and the discrete law's sampled zero dynamics.

The closed loops here are 0.6 s to 1 s long (the agreement with fsmc.fmu and the law terms are checked sample by
sample; a longer run proves nothing more).
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import linalg

from harness.design.reaching import discrete_closed_loop, discrete_model
from harness.design.synthesis import load_design
from harness.inputs.scenarios import load_scenario
from harness.simulation.excavator import ClosedLoop, parameter_set
from harness.simulation.system import named_system
from harness.errors import InputError
from harness.study import diagnosis, ranking, rule, run, space

ROOT = Path(__file__).resolve().parents[1]
LAWS = ROOT / "designs"
LAW_FILES = [LAWS / f"excavator_{law}.toml" for law in
             ("constant_rate", "exponential_rate", "power_rate", "super_twisting", "discrete")]
SYSTEM = named_system(space.LAWS_SYSTEM)


def _short(name: str, duration: float, system: str | None = None):
    scenario = dataclasses.replace(load_scenario(name), duration=duration)
    return dataclasses.replace(scenario, system=system) if system else scenario


@pytest.fixture(scope="module")
def loop():
    with ClosedLoop() as closed:
        yield closed


def test_paper_law_on_the_design_controller_reproduces_fsmc_fmu(loop: ClosedLoop) -> None:
    """With switching_mode 0 and the tanh law, excavator.fmu on the axis gives fsmc.fmu's run: the same u, s and x
    at every sample of 1 s of digging at 10 ms (its phi_bl is on phi = b_hat s, fsmc.fmu's on s)."""
    paper = _short("digging_10ms", 1.0)
    laws = dataclasses.replace(paper, system=space.LAWS_SYSTEM)
    a = loop.run(paper, "fsmc", controller_params={"phi_bl": 50.0, "sigma_phi": 50 * rule.B_HAT, "u_Fm": 0.3})
    b = loop.run(laws, "fsmc", controller_params={"phi_bl[1]": 50.0 * rule.B_HAT, "sigma_phi[1]": 50 * rule.B_HAT,
                                                  "u_Fm[1]": 0.3})
    assert a.complete and b.complete and len(a.frame) == len(b.frame)
    for column, scale in (("x", 0.17), ("u", 10.0), ("s", 100.0), ("u_fuzzy", 0.3)):
        assert np.max(np.abs(a.frame[column] - b.frame[column])) < 1e-9 * scale, column
    assert np.ptp(b.frame["u_fuzzy"]) > 0.05  # the fuzzy term did act (0.079 V here)


def test_every_law_has_a_parameter_set_with_its_switching_mode() -> None:
    modes = {"robust": 0, "fsmc": 0, "constant_rate": 2, "exponential_rate": 3, "power_rate": 4,
             "super_twisting": 5, "discrete": 6}
    assert {k: v["controller"]["switching_mode"] for k, v in SYSTEM.parameter_sets.items()} == modes
    with pytest.raises(InputError, match="unknown controller 'smc' for system excavator_axis_laws"):
        parameter_set(SYSTEM, "smc")


@pytest.mark.parametrize("path", LAW_FILES, ids=lambda p: p.stem)
def test_law_designs_are_the_excavator_design_but_the_law(path: Path) -> None:
    """Each example is designs/excavator.toml with another [switching] table and no fuzzy term."""
    base = tomllib.loads((ROOT / "designs" / "excavator.toml").read_text(encoding="utf-8"))
    mine = tomllib.loads(path.read_text(encoding="utf-8"))
    assert mine["design"]["name"] == path.stem
    assert mine["switching"]["law"] == path.stem.removeprefix("excavator_")
    assert mine["fuzzy"]["law"] == "none"
    for table in set(base) | set(mine):
        if table in ("design", "switching"):
            continue
        if table == "fuzzy":
            assert {k: v for k, v in mine[table].items() if k != "law"} == {
                k: v for k, v in base[table].items() if k != "law"}
            continue
        assert mine.get(table) == base.get(table), table


#: Example design -> the study's reference at the centre of that law's ranges (power_rate is not in the study).
CENTRES = {"constant_rate": "constant_rate_centre", "exponential_rate": "exponential_rate_centre",
           "super_twisting": "super_twisting_centre", "discrete": "discrete_centre"}


@pytest.mark.parametrize("law", sorted(CENTRES))
def test_law_designs_are_the_centres_of_the_study_ranges(law: str) -> None:
    """The example's reaching-law parameters are the study's reference at the centre of that law's ranges (to the
    6 digits the file gives)."""
    design = load_design(LAWS / f"excavator_{law}.toml")
    variant, factors = space.REFERENCES[CENTRES[law]]
    params = space.controller_params(space.VARIANTS[variant], factors, design.T_s)
    assert params["phi_bl[1]"] == pytest.approx(float(design.phi_bl[0]))
    names = {"eta[1]": "eta", "k[1]": "k", "k1[1]": "k1", "k2[1]": "k2", "q[1]": "q", "eps[1]": "eps"}
    given = [key for key in names if key in params]
    assert given
    for key in given:
        assert params[key] == pytest.approx(float(design.reaching[names[key]][0]), rel=1e-5), key
    if "T_s" in params:
        assert params["T_s"] == design.T_s


def _law_run(loop: ClosedLoop, law: str, duration: float = 0.6):
    """A free-motion step at 1 ms on the axis under the example design's law, its parameters from the file."""
    design = load_design(LAWS / f"excavator_{law}.toml")
    params = {"phi_bl[1]": float(design.phi_bl[0]), "T_s": design.T_s,
              **{f"{key}[1]": float(design.reaching[key][0]) for key in ("eta", "k", "alpha", "k1", "k2", "q", "eps")}}
    result = loop.run(_short("free_motion", duration, space.LAWS_SYSTEM), law, controller_params=params)
    assert result.complete, result.error
    return design, result.frame


@pytest.mark.parametrize("law", ["constant_rate", "exponential_rate", "power_rate"])
def test_law_terms_on_the_axis(loop: ClosedLoop, law: str) -> None:
    """The recorded u_sw is the law's h(s) / b_hat at every sample (the parameters reach the FMU by name), and the
    loop closes: the error at the end is below a tenth of the step."""
    design, f = _law_run(loop, law)
    s, b = f["s"].to_numpy(), rule.B_HAT
    r = {key: float(design.reaching[key][0]) for key in ("eta", "k", "alpha")}
    phi = float(design.phi_bl[0])
    sw = np.clip(s / phi, -1, 1) if phi > 0 else np.sign(s)
    h = {"constant_rate": -r["eta"] * sw, "exponential_rate": -r["eta"] * sw - r["k"] * s,
         "power_rate": -r["k"] * np.abs(s) ** r["alpha"] * sw}[law]
    assert np.max(np.abs(f["u_sw"].to_numpy() - h / b)) < 1e-12 + 1e-9 * np.max(np.abs(h / b))
    assert np.all(f["u_fuzzy"] == 0.0)
    step = abs(0.070 - 0.144)
    assert abs(f["x"].iloc[-1] - f["x_ref"].iloc[-1]) < 0.1 * step


def test_super_twisting_integrates_its_sgn_term(loop: ClosedLoop) -> None:
    """u_sw b_hat + k1 |s|^(1/2) sgn(s) is the integral term v: it starts at 0 and changes by -T k2 sgn(s_k) from
    one controller sample to the next."""
    design, f = _law_run(loop, "super_twisting")
    k1, k2 = float(design.reaching["k1"][0]), float(design.reaching["k2"][0])
    s = f["s"].to_numpy()
    v = f["u_sw"].to_numpy() * rule.B_HAT + k1 * np.sqrt(np.abs(s)) * np.sign(s)
    assert abs(v[0]) < 1e-6 * k2 * 1e-3
    assert np.max(np.abs(np.diff(v) + 1e-3 * k2 * np.sign(s[:-1]))) < 1e-6 * k2 * 1e-3


def test_discrete_law_holds_its_band_on_the_nominal_axis_at_1ms(loop: ClosedLoop) -> None:
    """Gao's law at T_s = 1 ms on the (nonlinear) axis: after reaching, |s| stays within a few bands
    eps T_s / (1 - q T_s) (the band holds exactly on the linear model; the axis's friction and flow law widen it)."""
    design, f = _law_run(loop, "discrete")
    band = float(design.reaching["eps"][0]) * design.T_s / (1 - float(design.reaching["q"][0]) * design.T_s)
    s = f["s"].to_numpy()
    inside = np.flatnonzero(np.abs(s) <= band)
    assert inside.size and np.max(np.abs(s[inside[0]:])) < 3 * band


@pytest.mark.parametrize("period, stable", [(1e-3, True), (1e-2, False)])
def test_discrete_closed_loop_has_the_sampled_zeros(period: float, stable: bool) -> None:
    """discrete_closed_loop's poles are 1 - q T_s and the invariant zeros of (Phi, Gamma, C) (the finite generalized
    eigenvalues of the Rosenbrock pencil [[Phi, Gamma], [C, 0]] - z [[I, 0], [0, 0]], an independent computation);
    on the excavator surface a zero leaves the unit circle at 10 ms, not at 1 ms."""
    design = load_design(ROOT / "designs" / "excavator.toml")
    q = np.array([0.1 / period])
    poles = np.sort_complex(discrete_closed_loop(design.A, design.B, design.C, q, period))
    Phi, Gamma = discrete_model(design.A, design.B, period)
    n = Phi.shape[0]
    pencil = np.block([[Phi, Gamma], [design.C, np.zeros((1, 1))]])
    mass = np.block([[np.eye(n), np.zeros((n, 1))], [np.zeros((1, n + 1))]])
    finite = linalg.eigvals(pencil, mass)
    zeros = finite[np.isfinite(finite)]
    assert len(zeros) == n - 1
    expected = np.sort_complex(np.concatenate([zeros, [0.9]]))
    assert np.allclose(poles, expected, atol=1e-6)
    assert (np.max(np.abs(zeros)) < 1.0) == stable


def test_design_warns_of_an_unstable_discrete_law(tmp_path: Path) -> None:
    from harness.design.summary import summary

    text = (LAWS / "excavator_discrete.toml").read_text(encoding="utf-8")
    ten = tmp_path / "discrete_10ms.toml"
    ten.write_text(text.replace("T_s = 0.001 ", "T_s = 0.01  ").replace("q = [100.0]", "q = [10.0]"), encoding="utf-8")
    assert "WARNING: a sampled zero" not in summary(load_design(LAWS / "excavator_discrete.toml"))
    assert "WARNING: a sampled zero of C (zI - Phi)^-1 Gamma lies outside the unit circle (|z| = 2.836)" in summary(
        load_design(ten))


def test_study_plans_the_laws_on_their_system() -> None:
    """A reaching-law variant runs on excavator_axis_laws with its own parameters per period (the discrete law's
    T_s is the cell's period); the paper's variants keep fsmc.fmu and their points."""
    plan = run.plan(2, 2001, ["smc", "discrete", "super_twisting"], ("1ms", "10ms"), ("free_motion",), 0,
                    references=False)
    rows = plan.runs.reset_index(drop=True)
    for row, spec in zip(rows.itertuples(), plan.specs):
        variant = space.VARIANTS[row.variant]
        assert spec.scenario.system == variant.system and spec.controller == variant.controller
        if row.variant == "discrete":
            period = run.PERIODS[row.period]
            assert spec.controller_params["T_s"] == period
            assert spec.controller_params["q[1]"] * period == pytest.approx(row.qT)
            assert spec.controller_params["phi_bl[1]"] == 0.0 and math.isnan(row.k_eff)
        if row.variant == "super_twisting":
            assert spec.controller_params["k2[1]"] == pytest.approx(1.1 * row.L)
            assert spec.controller_params["k1[1]"] == pytest.approx(row.c_k1 * 1.5 * math.sqrt(row.L))
    assert set(run.rule_prediction(rows[rows["variant"] != "smc"])) == {"n/a"}


def test_bounded_failure() -> None:
    assert diagnosis.bounded_failure("end_stop", 0.0) and diagnosis.bounded_failure("incomplete", math.nan)
    assert not diagnosis.bounded_failure("oscillating", 0.5e-3)
    assert diagnosis.bounded_failure("oscillating", 2e-3) and diagnosis.bounded_failure("oscillating", math.nan)
    assert not diagnosis.bounded_failure("slow", 0.05)


def test_ranking_reads_each_front_at_the_budget() -> None:
    """Two cells' worth of made-up design rows: at each budget the best IAE among the robust points with TV at most
    the budget, its ratio to the FSMC's, and the rank."""
    rows = [("fsmc", 0.5, 0.04, True), ("fsmc", 2.0, 0.03, True), ("smc", 0.8, 0.06, True),
            ("smc", 2.5, 0.02, True), ("super_twisting", 0.4, 0.01, False), ("super_twisting", 5.0, 0.035, True)]
    designs = pd.DataFrame([{"design": f"{v}-{i}", "variant": v, "period": "1ms", "scenario": "free_motion",
                             "u_total_variation": tv, "iae": iae, "settling_time": 1.0 + i, "robust": ok,
                             "robust_bounded": True, "reference": False}
                            for i, (v, tv, iae, ok) in enumerate(rows)])
    table = ranking.ranking_table(designs, "robust", (1.0, 3.0, 10.0)).set_index(["variant", "budget"])
    assert table.loc[("fsmc", 1.0), "best_iae"] == 0.04 and table.loc[("smc", 1.0), "iae_vs_fsmc"] == 0.06 / 0.04
    assert table.loc[("smc", 3.0), "rank"] == 1 and table.loc[("fsmc", 3.0), "rank"] == 2
    assert math.isnan(table.loc[("super_twisting", 3.0), "best_iae"])
    assert table.loc[("super_twisting", 10.0), "best_iae"] == 0.035
    assert table.loc[("super_twisting", 1.0), "robust_points"] == 1
    bounded = ranking.ranking_table(designs, "robust_bounded").set_index(["variant", "budget"])
    assert bounded.loc[("super_twisting", 1.0), "rank"] == 1  # its 0.4 V/s point counts in the bounded reading
    assert "| super_twisting | 1 | 5 (0.035) |" in ranking.ranking_text(
        ranking.ranking_table(designs, "robust", (1.0, 3.0, 10.0)))


def test_both_engines_give_the_same_metrics_for_the_laws() -> None:
    """The native runner and the Python master agree on the reaching-law variants too (one point each of three
    laws, on the nominal plant and the largest-E draw, free motion at 1 ms)."""
    from harness.study.evaluate import evaluate

    plan = run.plan(1, 2001, ["super_twisting", "discrete_bl", "exponential_rate"], ("1ms",), ("free_motion",), 1,
                    references=False)
    native, python = evaluate(plan.specs, jobs=2, engine="native"), evaluate(plan.specs, jobs=2, engine="python")
    assert native["complete"].all() and python["complete"].all()
    for column in ("iae", "u_total_variation", "settling_time", "tail_flip_share", "tail_max_error"):
        assert np.array_equal(native[column].to_numpy(float), python[column].to_numpy(float), equal_nan=True), column
    assert np.allclose(native["u_hf_power_fraction"], python["u_hf_power_fraction"], rtol=0, atol=1e-12)


def test_the_docs_example_runs_a_law_on_the_axis() -> None:
    """The Python block of docs/designs.md, "Each law on the excavator axis", runs as written (2 s at 1 ms) and
    reaches the step."""
    import re

    text = (ROOT / "docs" / "designs.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text[text.index("### Each law on the excavator axis"):], re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "docs/designs.md", "exec"), namespace)
    result = namespace["run"]
    assert result.complete and result.controller == "super_twisting"
    assert abs(result.frame["x"].iloc[-1] - 0.070) < 1e-3 and np.ptp(result.frame["u_sw"]) > 0
