"""The simulation check of the sampling rule: sweep the slope k_eff through the predicted bounds on the FMU loop.

SMC with a boundary layer, free-motion step at 1 ms and 10 ms, k_eff = gain(0)/phi_bl on a log grid; the plant's
input gain is set to b_hat (1 + E) by scaling K_v alone (b of (30) is proportional to K_v, no other entry of (29)
depends on it), for E in GAIN_ERRORS. Each run is classified as in harness.study.diagnosis; the observed threshold
is where 'oscillating' (or more than half of u's power above 20 Hz) starts.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from harness.inputs.scenarios import load_scenario
from harness.study import rule
from harness.study.diagnosis import classify_outcome
from harness.study.evaluate import RunSpec, evaluate
from harness.study.summary import observed_oscillation

GAIN_ERRORS = (-0.3, 0.0, 0.3)
CASES = {"1ms": "free_motion", "10ms": "free_motion_10ms"}
#: K_v of Table I (plant FMU start value) [m/(s.V)/sqrt(Pa)... as in model.toml].
K_V = 2.0e-5


def slopes(points: int) -> np.ndarray:
    """The k_eff grid: `points` log-spaced values from 3e-4 to 1e-1 V/(m/s2)."""
    return np.logspace(np.log10(3e-4), -1.0, points)


def run_check(points: int = 24, jobs: int | None = None) -> pd.DataFrame:
    """One run per (period, E, k_eff): columns period, E, k_eff, phi_bl, the metrics, outcome, oscillating,
    and the rule's exact interval (k_lo, k_hi), first-order bound and robustness bound at that (period, E)."""
    gain0 = rule.switching_gain_at_rest()
    rows, specs = [], []
    for period, name in CASES.items():
        scenario = load_scenario(name)
        for e in GAIN_ERRORS:
            interval = rule.stable_interval(scenario.controller_period, e)
            for k in slopes(points):
                rows.append({"period": period, "E": e, "k_eff": k, "phi_bl": gain0 / k,
                             "k_lo": interval[0] if interval else np.nan, "k_hi": interval[1] if interval else np.nan,
                             "k_first_order": rule.first_order_bound(scenario.controller_period, gain_error=e),
                             "k_robust": rule.robustness_bound(e)})
                specs.append(RunSpec(scenario, "smc", {"K_v": K_V * (1.0 + e)}, {"phi_bl": gain0 / k}))
    table = pd.DataFrame(rows)
    metrics = evaluate(specs, jobs=jobs)
    out = pd.concat([table, metrics], axis=1)
    out["outcome"] = [classify_outcome(r) for _, r in metrics.iterrows()]
    out["oscillating"] = observed_oscillation(out)
    return out


def thresholds(check: pd.DataFrame) -> pd.DataFrame:
    """Per (period, E): the predicted bounds, and the observed ones: the smallest k_eff of the grid that oscillated
    with every larger k_eff oscillating too (k_osc_observed), and the largest k_eff below it that did not
    (k_calm_observed); the true threshold lies between them."""
    rows = []
    for (period, e), g in check.groupby(["period", "E"], sort=True):
        g = g.sort_values("k_eff")
        osc = g["oscillating"].to_numpy()
        ks = g["k_eff"].to_numpy()
        calm_after = np.flatnonzero(~osc)
        first_osc = calm_after[-1] + 1 if calm_after.size else 0
        rows.append({"period": period, "E": e, "k_hi_exact": g["k_hi"].iloc[0], "k_lo_exact": g["k_lo"].iloc[0],
                     "k_first_order": g["k_first_order"].iloc[0], "k_robust": g["k_robust"].iloc[0],
                     "k_osc_observed": float(ks[first_osc]) if first_osc < len(ks) else np.nan,
                     "k_calm_observed": float(ks[first_osc - 1]) if first_osc > 0 else np.nan,
                     "calm_runs": int((~osc).sum()), "runs": len(g),
                     "failed_below": int(g["outcome"].isin(("end_stop",)).iloc[:first_osc].sum())})
    return pd.DataFrame(rows)
