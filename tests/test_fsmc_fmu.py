"""The FSMC controller FMU against the control law of Ha, Nguyen, Rye, Durrant-Whyte (IEEE TIE 48(1), 2001),
re-derived here from the paper and NOT from model.c.

Equation numbers are the paper's:
  e = (x - x_ref, v - v_ref, a - a_ref)
  (32) s = e3 + c2 e2 + c1 e1
  (33) K_E = b^-1 [-a1, c1 - a2, c2 - a3]
  (34) u_eq = u_E + u_d = b^-1 [a1 x + (a2 - c1) v + (a3 - c2) a + c1 v_ref + c2 a_ref]
  (35) u_sw = -(v + sum_i (delta_i + eps |K_E,i|) |e_i|) / (1 - eps) * sgn(b s)      (sat(s/phi_bl) if phi_bl > 0)
  (36) u_F = -u_Fm tanh(b s / sigma_t)                                              fuzzy_mode 1
  (21) u_F = -gamma b s, gamma from (24) (fuzzy_mode 2) or (25) (fuzzy_mode 3)
  (28) u = u_eq + u_sw + u_F, saturated to +-u_max
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

import numpy as np
import pytest

from fmu_helpers import SRC, FMUInstance, model_description, start_values

INPUTS = ("x_ref", "v_ref", "a_ref", "x", "v", "a")
OUTPUTS = ("u", "u_eq", "u_sw", "u_fuzzy", "s")
VOLTAGE_OUTPUTS = ("u", "u_eq", "u_sw", "u_fuzzy")
REL_TOL = 1e-12
ABS_TOL_V = 1e-9
STEP = 1e-3
SEED = 20010148  # fixed: IEEE TIE vol. 48 no. 1, 2001
N_DRAWS = 400


# ------------------------------------------------------------------------------------------------ reference law


def sgn(value: float) -> float:
    """Signum with sgn(0) = 0."""
    return 1.0 if value > 0 else (-1.0 if value < 0 else 0.0)


def sat(value: float) -> float:
    """Unit saturation."""
    return max(-1.0, min(1.0, value))


@dataclass(frozen=True)
class Expected:
    """The paper's control law evaluated at one input vector."""

    u: float
    u_eq: float
    u_sw: float
    u_fuzzy: float
    s: float
    s_scale: float  # sum of |terms| of (32): the scale of the rounding error in s
    u_eq_via_gain: float  # -K_E e + u_d, the unexpanded form of (34)


def gamma_24_25(p: dict[str, float], s: float, ds: float | None) -> float:
    """Fuzzy weighting gamma: (24) when s * Delta s != 0, else (25) (also when no Delta s exists yet)."""
    mu_s_large = 1.0 - math.exp(-abs(s) / p["sigma_s"])  # (22a)
    if ds is None or s * ds == 0:
        return p["gamma_m"] * mu_s_large  # (25)
    if s * ds > 0:  # deviating from the surface: |Delta s| large -> gamma large
        return p["gamma_m"] * mu_s_large * (1.0 - math.exp(-abs(ds) / p["sigma_ds"]))
    return p["gamma_m"] * mu_s_large * math.exp(-abs(ds) / p["sigma_ds"])  # approaching: large -> small


