"""reference_data/: paper values, ideal-sliding references, the independent oracle, the digitized-trace loader."""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest


from harness.analysis.compare import compare_signal, read_reference_csv
from reference_data import digitized_loader as D
from reference_data import generate_ideal_sliding as G
from reference_data import oracle as O
from tools import require_paper

ROOT = Path(__file__).resolve().parents[1]
RD = ROOT / "reference_data"
SCENARIOS = sorted(p.stem for p in (ROOT / "harness" / "scenarios").glob("*.toml"))


@pytest.fixture(scope="module")
def paper() -> dict:
    with open(RD / "paper.toml", "rb") as fh:
        return tomllib.load(fh)


# ------------------------------------------------------------------------------------------------ paper.toml
def _printed_number(text: str) -> float:
    m = re.fullmatch(r"([0-9.]+)(?:x10\^(-?[0-9]+))?", text)
    assert m, text
    return float(m.group(1)) * (10.0 ** int(m.group(2)) if m.group(2) else 1.0)


UNIT_FACTOR = {"MPa": 1e6, "m^3s^-1MPa^-1": 1e-6}


def test_table_I_rows_and_si_conversion(paper: dict) -> None:
    rows = paper["table_I"]
    assert [r["symbol"] for r in rows] == ["A", "B", "C_d", "F_c", "G", "M", "C_ip", "K", "P_S", "L", "beta", "rho"]
    for r in rows:
        assert set(r) >= {"quantity", "symbol", "value_printed", "unit_printed", "si_value", "si_unit"}
        expected = _printed_number(r["value_printed"]) * UNIT_FACTOR.get(r["unit_printed"], 1.0)
        assert r["si_value"] == pytest.approx(expected, rel=1e-12), r["symbol"]


def test_nominal_coefficients_by_eq_30(paper: dict) -> None:
    a1, a2, a3, b = O.nominal_coefficients(O.PlantParams.from_paper())
    nom = paper["nominal"]
    for key, val in zip(("a1_hat", "a2_hat", "a3_hat", "b_hat"), (a1, a2, a3, b)):
        assert nom[key]["value"] == pytest.approx(val, rel=1e-14), key
    # the values quoted in the project brief
    assert (a1, a2, a3, b) == pytest.approx((1.92134, 135420.4, 213.910, 206294.4), rel=2e-6)
    delta = paper["design"]["delta"]["value"]
    assert delta == pytest.approx([0.3 * a1 / b, 0.3 * a2 / b, 0.3 * a3 / b], rel=1e-14)


def test_nominal_values_agree_with_controller_fmu_defaults(paper: dict) -> None:
    with open(ROOT / "fmu_src" / "fsmc" / "model.toml", "rb") as fh:
        starts = {v["name"]: v.get("start") for v in tomllib.load(fh)["variable"]}
    nom, d = paper["nominal"], paper["design"]
    pairs = {"a1_hat": nom["a1_hat"]["value"], "a2_hat": nom["a2_hat"]["value"], "a3_hat": nom["a3_hat"]["value"],
             "b_hat": nom["b_hat"]["value"], "c1": d["c1"]["value"], "c2": d["c2"]["value"],
             "epsilon": d["epsilon"]["value"], "v_bound": d["v"]["value"], "u_Fm": d["u_Fm"]["value"],
             "sigma_phi": d["sigma_t"]["value"], "delta1": d["delta"]["value"][0],
             "delta2": d["delta"]["value"][1], "delta3": d["delta"]["value"][2]}
    for name, val in pairs.items():
        assert starts[name] == pytest.approx(val, rel=1e-12), name


def test_design_constants_from_eigenvalues(paper: dict) -> None:
    d = paper["design"]
    roots = np.roots([1.0, d["c2"]["value"], d["c1"]["value"]])
    assert roots == pytest.approx(d["sliding_eigenvalues"]["value"], abs=1e-6)
    assert d["simulation_time_step"]["value"] == 0.001 and d["experiment_sampling_time"]["value"] == 0.010


def test_paper_toml_quotes_are_verbatim(paper: dict) -> None:
    text = re.sub(r"\s+", " ", require_paper().read_text(encoding="utf-8"))  # skipped without one, failed in CI
    quotes: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                if k == "quote":
                    quotes.append(v)
                else:
                    walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(paper)
    assert len(quotes) >= 12
    for q in quotes:
        assert re.sub(r"\s+", " ", q).strip() in text, q


