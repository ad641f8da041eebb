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
and fsmc25 ((21) with (24) or (25): phi_bl, k_gamma).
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
}


@dataclass(frozen=True)
class Variant:
    """A controller variant: the harness controller choice, its fuzzy_mode, and the factors the study varies."""

    name: str
    controller: str
    fuzzy_mode: int
    factors: tuple[str, ...]
    phi_bl_fixed: float | None = None   # phi_bl when it is not a factor


VARIANTS: dict[str, Variant] = {
    "smc": Variant("smc", "smc", 0, ("phi_bl",)),
    "fsmc": Variant("fsmc", "fsmc", 1, ("phi_bl", "u_Fm", "w_phi")),
    "fsmc_sgn": Variant("fsmc_sgn", "fsmc", 1, ("u_Fm", "w_phi"), phi_bl_fixed=0.0),
    "fsmc24": Variant("fsmc24", "fsmc", 2, ("phi_bl", "k_gamma")),
    "fsmc25": Variant("fsmc25", "fsmc", 3, ("phi_bl", "k_gamma")),
}

#: Reference settings run alongside the sample: the paper's literal constants and the report's boundary layer.
REFERENCES: dict[str, tuple[str, dict]] = {
    "smc_literal": ("smc", {"phi_bl": 0.0}),
    "fsmc_literal": ("fsmc", {"phi_bl": 0.0, "u_Fm": 0.3, "w_phi": 100.0 / rule.B_HAT}),
    "smc_bl50": ("smc", {"phi_bl": 50.0}),
    "fsmc_bl50": ("fsmc", {"phi_bl": 50.0, "u_Fm": 0.3, "w_phi": 50.0}),
}


def controller_params(variant: Variant, factors: dict[str, float]) -> dict[str, float | int]:
    """fsmc.fmu start values of one design point: fuzzy_mode, phi_bl, and u_Fm, sigma_phi (= w_phi b_hat) or gamma_m
    (= k_gamma / b_hat) as the variant uses them."""
    out: dict[str, float | int] = {"fuzzy_mode": variant.fuzzy_mode,
                                   "phi_bl": factors.get("phi_bl", variant.phi_bl_fixed or 0.0)}
    if variant.fuzzy_mode == 1:
        out["u_Fm"] = factors["u_Fm"]
        out["sigma_phi"] = factors["w_phi"] * rule.B_HAT
    elif variant.fuzzy_mode in (2, 3):
        out["gamma_m"] = factors["k_gamma"] / rule.B_HAT
    return out


def slope(params: dict[str, float | int]) -> float:
    """k_eff of a design point's controller parameters (rule.effective_slope)."""
    return rule.effective_slope(rule.Gains(
        fuzzy_mode=int(params["fuzzy_mode"]), phi_bl=float(params["phi_bl"]), u_Fm=float(params.get("u_Fm", 0.3)),
        sigma_phi=float(params.get("sigma_phi", 100.0)), gamma_m=float(params.get("gamma_m", 0.0))))


def sample(variant: Variant, points: int, seed: int) -> list[dict[str, float]]:
    """`points` design points of the variant: a scrambled Latin hypercube (scipy.stats.qmc.LatinHypercube, seeded,
    one stream per variant) over its factors, mapped log-uniformly onto RANGES."""
    from scipy.stats import qmc  # here, not at the top: the command line imports this module for its VARIANTS

    if points < 1:
        return []
    dims = len(variant.factors)
    stream = seed * 1000 + sorted(VARIANTS).index(variant.name)
    unit = qmc.LatinHypercube(d=dims, seed=np.random.default_rng(stream)).random(points)
    out = []
    for row in unit:
        point = {}
        for name, u in zip(variant.factors, row):
            lo, hi = RANGES[name]
            point[name] = float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
        out.append(point)
    return out