def control_law(p: dict[str, float], inp: dict[str, float], s_prev: float | None) -> Expected:
    """The FSMC law of Section III-B for the current inputs; s_prev is s latched at the previous doStep."""
    b = p["b_hat"]
    a1, a2, a3 = p["a1_hat"], p["a2_hat"], p["a3_hat"]
    c1, c2 = p["c1"], p["c2"]
    e = (inp["x"] - inp["x_ref"], inp["v"] - inp["v_ref"], inp["a"] - inp["a_ref"])
    s = e[2] + c2 * e[1] + c1 * e[0]  # (32)
    s_scale = abs(e[2]) + abs(c2 * e[1]) + abs(c1 * e[0])
    k_e = (-a1 / b, (c1 - a2) / b, (c2 - a3) / b)  # (33)
    u_eq = (a1 * inp["x"] + (a2 - c1) * inp["v"] + (a3 - c2) * inp["a"]
            + c1 * inp["v_ref"] + c2 * inp["a_ref"]) / b  # (34)
    u_d = (a3 * inp["a_ref"] + a2 * inp["v_ref"] + a1 * inp["x_ref"]) / b  # steady-state control below (29)
    u_eq_via_gain = -(k_e[0] * e[0] + k_e[1] * e[1] + k_e[2] * e[2]) + u_d
    delta = (p["delta1"], p["delta2"], p["delta3"])
    eps = p["epsilon"]
    gain = (p["v_bound"] + sum((delta[i] + eps * abs(k_e[i])) * abs(e[i]) for i in range(3))) / (1.0 - eps)
    direction = sat(s / p["phi_bl"]) if p["phi_bl"] > 0 else sgn(b * s)
    u_sw = -gain * direction  # (35)
    mode = int(p["fuzzy_mode"])
    if mode == 0:
        u_fuzzy = 0.0
    elif mode == 1:
        u_fuzzy = -p["u_Fm"] * math.tanh(b * s / p["sigma_phi"])  # (36)
    elif mode == 2:
        ds = None if s_prev is None else s - s_prev
        u_fuzzy = -gamma_24_25(p, s, ds) * b * s  # (21) + (24)
    elif mode == 3:
        u_fuzzy = -gamma_24_25(p, s, None) * b * s  # (21) + (25)
    else:
        raise ValueError(mode)
    u = min(max(u_eq + u_sw + u_fuzzy, -p["u_max"]), p["u_max"])  # (28) + valve saturation
    return Expected(u, u_eq, u_sw, u_fuzzy, s, s_scale, u_eq_via_gain)


def assert_matches(got: dict[str, float], exp: Expected, context: str) -> None:
    """FMU outputs equal the reference: relative 1e-12, or 1e-9 V absolute; s relative to its terms' scale."""
    for name in VOLTAGE_OUTPUTS:
        want = getattr(exp, name)
        assert math.isfinite(got[name]), f"{context}: {name} = {got[name]}"
        assert abs(got[name] - want) <= max(REL_TOL * abs(want), ABS_TOL_V), \
            f"{context}: {name} = {got[name]!r}, paper gives {want!r} (diff {got[name] - want:.3g})"
    assert abs(got["s"] - exp.s) <= REL_TOL * max(abs(exp.s), exp.s_scale, 1e-300), \
        f"{context}: s = {got['s']!r}, paper gives {exp.s!r}"


# ------------------------------------------------------------------------------------------------ inputs


def draw_inputs(rng: np.random.Generator, p: dict[str, float], n: int) -> list[dict[str, float]]:
    """n input vectors at realistic scales: positions 0..0.44 m, velocities +-0.5 m/s, accelerations +-50 m/s2.

    A quarter lie near s = 0 (|s| from 1e-9 to 1 m/s2), a sixth are small perturbations of the previous draw
    (|Delta s| comparable to sigma_ds, so (24)'s exp factor is neither 0 nor 1), and every 25th repeats the
    previous draw exactly (Delta s = 0)."""
    draws: list[dict[str, float]] = []
    while len(draws) < n:
        kind = rng.random()
        if draws and len(draws) % 25 == 0:
            draws.append(dict(draws[-1]))
            continue
        if draws and kind < 1 / 6:
            prev = draws[-1]
            d = dict(prev)
            d["a"] = prev["a"] + rng.normal(0.0, 0.05)
            d["x"] = min(max(prev["x"] + rng.normal(0.0, 2e-5), 0.0), 0.44)
            draws.append(d)
            continue
        d = {"x_ref": rng.uniform(0.0, 0.44), "x": rng.uniform(0.0, 0.44),
             "v_ref": rng.uniform(-0.5, 0.5), "v": rng.uniform(-0.5, 0.5),
             "a_ref": rng.uniform(-50.0, 50.0), "a": rng.uniform(-50.0, 50.0)}
        if kind < 1 / 6 + 1 / 4:  # near the sliding surface: solve (32) for a
            for _ in range(100):
                tiny = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-9.0, 0.0)
                a = d["a_ref"] - p["c2"] * (d["v"] - d["v_ref"]) - p["c1"] * (d["x"] - d["x_ref"]) + tiny
                if abs(a) <= 50.0:
                    d["a"] = a
                    break
                d["x"] = min(max(d["x_ref"] + rng.uniform(-0.2, 0.2), 0.0), 0.44)
                d["v"] = rng.uniform(-0.5, 0.5)
        draws.append(d)
    return draws


def default_params() -> dict[str, float]:
    """The FSMC FMU's parameter start values from its modelDescription.xml."""
    md = model_description("fsmc")
    return {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}