def test_scenario_pointers_exist(paper: dict) -> None:
    for name, sc in paper["scenarios"].items():
        for p in sc["harness_scenarios"]:
            assert (ROOT / p).is_file(), (name, p)


# ------------------------------------------------------------------------------------------------ ideal sliding
@pytest.mark.parametrize("c1, c2", [(100.0, 20.0), (100.0, 25.0), (100.0, 12.0)])  # repeated, real, complex
def test_error_response_solves_the_sliding_ode(c1: float, c2: float) -> None:
    t = np.linspace(0.0, 1.0, 20001)
    e, de, dde = G.error_response(t, 0.3, -0.7, c1, c2)
    assert (e[0], de[0]) == pytest.approx((0.3, -0.7), abs=1e-14)
    assert np.max(np.abs(dde + c2 * de + c1 * e)) < 1e-10
    h = t[1] - t[0]
    assert np.max(np.abs(np.gradient(e, h)[1:-1] - de[1:-1])) < 1e-5
    assert np.max(np.abs(np.gradient(de, h)[1:-1] - dde[1:-1])) < 1e-4


def test_error_response_repeated_root_closed_form() -> None:
    t = np.linspace(0.0, 2.0, 201)
    e, _, _ = G.error_response(t, -0.074, 0.0, 100.0, 20.0)
    assert e == pytest.approx(-0.074 * (1 + 10 * t) * np.exp(-10 * t), rel=1e-12, abs=1e-18)


@pytest.mark.parametrize("name", SCENARIOS)
def test_ideal_csv_files(name: str, tmp_path: Path) -> None:
    header, df = read_reference_csv(RD / "ideal_sliding" / f"{name}.csv")
    assert "generate_ideal_sliding.py" in header[0] and header[1].startswith("date ")
    assert any("c1 = 100.0" in h and "c2 = 20.0" in h for h in header)
    assert list(df.columns) == list(G.COLUMNS)
    with open(ROOT / "harness" / "scenarios" / f"{name}.toml", "rb") as fh:
        sc = tomllib.load(fh)
    assert df["time"].iloc[-1] == pytest.approx(sc["scenario"]["duration"])
    assert df["x_ideal"].iloc[0] == pytest.approx(sc["plant"]["x0"])
    # x and v continuous (no jump larger than one step of the fastest motion), a jumps only at edges
    assert np.max(np.abs(np.diff(df["x_ideal"]))) < 0.5e-3
    regenerated = pd.read_csv(G.write_scenario(ROOT / "harness" / "scenarios" / f"{name}.toml", tmp_path),
                              comment="#")
    assert np.allclose(regenerated.to_numpy(), df.to_numpy(), rtol=1e-13, atol=1e-16)


def test_ideal_square_wave_restarts_at_edges() -> None:
    _, df = read_reference_csv(RD / "ideal_sliding" / "digging.csv")
    t = df["time"].to_numpy()
    for edge, level in ((2.0, 0.07), (4.0, 0.17), (6.0, 0.07)):
        i = int(np.argmin(np.abs(t - edge)))
        assert df["x_ref"].iloc[i] == level and df["x_ref"].iloc[i - 1] != level
        assert df["a_ideal"].iloc[i] == pytest.approx(-100.0 * (df["x_ideal"].iloc[i] - level), rel=1e-6)
        assert abs(df["x_ideal"].iloc[i - 1] - df["x_ref"].iloc[i - 1]) < 1e-5  # settled before the edge


# ------------------------------------------------------------------------------------------------ oracle: law
@pytest.fixture(scope="module")
def plant() -> O.PlantParams:
    return O.PlantParams.from_paper()


