"""The study's design space: controller variants, the ranges of their settings, and a seeded space-filling sample.

Every range is log-uniform and is stated through the slope it gives at s = 0 (harness.study.rule.effective_slope),
because the rule says the slope is what decides: the exact bound on k_eff is about 1.06e-2 V/(m/s2) at 1 ms and
1.5e-2 at 10 ms (nominal plant), and the robustness bound for E = +0.3 is 7.6e-3. Each range spans about a decade
and a half on either side of those values, so that the sample sees both sides of the rule's bounds:

  phi_bl      5 .. 500 m/s2             k_sw = 0.157 V / phi_bl          3.1e-4 .. 3.1e-2
  u_Fm        0.01 .. 1 V               (36) peak
  w_phi       5 .. 5000 m/s2            sigma_phi = w_phi * b_hat, the tanh width on s; k_F = u_Fm / w_phi
                                        (1 ms report setting: w_phi = 50)         2e-6 .. 0.2
  k_gamma     1e-4 .. 1e-1 V/(m/s2)     gamma_m = k_gamma / b_hat, the sector slope of (21) with (24)/(25)

Variants: smc (phi_bl); fsmc (tanh law (36): phi_bl, u_Fm, w_phi); fsmc_sgn (tanh law with the paper's pure sgn in
(35), phi_bl = 0: only the fuzzy parameters u_Fm, w_phi are tuned, the reading of claim IIID-further-tuning); fsmc24
and fsmc25 ((21) with (24) or (25): phi_bl, k_gamma). These run fsmc.fmu (system excavator_axis).

The reaching-law variants run the design controller of designs/excavator.toml (dist/excavator.fmu, system
excavator_axis_laws; with the paper's law it reproduces fsmc.fmu's runs, tests/test_study_laws.py), on s = C e with
C = [100 20 1] of (32) and u_sw = h(s) / b_hat; sw(s) = sat(s / phi_bl), or sgn(s) where phi_bl = 0. Each range
is centred on the rule the law comes with:

  constant_rate     phi_bl, eta_V     h = -eta sw(s), eta = eta_V b_hat; eta_V 0.0157 .. 1.57 V, a decade either side
                                      of the gain of (35) at e = 0, v / (1 - epsilon) = 0.157 V (the rate the paper's
                                      bounds ask for at the surface); slope eta_V / phi_bl as SMC's
  exponential_rate  phi_bl, eta_V,    h = -eta sw(s) - k s, k = k_V b_hat; k_V 1e-4 .. 1e-1 V/(m/s2), the range of
                    k_V               k_gamma (a decade and a half either side of the rule's slope bounds); slope
                                      eta_V / phi_bl + k_V
  super_twisting    L, c_k1           h = -k1 |s|^(1/2) sgn(s) + v, v' = -k2 sgn(s); Levant's rule k1 = 1.5 sqrt(L),
                                      k2 = 1.1 L from the bound L on the rate of the matched disturbance, with k1
                                      scaled by c_k1 0.1 .. 10 (1 is the rule); L 1e3 .. 1e7 m/s4, two decades either
                                      side of that rate measured on the study's plants (99th percentile 1.3e4 ..
                                      6.9e5 m/s4, peaks 1.3e6 .. 7.1e6, under the report's boundary-layer SMC)
  discrete          qT, eps_d         s_k+1 = (1 - q T) s_k - eps T sgn(s_k) with T the cell's period; qT = q T
                                      0.01 .. 0.9 (inside the law's 0 < q T < 1); eps = eps_d 1e2 .. 1e6 m/s3, two
                                      decades either side of the matched disturbance's size (max |d| 3.2e3 .. 1.2e4
                                      m/s3 on those runs), which eps must exceed for the band eps T / (1 - q T) to hold
  discrete_bl       qT, eps_d, phi_bl the discrete law with sgn replaced by sat(s / phi_bl)

None of the reaching-law variants has a fuzzy term (fuzzy_mode 0): they are what the FSMC is measured against.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.study import rule

#: name -> (low, high) of each log-uniform factor.
RANGES: dict[str, tuple[float, float]] = {
    "phi_bl": (5.0, 500.0),
    "u_Fm": (0.01, 1.0),
    "w_phi": (5.0, 5000.0),
    "k_gamma": (1e-4, 1e-1),
    "eta_V": (0.0157, 1.57),
    "k_V": (1e-4, 1e-1),
    "L": (1e3, 1e7),
    "c_k1": (0.1, 10.0),
    "qT": (0.01, 0.9),
    "eps_d": (1e2, 1e6),
}
#: The systems the variants run on: fsmc.fmu, or the design controller of designs/excavator.toml.
PAPER_SYSTEM, LAWS_SYSTEM = "excavator_axis", "excavator_axis_laws"


@dataclass(frozen=True)
class Variant:
    """A controller variant: the controller choice (a [parameter_sets] entry of its system), its fuzzy_mode, the
    factors the study varies, the system it runs on, and its sampling stream (fixed per variant, so that adding a
    variant leaves the others' points unchanged)."""

    name: str
    controller: str
    fuzzy_mode: int
    factors: tuple[str, ...]
    stream: int
    phi_bl_fixed: float | None = None   # phi_bl when it is not a factor
    system: str = PAPER_SYSTEM


VARIANTS: dict[str, Variant] = {
    "smc": Variant("smc", "smc", 0, ("phi_bl",), 4),
    "fsmc": Variant("fsmc", "fsmc", 1, ("phi_bl", "u_Fm", "w_phi"), 0),
    "fsmc_sgn": Variant("fsmc_sgn", "fsmc", 1, ("u_Fm", "w_phi"), 3, phi_bl_fixed=0.0),
    "fsmc24": Variant("fsmc24", "fsmc", 2, ("phi_bl", "k_gamma"), 1),
    "fsmc25": Variant("fsmc25", "fsmc", 3, ("phi_bl", "k_gamma"), 2),
    "constant_rate": Variant("constant_rate", "constant_rate", 0, ("phi_bl", "eta_V"), 5, system=LAWS_SYSTEM),
    "exponential_rate": Variant("exponential_rate", "exponential_rate", 0, ("phi_bl", "eta_V", "k_V"), 6,
                                system=LAWS_SYSTEM),
    "super_twisting": Variant("super_twisting", "super_twisting", 0, ("L", "c_k1"), 7, phi_bl_fixed=0.0,
                              system=LAWS_SYSTEM),
    "discrete": Variant("discrete", "discrete", 0, ("qT", "eps_d"), 8, phi_bl_fixed=0.0, system=LAWS_SYSTEM),
    "discrete_bl": Variant("discrete_bl", "discrete", 0, ("qT", "eps_d", "phi_bl"), 9, system=LAWS_SYSTEM),
}
#: The reaching-law variants (system LAWS_SYSTEM).
LAW_VARIANTS = tuple(name for name, v in VARIANTS.items() if v.system == LAWS_SYSTEM)

#: Reference settings run alongside the sample: the paper's literal constants, the report's boundary layer, and the
#: centre of each reaching law's ranges (the settings of designs/excavator_<law>.toml).
REFERENCES: dict[str, tuple[str, dict]] = {
    "smc_literal": ("smc", {"phi_bl": 0.0}),
    "fsmc_literal": ("fsmc", {"phi_bl": 0.0, "u_Fm": 0.3, "w_phi": 100.0 / rule.B_HAT}),
    "smc_bl50": ("smc", {"phi_bl": 50.0}),
    "fsmc_bl50": ("fsmc", {"phi_bl": 50.0, "u_Fm": 0.3, "w_phi": 50.0}),
    "constant_rate_centre": ("constant_rate", {"phi_bl": 50.0, "eta_V": 0.157}),
    "exponential_rate_centre": ("exponential_rate", {"phi_bl": 50.0, "eta_V": 0.157, "k_V": 3e-3}),
    "super_twisting_centre": ("super_twisting", {"L": 1e5, "c_k1": 1.0}),
    "discrete_centre": ("discrete", {"qT": 0.1, "eps_d": 1e4}),
    "discrete_bl_centre": ("discrete_bl", {"qT": 0.1, "eps_d": 1e4, "phi_bl": 50.0}),
}


def controller_params(variant: Variant, factors: dict[str, float], period: float = 1e-3) -> dict[str, float | int]:
    """The controller's start values of one design point at controller period `period` [s]. fsmc.fmu: fuzzy_mode,
    phi_bl, and u_Fm, sigma_phi (= w_phi b_hat) or gamma_m (= k_gamma / b_hat) as the variant uses them. The
    reaching-law variants (excavator.fmu; switching_mode comes with the variant's parameter set): fuzzy_mode 0 and
    phi_bl[1], eta[1] = eta_V b_hat, k[1] = k_V b_hat, k1[1] = c_k1 1.5 sqrt(L), k2[1] = 1.1 L, q[1] = qT / period,
    eps[1] = eps_d and T_s = period, as the variant uses them."""
    if variant.system == LAWS_SYSTEM:
        return _law_params(variant, factors, period)
    out: dict[str, float | int] = {"fuzzy_mode": variant.fuzzy_mode,
                                   "phi_bl": factors.get("phi_bl", variant.phi_bl_fixed or 0.0)}
    if variant.fuzzy_mode == 1:
        out["u_Fm"] = factors["u_Fm"]
        out["sigma_phi"] = factors["w_phi"] * rule.B_HAT
    elif variant.fuzzy_mode in (2, 3):
        out["gamma_m"] = factors["k_gamma"] / rule.B_HAT
    return out


def _law_params(variant: Variant, factors: dict[str, float], period: float) -> dict[str, float | int]:
    """excavator.fmu start values of a reaching-law design point (controller_params)."""
    out: dict[str, float | int] = {"fuzzy_mode": 0,
                                   "phi_bl[1]": factors.get("phi_bl", variant.phi_bl_fixed or 0.0)}
    if "eta_V" in variant.factors:
        out["eta[1]"] = factors["eta_V"] * rule.B_HAT
    if "k_V" in variant.factors:
        out["k[1]"] = factors["k_V"] * rule.B_HAT
    if "L" in variant.factors:
        out["k1[1]"] = factors["c_k1"] * 1.5 * math.sqrt(factors["L"])
        out["k2[1]"] = 1.1 * factors["L"]
    if "qT" in variant.factors:
        out["q[1]"] = factors["qT"] / period
        out["eps[1]"] = factors["eps_d"]
        out["T_s"] = period
    return out


def design_slope(variant: Variant, factors: dict[str, float]) -> float:
    """k_eff of a design point [V/(m/s2)]: slope() of its fsmc.fmu parameters; for the reaching laws the slope of
    u_sw = h(s) / b_hat at s = 0 where the rule's model u = u_eq(x) - k s applies: eta_V / phi_bl (constant rate),
    eta_V / phi_bl + k_V (exponential rate); NaN for super-twisting (|s|^(1/2) has no finite slope at 0 and v is a
    state) and the discrete law (its u_eq is the one-step prediction, not (34)): the rule does not judge them."""
    if variant.system != LAWS_SYSTEM:
        return slope(controller_params(variant, factors))
    if variant.name == "constant_rate":
        return factors["eta_V"] / factors["phi_bl"]
    if variant.name == "exponential_rate":
        return factors["eta_V"] / factors["phi_bl"] + factors["k_V"]
    return math.nan


def slope(params: dict[str, float | int]) -> float:
    """k_eff of a design point's controller parameters (rule.effective_slope)."""
    return rule.effective_slope(rule.Gains(
        fuzzy_mode=int(params["fuzzy_mode"]), phi_bl=float(params["phi_bl"]), u_Fm=float(params.get("u_Fm", 0.3)),
        sigma_phi=float(params.get("sigma_phi", 100.0)), gamma_m=float(params.get("gamma_m", 0.0))))


def sample(variant: Variant, points: int, seed: int) -> list[dict[str, float]]:
    """`points` design points of the variant: a scrambled Latin hypercube (scipy.stats.qmc.LatinHypercube, seeded,
    one stream per variant: seed * 1000 + variant.stream) over its factors, mapped log-uniformly onto RANGES."""
    from scipy.stats import qmc  # here, not at the top: the command line imports this module for its VARIANTS

    if points < 1:
        return []
    dims = len(variant.factors)
    stream = seed * 1000 + variant.stream
    unit = qmc.LatinHypercube(d=dims, seed=np.random.default_rng(stream)).random(points)
    out = []
    for row in unit:
        point = {}
        for name, u in zip(variant.factors, row):
            lo, hi = RANGES[name]
            point[name] = float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
        out.append(point)
    return out