def read_outputs(fmu: FMUInstance) -> dict[str, float]:
    """u, u_eq, u_sw, u_fuzzy, s in one fmi2GetReal call."""
    return dict(zip(OUTPUTS, fmu.get_many(OUTPUTS)))


def run_sweep(params: dict[str, float], draws: list[dict[str, float]], label: str) -> int:
    """Feed draws one per doStep and compare every output; returns how many draws saturated u."""
    overrides = {k: v for k, v in params.items() if v != default_params()[k]}
    saturated = 0
    with FMUInstance("fsmc") as fmu:
        fmu.initialize(overrides)
        s_prev: float | None = None
        for k, inp in enumerate(draws):
            fmu.set(**inp)
            got = read_outputs(fmu)
            exp = control_law(params, inp, s_prev)
            assert_matches(got, exp, f"{label}, draw {k}, inputs {inp}")
            saturated += abs(got["u"]) == params["u_max"]
            fmu.do_step(STEP)
            s_prev = exp.s
        assert not fmu.errors(), fmu.errors()
    return saturated


# ------------------------------------------------------------------------------------------------ tests


def test_reference_law_is_self_consistent() -> None:
    """(34) equals -K_E e + u_d with K_E of (33): guards the test's own transcription of the paper."""
    p = default_params()
    for inp in draw_inputs(np.random.default_rng(SEED + 1), p, 200):
        exp = control_law(p, inp, None)
        assert exp.u_eq == pytest.approx(exp.u_eq_via_gain, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("phi_bl", [0.0, 0.5], ids=["sgn", "boundary_layer"])
@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_outputs_equal_paper_formulas(mode: int, phi_bl: float) -> None:
    """Several hundred seeded random input vectors, every fuzzy_mode, pure sgn and boundary layer."""
    params = default_params() | {"fuzzy_mode": mode, "phi_bl": phi_bl}
    draws = draw_inputs(np.random.default_rng(SEED), params, N_DRAWS)
    near_surface = sum(abs(control_law(params, d, None).s) < 1e-3 for d in draws)
    assert near_surface >= 40, "the draws must exercise the neighbourhood of s = 0"
    run_sweep(params, draws, f"mode {mode}, phi_bl {phi_bl}")


@pytest.mark.parametrize("trial", range(4))
def test_outputs_with_random_parameters(trial: int) -> None:
    """Non-default tunable parameters (including a small u_max that saturates) per mode: catches swapped
    or ignored parameters that the defaults would hide."""
    rng = np.random.default_rng(SEED + 100 + trial)
    base = default_params()
    params = dict(base)
    for name in ("a1_hat", "a2_hat", "a3_hat", "b_hat", "delta1", "delta2", "delta3", "gamma_m"):
        params[name] = base[name] * rng.uniform(0.5, 2.0)
    params |= {"c1": rng.uniform(20.0, 400.0), "c2": rng.uniform(5.0, 60.0), "epsilon": rng.uniform(0.0, 0.9),
               "v_bound": rng.uniform(0.0, 0.5), "u_Fm": rng.uniform(0.05, 1.0), "sigma_phi": rng.uniform(10.0, 1e6),
               "sigma_s": rng.uniform(0.1, 10.0), "sigma_ds": rng.uniform(0.01, 1.0),
               "phi_bl": [0.0, rng.uniform(0.01, 5.0)][trial % 2], "u_max": rng.uniform(0.2, 0.8)}
    saturated = 0
    for mode in range(4):
        params["fuzzy_mode"] = mode
        draws = draw_inputs(np.random.default_rng(SEED + 200 + trial), params, 120)
        saturated += run_sweep(params, draws, f"trial {trial}, mode {mode}, params {params}")
    assert saturated > 0, "a small u_max must saturate some draws"


def test_zero_error_gives_zero_switching_and_fuzzy_control() -> None:
    """On the surface with e = 0 exactly: s = 0, sgn(0) = 0 so u_sw = 0, u_F = 0 in every mode, u = u_eq."""
    p = default_params()
    inp = {"x_ref": 0.2, "v_ref": 0.1, "a_ref": -3.0, "x": 0.2, "v": 0.1, "a": -3.0}
    for mode in range(4):
        with FMUInstance("fsmc") as fmu:
            fmu.initialize({"fuzzy_mode": mode, **inp})
            got = read_outputs(fmu)
            assert got["s"] == 0.0 and got["u_sw"] == 0.0 and got["u_fuzzy"] == 0.0
            assert got["u"] == got["u_eq"]
            assert_matches(got, control_law(p | {"fuzzy_mode": mode}, inp, None), f"mode {mode}")
            assert got["u_eq"] != 0.0


def test_direct_feedthrough_without_stepping() -> None:
    """Setting any one input changes the outputs at once (no doStep), to the paper's values."""
    p = default_params()
    inp = {"x_ref": 0.07, "v_ref": 0.01, "a_ref": 0.5, "x": 0.144, "v": 0.02, "a": 1.0}
    with FMUInstance("fsmc") as fmu:
        fmu.initialize(inp)
        before = read_outputs(fmu)
        assert_matches(before, control_law(p, inp, None), "initial")
        for name, delta in zip(INPUTS, (0.01, 0.05, 2.0, -0.02, -0.1, 3.0)):
            inp[name] += delta
            fmu.set(**{name: inp[name]})
            after = read_outputs(fmu)
            assert_matches(after, control_law(p, inp, None), f"after setting {name}")
            assert after["s"] != before["s"], f"s did not follow {name}"
            assert after["u"] != before["u"], f"u did not follow {name}"
            before = after
        assert fmu.time == 0.0


def test_mode2_delta_s_latched_at_do_step() -> None:
    """fuzzy_mode 2: Delta s is s now minus s latched at the previous doStep; set/get do not move the latch."""
    p = default_params() | {"fuzzy_mode": 2}
    base = {"x_ref": 0.07, "v_ref": 0.0, "a_ref": 0.0, "x": 0.144, "v": 0.0, "a": 0.0}

    def with_s_offset(ds: float, src: dict[str, float]) -> dict[str, float]:
        return src | {"a": src["a"] + ds}  # (32): ds/da = 1

    def fuzzy(fmu: FMUInstance) -> float:
        return read_outputs(fmu)["u_fuzzy"]

    with FMUInstance("fsmc") as fmu:
        fmu.initialize({"fuzzy_mode": 2, **base})
        s_a = control_law(p, base, None).s
        assert s_a > 1.0
        # before the first doStep there is no Delta s: (25)
        assert fuzzy(fmu) == pytest.approx(control_law(p | {"fuzzy_mode": 3}, base, None).u_fuzzy, rel=1e-12)
        fmu.do_step(STEP)  # latches s_a
        # deviating (s * Delta s > 0) with |Delta s| ~ sigma_ds
        inp_b = with_s_offset(0.04, base)
        fmu.set(**inp_b)
        exp_b = control_law(p, inp_b, s_a)
        assert_matches(read_outputs(fmu), exp_b, "deviating")
        g24 = gamma_24_25(p, exp_b.s, exp_b.s - s_a)
        g25 = gamma_24_25(p, exp_b.s, None)
        assert 0.2 < g24 / g25 < 0.9, "the case must discriminate (24) from (25)"
        # setting other inputs without stepping: still relative to s_a (approaching, s * Delta s < 0)
        inp_c = with_s_offset(-0.03, base)
        fmu.set(**inp_c)
        assert_matches(read_outputs(fmu), control_law(p, inp_c, s_a), "approaching, same latch")
        assert fuzzy(fmu) == fuzzy(fmu), "reading must not move the latch"
        fmu.do_step(STEP)  # latches s_c
        s_c = control_law(p, inp_c, None).s
        inp_d = with_s_offset(0.01, inp_c)
        fmu.set(**inp_d)
        assert_matches(read_outputs(fmu), control_law(p, inp_d, s_c), "after second latch")
        fmu.do_step(STEP)  # latches s_d; no input change -> Delta s = 0 -> (25)
        exp_zero = control_law(p | {"fuzzy_mode": 3}, inp_d, None)
        assert fuzzy(fmu) == pytest.approx(exp_zero.u_fuzzy, rel=1e-12)
        # fuzzy_mode is tunable: switching to 3 uses (25) regardless of the latch
        fmu.set(**with_s_offset(0.02, inp_d))
        assert fuzzy(fmu) != pytest.approx(control_law(p | {"fuzzy_mode": 3}, with_s_offset(0.02, inp_d),
                                                        None).u_fuzzy, rel=1e-6)
        fmu.set(fuzzy_mode=3)
        assert fuzzy(fmu) == pytest.approx(control_law(p | {"fuzzy_mode": 3}, with_s_offset(0.02, inp_d),
                                                       None).u_fuzzy, rel=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_saturation_at_u_max(sign: float) -> None:
    """u is clipped to exactly +-u_max; the components u_eq, u_sw, u_fuzzy are reported unclipped."""
    p = default_params() | {"u_max": 0.25}
    inp = {"x_ref": 0.2, "v_ref": 0.0, "a_ref": 0.0, "x": 0.2 - sign * 0.15, "v": -sign * 0.3, "a": -sign * 20.0}
    with FMUInstance("fsmc") as fmu:
        fmu.initialize({"u_max": 0.25, **inp})
        got = read_outputs(fmu)
        exp = control_law(p, inp, None)
        assert_matches(got, exp, "saturated")
        total = got["u_eq"] + got["u_sw"] + got["u_fuzzy"]
        assert sign * total > 0.25
        assert got["u"] == sign * 0.25
        fmu.set(u_max=10.0)  # tunable in step mode
        assert read_outputs(fmu)["u"] == pytest.approx(total, rel=1e-12)


def plant_table_i() -> dict[str, float]:
    """Table I parameter defaults as declared in the plant's model.toml (SI)."""
    raw = tomllib.loads((SRC / "hydraulic_axis" / "model.toml").read_text(encoding="utf-8"))
    return {v["name"]: float(v["start"]) for v in raw["variable"] if v["causality"] == "parameter"}


def test_default_parameters_follow_equation_30_and_section_iii_c() -> None:
    """a1..a3, b_hat by (30) from Table I; delta_i = 0.3 a_i/b (Section III-C); c1, c2 from eigenvalues
    {-10, -10}; eps = 0.3, v = 0.11, sigma_t = 100, u_Fm = 0.3; phi_bl = 0 (pure sgn) and fuzzy_mode 1 ((36))."""
    t = plant_table_i()
    beta, area, stroke, mass = t["beta"], t["A_p"], t["L"], t["M"]
    a1 = 4 * beta / (area * stroke) * t["C_ip"] / mass * t["G"]
    a2 = 4 * beta / stroke * area / mass + 4 * beta / (area * stroke) * t["C_ip"] / mass * t["B_v"] + t["G"] / mass
    a3 = 4 * beta * t["C_ip"] / (area * stroke) + t["B_v"] / mass
    b = 4 * beta / stroke * t["C_d"] / mass * t["K_v"] * math.sqrt(t["P_s"] / t["rho"])
    # lambda^2 + c2 lambda + c1 = (lambda + 10)^2
    expected = {"a1_hat": a1, "a2_hat": a2, "a3_hat": a3, "b_hat": b, "delta1": 0.3 * a1 / b,
                "delta2": 0.3 * a2 / b, "delta3": 0.3 * a3 / b, "c1": 100.0, "c2": 20.0, "epsilon": 0.3,
                "v_bound": 0.11, "sigma_phi": 100.0, "u_Fm": 0.3, "phi_bl": 0.0}
    declared = start_values("fsmc")
    with FMUInstance("fsmc") as fmu:  # the values the binary actually starts with
        fmu.slave.setupExperiment(startTime=0.0)
        fmu.slave.enterInitializationMode()  # fmi2GetReal is not allowed before this
        actual = {name: fmu.get(name) for name in expected}
        assert fmu.get("fuzzy_mode") == 1
    for name, want in expected.items():
        assert declared[name] == pytest.approx(want, rel=1e-12, abs=0.0), name
        assert actual[name] == pytest.approx(want, rel=1e-12, abs=0.0), name
    # gamma_m's documented choice: -gamma_m b s reaches u_Fm at |s| = 7.4 m/s2
    assert declared["gamma_m"] == pytest.approx(declared["u_Fm"] / (b * 7.4), rel=1e-12)


def test_model_structure_outputs_depend_on_all_six_inputs() -> None:
    """ModelStructure/Outputs lists every output, each depending on exactly the six inputs."""
    md = model_description("fsmc")
    outputs = {o.variable.name: o for o in md.outputs}
    assert set(outputs) == set(OUTPUTS)
    for name, unknown in outputs.items():
        assert {d.name for d in unknown.dependencies} == set(INPUTS), name
    assert {v.name for v in md.modelVariables if v.causality == "input"} == set(INPUTS)
    assert {u.variable.name for u in md.initialUnknowns} == set(OUTPUTS)