def test_control_law_hand_computed(plant: O.PlantParams) -> None:
    c = O.ControllerParams.from_paper(plant, fuzzy_mode=1, phi_bl=0.0)
    x_ref, x, v, a = 0.07, 0.1, 0.2, -3.0
    u, u_eq, u_sw, u_f, s = O.control_law(c, x_ref, 0.0, 0.0, x, v, a)
    e = (0.03, 0.2, -3.0)
    assert s == pytest.approx(-3.0 + 20 * 0.2 + 100 * 0.03)
    assert u_eq == pytest.approx((c.a1 * x + (c.a2 - 100) * v + (c.a3 - 20) * a) / c.b)
    ke = (-c.a1 / c.b, (100 - c.a2) / c.b, (20 - c.a3) / c.b)
    gain = (0.11 + sum((c.delta[i] + 0.3 * abs(ke[i])) * abs(e[i]) for i in range(3))) / 0.7
    assert u_sw == pytest.approx(-gain)  # s > 0
    assert u_f == pytest.approx(-0.3 * math.tanh(c.b * s / 100.0))
    assert u == pytest.approx(u_eq + u_sw + u_f)
    # reference feed-forward terms of (34)
    _, u_eq2, *_ = O.control_law(c, x_ref, 0.05, 2.0, x, v, a)
    assert u_eq2 - u_eq == pytest.approx((100 * 0.05 + 20 * 2.0) / c.b)


def test_control_law_boundary_layer_sign_saturation(plant: O.PlantParams) -> None:
    smc = O.ControllerParams.from_paper(plant, fuzzy_mode=0, phi_bl=50.0)
    *_, u_sw_in, u_f, s = O.control_law(smc, 0.07, 0.0, 0.0, 0.07 + 0.1, 0.0, 0.0)  # s = 10 inside the layer
    gain = (0.11 + (smc.delta[0] + 0.3 * smc.a1 / smc.b) * 0.1) / 0.7
    assert s == pytest.approx(10.0) and u_sw_in == pytest.approx(-gain * 10.0 / 50.0) and u_f == 0.0
    *_, u_sw_out, _, _ = O.control_law(smc, 0.07, 0.0, 0.0, 0.07 + 1.0, 0.0, 0.0)  # s = 100 outside
    assert u_sw_out == pytest.approx(-(0.11 + (smc.delta[0] + 0.3 * smc.a1 / smc.b) * 1.0) / 0.7)
    pure = O.ControllerParams.from_paper(plant, fuzzy_mode=0, phi_bl=0.0)
    assert O.control_law(pure, 0.07, 0.0, 0.0, 0.07, 0.0, 0.0)[2] == 0.0  # sgn(0) = 0
    big = O.control_law(pure, 0.0, 0.0, 0.0, 0.0, 0.0, 1e9)  # huge u_eq -> saturated
    assert big[0] == 10.0


def test_controller_rejects_bad_settings(plant: O.PlantParams) -> None:
    with pytest.raises(ValueError):
        O.ControllerParams.from_paper(plant, fuzzy_mode=2, phi_bl=0.0)
    with pytest.raises(ValueError):
        O.ControllerParams.from_paper(plant, fuzzy_mode=0, phi_bl=-1.0)


# ------------------------------------------------------------------------------------------------ oracle: plant
def test_plant_starts_in_equilibrium_with_the_load(plant: O.PlantParams) -> None:
    p = O.Plant(plant, 0.07, 3400.0)
    assert p.y[2] == pytest.approx((100.0 * 0.07 + 3400.0) / 0.0013)
    assert p.acceleration(3400.0) == pytest.approx(0.0, abs=1e-9)
    assert p.acceleration(0.0) == pytest.approx(3400.0 / 30.0)


def test_plant_small_step_matches_taylor_expansion(plant: O.PlantParams) -> None:
    # from rest at equilibrium with u = 0.1 V held: p' = 4 beta/(A L) (Q - C p), v(h) ~ A p' h^2/(2M)
    p = O.Plant(plant, 0.1, 0.0)
    p0 = p.y[2]
    q = 0.67 * 2e-5 * 0.1 * math.sqrt((1.86e7 - p0) / 850.0)
    dp = 4 * 3.45e8 / (0.0013 * 0.442) * (q - 2.4e-13 * p0)
    h = 1e-6
    p.advance(0.0, h, 0.1, 0.0)
    assert p.y[2] - p0 == pytest.approx(dp * h, rel=1e-3)
    assert p.y[1] == pytest.approx(0.0013 * dp * h * h / (2 * 30.0), rel=1e-2)


def test_plant_end_stops_are_inelastic(plant: O.PlantParams) -> None:
    p = O.Plant(plant, 0.44, 0.0)
    t = 0.0
    for _ in range(30):  # full valve opening outwards: hits x = L and stays there
        p.advance(t, 1e-3, 1.0, 0.0)
        t += 1e-3
        assert p.y[0] <= plant.L
    assert p.mode == 1 and p.y[0] == plant.L and p.y[1] == 0.0 and p.acceleration(0.0) == 0.0
    for _ in range(30):  # reversed: leaves the stop
        p.advance(t, 1e-3, -1.0, 0.0)
        t += 1e-3
    assert p.mode == 0 and p.y[0] < plant.L and p.y[1] < 0.0
    low = O.Plant(plant, 0.001, 0.0)
    for k in range(50):
        low.advance(k * 1e-3, 1e-3, -1.0, 0.0)
        assert low.y[0] >= 0.0
    assert low.mode == -1 and low.y[0] == 0.0


def test_scenario_signals() -> None:
    dig = O.Scenario.named("digging")
    assert [dig.x_ref(t) for t in (0.0, 1.999, 2.0, 3.999, 4.0, 6.0)] == [0.17, 0.17, 0.07, 0.07, 0.17, 0.07]
    assert [dig.f_ext(t) for t in (0.0, 2.0, 4.0)] == [3400.0, 0.0, 3400.0]
    assert dig.x_ref(2000 * 0.001) == 0.07 and dig.n_controller() == 1
    assert O.Scenario.named("digging_10ms").n_controller() == 10
    fm = O.Scenario.named("free_motion")
    assert fm.x_ref(0.0) == 0.07 and fm.f_ext(1.0) == 0.0 and fm.x0 == 0.144


# ------------------------------------------------------------------------------------------------ oracle: files
@pytest.mark.parametrize("case", O.CASES, ids=lambda c: c.filename)
def test_oracle_files(case: O.Case) -> None:
    header, df = read_reference_csv(RD / "oracle" / case.filename)
    assert header[0].startswith("generated by reference_data/oracle.py") and header[1].startswith("date ")
    assert any(f"phi_bl = {case.phi_bl!r}" in h for h in header)
    assert list(df.columns) == list(O.COLUMNS)
    sc = O.Scenario.named(case.scenario)
    duration = case.duration or sc.duration
    step = sc.plant_step * case.record_every
    assert len(df) == int(round(duration / step)) + 1
    assert np.allclose(np.diff(df["time"]), step, rtol=1e-6)
    # internal consistency of the recorded controller outputs (every row is a controller sample: n = 1)
    assert sc.n_controller() == 1
    s = (df.a - df.a_ref) + 20.0 * (df.v - df.v_ref) + 100.0 * (df.x - df.x_ref)
    assert np.allclose(df.s, s, rtol=1e-9, atol=1e-9 * np.abs(df.s).max())
    assert np.allclose(df.u, np.clip(df.u_eq + df.u_sw + df.u_fuzzy, -10, 10), atol=1e-11)
    assert (df.u_fuzzy == 0).all() == (case.controller == "smc")


def test_oracle_files_small_enough() -> None:
    total = sum(p.stat().st_size for p in (RD / "oracle").glob("*.csv"))
    total += sum(p.stat().st_size for p in (RD / "ideal_sliding").glob("*.csv"))
    assert total < 6e6


def test_quick_rerun_reproduces_committed_files(tmp_path: Path) -> None:
    assert O.main(["--quick", "--out", str(tmp_path)]) == 0
    for case in O.CASES:
        _, quick = read_reference_csv(tmp_path / case.filename)
        _, full = read_reference_csv(RD / "oracle" / case.filename)
        n = len(quick)
        assert n > 5
        assert np.allclose(quick.to_numpy(), full.to_numpy()[:n], rtol=1e-10, atol=1e-12), case.filename


def test_smc_boundary_layer_run_is_smooth_and_settles() -> None:
    _, df = read_reference_csv(RD / "oracle" / "free_motion_smc_bl50.csv")
    assert int(np.count_nonzero(np.diff(np.sign(df.s)))) <= 5  # no chattering
    assert abs(df.x.iloc[-1] - 0.07) < 1e-4
    _, dig = read_reference_csv(RD / "oracle" / "digging_smc_bl50.csv")
    for t_end, level in ((1.999, 0.17), (3.999, 0.07), (5.999, 0.17), (7.999, 0.07)):
        i = int(np.argmin(np.abs(dig.time - t_end)))
        assert abs(dig.x.iloc[i] - level) < 2e-3


def test_fine_oracle_follows_ideal_sliding() -> None:
    """Two independent references agree: the 10 us pure-sgn loop slides on s = 0 after a few ms."""
    _, ideal = read_reference_csv(RD / "ideal_sliding" / "free_motion_fine.csv")
    for ctrl in ("smc", "fsmc"):
        _, df = read_reference_csv(RD / "oracle" / f"free_motion_fine_{ctrl}_bl0.csv")
        r = compare_signal(df.time, df.x, ideal.time, ideal.x_ideal)
        assert r.passed and r.n_outside == 0, r.summary()
        assert r.max_abs_error < 5e-4  # 0.7% of the 0.074 m step


# ------------------------------------------------------------------------------------------------ digitized
def test_no_digitized_data_is_shipped() -> None:
    assert list((RD / "digitized").glob("*.csv")) == []
    assert D.load_directory(RD / "digitized") == {}
    assert "no digitized data" in (RD / "digitized" / "README.md").read_text().lower()


SYNTH = """# synthetic test file, not from the paper
figure,panel,signal,unit,time,value,digitizing_tool
Fig. 4,position,x,mm,0.5,75.0,SyntheticTool 1.0
Fig. 4,position,x,mm,0.0,144.0,SyntheticTool 1.0
Fig. 4,position,x,mm,1.0,70.5,SyntheticTool 1.0
Fig. 4,voltage,u,V,0.0,-0.4,SyntheticTool 1.0
Fig. 4,voltage,u,V,1.0,0.0,SyntheticTool 1.0
"""


def test_digitized_loader_reads_sorts_and_converts(tmp_path: Path) -> None:
    p = tmp_path / "fig4.csv"
    p.write_text(SYNTH)
    traces = D.load_digitized(p)
    x = traces[("Fig. 4", "position", "x")]
    assert x.unit == "m" and x.time.tolist() == [0.0, 0.5, 1.0]
    assert x.value == pytest.approx([0.144, 0.075, 0.0705])
    assert x.scenario == "free_motion" and x.controller == "fsmc" and x.digitizing_tool == "SyntheticTool 1.0"
    assert traces[("Fig. 4", "voltage", "u")].value.tolist() == [-0.4, 0.0]
    # the loaded trace goes through the same comparison as any other reference
    t = np.linspace(0.0, 1.0, 101)
    y = np.interp(t, x.time, x.value)
    assert compare_signal(t, y, x.time, x.value).passed
    assert not compare_signal(t, y + 0.02, x.time, x.value).passed
    (tmp_path / "dup.csv").write_text(SYNTH)
    with pytest.raises(D.DigitizedFormatError, match="already defined"):
        D.load_directory(tmp_path)


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("digitizing_tool", "tool"), "columns must be exactly"),
    (lambda s: s.replace("Fig. 4,voltage", "Fig. 2,voltage"), "column figure"),
    (lambda s: s.replace(",voltage,", ",,"), "column panel"),
    (lambda s: s.replace(",u,V,", ",w,V,"), "column signal"),
    (lambda s: s.replace(",u,V,0.0", ",u,mm,0.0"), "column unit"),
    (lambda s: s.replace("0.5,75.0", "0.5,abc"), "column value"),
    (lambda s: s.replace("0.5,75.0", "nan,75.0"), "column time"),
    (lambda s: s.replace("0.5,75.0", "-0.5,75.0"), "negative time"),
    (lambda s: s.replace("1.0,70.5,SyntheticTool 1.0", "1.0,70.5,"), "digitizing_tool is empty"),
    (lambda s: s.replace("1.0,70.5,SyntheticTool 1.0", "1.0,70.5,Other"), "differs"),
    (lambda s: s.replace("Fig. 4,voltage,u,V,1.0,0.0,SyntheticTool 1.0\n", ""), "fewer than 2 points"),
    (lambda s: s.replace("0.5,75.0,", "0.5,75.0,x,"), "expected 7 fields"),
])
def test_digitized_loader_rejects_bad_files(tmp_path: Path, edit, message: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(edit(SYNTH))
    with pytest.raises(D.DigitizedFormatError, match=re.escape(message)):
        D.load_digitized(p)
