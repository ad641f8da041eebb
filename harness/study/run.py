"""The design-space study: build the runs, evaluate them, reduce them to one row per design point.

A design point is one variant (harness.study.space.VARIANTS) with one setting of its factors, at one controller
period (1 ms or 10 ms) and in one scenario (free motion or digging). It is run on the nominal plant and on `draws`
draws of digging's +-30 % [sweep] (the ones with the largest and smallest input-gain error E = b/b_hat - 1 first:
the diagnosis shows E is what decides) and, with `vertices`, on the vertices of the set of plants the design assumes
in K_v and C_d (matched_vertices: the sweep's box cut by the matching bound |E| <= epsilon of (3b)) and on the box's
raw corners (box_corners), a second judgement. Its objectives are the worst over the nominal plant, the draws and
the matched vertices:

  chattering: u_total_variation [V/s] and u_hf_power_fraction [-]   tracking: iae [m s] and settling_time [s]

and it is *robust* when no run on those plants failed (harness.study.diagnosis.FAILED: incomplete, end stop or a
sustained oscillation); robust_on_box_corners judges the nominal plant, the draws and the 4 raw box corners instead. Fronts are taken over the robust points only: "at equal robustness".

The digging scenario is run for one 4 s period of its square wave (the loaded cutting stroke and the return), half
its 8 s file duration, to halve the study's cost; both edges are in it.
"""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np
import pandas as pd

from harness.inputs.scenarios import Scenario, load_scenario
from harness.analysis.robust_set import relative_box, vertex_plants
from harness.analysis.sweep import TABLE_I, matrix_entries, nominal_parameters, worker_pool
from harness.study import rule, space
from harness.study.diagnosis import FAILED, bounded_failure, classify_outcome, draw_table
from harness.study.evaluate import RunSpec, evaluate

#: (scenario label, controller period label) -> scenario file.
SCENARIOS = {("free_motion", "1ms"): "free_motion", ("free_motion", "10ms"): "free_motion_10ms",
             ("digging", "1ms"): "digging", ("digging", "10ms"): "digging_10ms"}
PERIODS = {"1ms": 1e-3, "10ms": 1e-2}
#: The digging runs of the study last one period of the square reference.
DIGGING_DURATION = 4.0
OBJECTIVES = ("u_total_variation", "u_hf_power_fraction", "iae", "settling_time")


def study_scenario(label: str, period: str) -> Scenario:
    """The scenario of a (label, period) cell; digging shortened to DIGGING_DURATION."""
    scenario = load_scenario(SCENARIOS[(label, period)])
    if label == "digging":
        scenario = dataclasses.replace(scenario, duration=DIGGING_DURATION)
    return scenario


def study_plants(draws: int, vertices: bool = False) -> pd.DataFrame:
    """Plant 0 (nominal, E = 0) and `draws` draws of digging's [sweep], ordered largest E, smallest E, then the
    remaining draws spread evenly in E, and with `vertices` the matched_vertices() (kind vertex) and then the
    box_corners() that are not among them (kind box_corner, outside the matching bound); columns plant, kind
    (nominal, draw, vertex, box_corner), E, params (the plant start values) and box_corner (the plant is one of the
    4 raw corners of the box)."""
    table = draw_table(load_scenario("digging")).sort_values("E").reset_index(drop=True)
    order: list[int] = []
    if draws >= 1:
        order.append(len(table) - 1)
    if draws >= 2:
        order.append(0)
    if draws > 2:
        rest = [i for i in np.linspace(0, len(table) - 1, draws).round().astype(int) if i not in order]
        order += rest[:draws - len(order)]
    rows = [{"plant": 0, "kind": "nominal", "E": 0.0, "params": {}, "box_corner": False}]
    rows += [{"plant": j + 1, "kind": "draw", "E": float(table.E[i]), "params": table.params[i], "box_corner": False}
             for j, i in enumerate(order)]
    if vertices:
        corners = box_corners()
        keys = [_key(c["params"]) for c in corners]
        matched = matched_vertices()
        rows += [{"plant": len(rows) + j, "kind": "vertex", **v, "box_corner": _key(v["params"]) in keys}
                 for j, v in enumerate(matched)]
        inside = {_key(v["params"]) for v in matched}
        outside = [c for c in corners if _key(c["params"]) not in inside]
        rows += [{"plant": len(rows) + j, "kind": "box_corner", **c, "box_corner": True} for j, c in enumerate(outside)]
    return pd.DataFrame(rows)


def _key(params: dict) -> tuple:
    """A plant's parameters as a hashable key, rounded to 12 significant digits (a vertex on a box corner)."""
    return tuple(sorted((k, float(f"{v:.12g}")) for k, v in params.items()))


#: The parameters of the study's vertices: the two that move only the input gain b of (29) (by (30) b is
#: proportional to C_d K_v; neither enters a1, a2, a3).
VERTEX_PARAMETERS = ("K_v", "C_d")


def _gain_setup() -> tuple[dict[str, float], float, float]:
    """The nominal parameters, b_hat of (29) by (30), and digging's [sweep] variation."""
    sweep = load_scenario("digging").sweep
    nominal = nominal_parameters(tuple(dict.fromkeys(TABLE_I + sweep.parameters)))
    return nominal, matrix_entries(nominal)[3], sweep.variation


def _plant(nominal: dict[str, float], b_hat: float, params: dict[str, float]) -> dict:
    """{"E": b / b_hat - 1 by (30), "params": params}."""
    return {"E": float(matrix_entries({**nominal, **params})[3] / b_hat - 1.0), "params": dict(params)}


def box_corners() -> list[dict]:
    """The 2^2 raw corners of digging's [sweep] box in VERTEX_PARAMETERS (each nominal * (1 -+ variation), the other
    parameters nominal), in harness.analysis.robust_set.full_factorial order: E = b / b_hat - 1 and the params.
    Two of them leave the matching bound (E = 0.7^2 - 1 and 1.3^2 - 1 for a 30 % box)."""
    nominal, b_hat, variation = _gain_setup()
    low, high = relative_box(VERTEX_PARAMETERS, nominal, variation)
    return [_plant(nominal, b_hat, plant.params) for plant in vertex_plants(VERTEX_PARAMETERS, low, high)]


def matched_vertices() -> list[dict]:
    """The vertices of the plants the design assumes in VERTEX_PARAMETERS: digging's [sweep] box (each nominal *
    (1 -+ variation)) intersected with the matching bound the sweep's draws keep, |E| <= epsilon = variation with
    E = b / b_hat - 1 (condition (3b); harness.analysis.sweep.draw_parameters). By (30) b is proportional to
    C_d K_v, so in the relative coordinates x = K_v / K_v_hat, y = C_d / C_d_hat the bound is
    1 - epsilon <= x y <= 1 + epsilon: the vertices are the box corners inside it and the points where the two
    hyperbolas x y = 1 -+ epsilon cross the box's edges (between two such crossings the set's edge is the
    hyperbola itself, on which E is +-epsilon throughout). Ordered counter-clockwise around the nominal plant,
    starting at the smallest angle; E and the params as in box_corners()."""
    nominal, b_hat, eps = _gain_setup()
    x_name, y_name = VERTEX_PARAMETERS
    lo, hi = 1.0 - eps, 1.0 + eps
    tol = 1e-12
    points: list[tuple[float, float]] = [(x, y) for x in (lo, hi) for y in (lo, hi)
                                         if 1.0 - eps - tol <= x * y <= 1.0 + eps + tol]
    for product in (1.0 - eps, 1.0 + eps):
        for edge in (lo, hi):
            other = product / edge
            if lo - tol <= other <= hi + tol:
                points += [(edge, other), (other, edge)]
    unique: list[tuple[float, float]] = []
    for pt in points:
        if not any(abs(pt[0] - q[0]) < 1e-9 and abs(pt[1] - q[1]) < 1e-9 for q in unique):
            unique.append(pt)
    unique.sort(key=lambda q: np.arctan2(q[1] - 1.0, q[0] - 1.0) % (2 * np.pi))
    return [_plant(nominal, b_hat, {x_name: nominal[x_name] * x, y_name: nominal[y_name] * y}) for x, y in unique]


@dataclasses.dataclass
class StudyPlan:
    """Everything the study runs: one row per run (design, variant, period, scenario, plant, the factors, the
    controller parameters, k_eff) and the specs in the same order."""

    runs: pd.DataFrame
    specs: list[RunSpec]


def plan(points: int, seed: int, variants: Sequence[str] = tuple(space.VARIANTS), periods: Sequence[str] = ("1ms", "10ms"),
         scenarios: Sequence[str] = ("free_motion", "digging"), draws: int = 2, references: bool = True,
         vertices: bool = False) -> StudyPlan:
    """`points` sampled design points per variant (space.sample, the same points at every period and scenario),
    plus the space.REFERENCES settings of the chosen variants, each on every plant of study_plants(draws, vertices).
    A variant runs on its system (space.Variant.system): the cell's scenario with that system."""
    plants = study_plants(draws, vertices)
    cells = {(sc, pe): study_scenario(sc, pe) for pe in periods for sc in scenarios}
    systems = {space.VARIANTS[name].system for name in variants}
    on_system = {(key, system): scenario if system == scenario.system else dataclasses.replace(scenario, system=system)
                 for key, scenario in cells.items() for system in systems}
    designs: list[tuple[str, str, dict, dict]] = []  # design, variant, factors shown, factors run
    for name in variants:
        for i, factors in enumerate(space.sample(space.VARIANTS[name], points, seed)):
            designs.append((f"{name}-{i}", name, factors, factors))
    if references:
        for ref, (name, factors) in space.REFERENCES.items():
            if name in variants:
                paper = space.VARIANTS[name].system == space.PAPER_SYSTEM
                run_factors = {"phi_bl": 0.0, **factors} if paper else factors
                designs.append((ref, name, factors, run_factors))
    rows, specs = [], []
    for (sc, pe) in cells:
        for design, name, factors, run_factors in designs:
            variant = space.VARIANTS[name]
            params = space.controller_params(variant, run_factors, PERIODS[pe])
            k = space.design_slope(variant, run_factors)
            scenario = on_system[((sc, pe), variant.system)]
            shown = {f: factors.get(f, np.nan) for f in space.RANGES}
            for plant in plants.itertuples():
                rows.append({"design": design, "variant": name, "period": pe, "scenario": sc, "plant": plant.plant,
                             "kind": plant.kind, "box_corner": plant.box_corner, "E": plant.E, **shown, "k_eff": k,
                             "fuzzy_mode": params["fuzzy_mode"]})
                specs.append(RunSpec(scenario, variant.controller, dict(plant.params), dict(params)))
    return StudyPlan(pd.DataFrame(rows), specs)


def rule_prediction(runs: pd.DataFrame) -> pd.Series:
    """The rule's verdict for each run, from the exact stable interval (k_lo, k_hi) of the sampled linear loop
    (rule.stable_interval, moving piston) at the run's period and input-gain error E: 'stable' inside it,
    'oscillates' above k_hi (or with no stable interval and k_eff above the robustness bound), 'drifts' below k_lo
    (the residual of an overestimated u_eq wins inside the boundary layer); 'n/a' where k_eff is NaN (a law the
    rule does not model: space.design_slope)."""
    cache: dict[tuple[str, float], tuple[float, float] | None] = {}
    out = []
    for r in runs.itertuples():
        if np.isnan(r.k_eff):
            out.append("n/a")
            continue
        key = (r.period, round(r.E, 6))
        if key not in cache:
            cache[key] = rule.stable_interval(PERIODS[r.period], r.E)
        interval = cache[key]
        if interval is not None and interval[0] < r.k_eff < interval[1]:
            out.append("stable")
        elif (interval is not None and r.k_eff >= interval[1]) or (
                interval is None and r.k_eff > rule.robustness_bound(r.E)):
            out.append("oscillates")
        else:
            out.append("drifts")
    return pd.Series(out, index=runs.index)


def execute(study: StudyPlan, jobs: int | None = None, chunk: int = 400, progress: bool = True,
            engine: str = "native") -> pd.DataFrame:
    """Evaluate every run by `engine` (in chunks of `chunk`; the Python engine with one pool for all) and join the plan with the metrics, the outcome
    (diagnosis.classify_outcome), 'failed' and the rule's prediction ('rule', and 'rule_stable' = 'rule' is
    'stable')."""
    pool = worker_pool(jobs) if engine == "python" else None
    parts = []
    started = time.perf_counter()
    try:
        for start in range(0, len(study.specs), chunk):
            parts.append(evaluate(study.specs[start:start + chunk], pool=pool, jobs=jobs, engine=engine))
            if progress:
                done = start + len(parts[-1])
                print(f"  study: {done}/{len(study.specs)} runs, {time.perf_counter() - started:.0f} s", flush=True)
    finally:
        if pool is not None:
            pool.shutdown()
    metrics = pd.concat(parts, ignore_index=True)
    runs = pd.concat([study.runs.reset_index(drop=True), metrics], axis=1)
    runs["outcome"] = [classify_outcome(r) for _, r in metrics.iterrows()]
    runs["failed"] = runs["outcome"].isin(FAILED)
    runs["failed_bounded"] = [bounded_failure(o, e) for o, e in zip(runs["outcome"], runs["tail_max_error"])]
    runs["rule"] = rule_prediction(runs)
    runs["rule_stable"] = runs["rule"] == "stable"
    return runs


def designs_table(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (design, period, scenario): the factors, k_eff, the worst over the judged plants (the nominal
    plant, the draws and the matched vertices; not the box corners outside the matching bound) of each objective,
    the nominal plant's objectives (suffix _nominal), 'robust' (no judged plant failed), 'reference' (a
    space.REFERENCES setting, not a sampled point), plants failed, and the rule's verdict for the worst plant
    (rule_stable: all judged plants predicted stable). With vertices also robust_on_matched_vertices (= robust),
    robust_on_box_corners (no run failed on the nominal plant, the draws and the 4 raw box corners),
    robust_without_vertices (the nominal plant and the draws alone), failed_vertices (matched vertices failed) and
    failed_box_corners. robust_bounded: no judged plant failed in the bounded reading (diagnosis.bounded_failure:
    an oscillation of s with at most 1 mm of late position error is not a failure)."""
    keys = ["design", "variant", "period", "scenario"]
    judged = runs[runs["kind"] != "box_corner"] if "kind" in runs else runs
    first = judged.groupby(keys, sort=False).first()
    agg = judged.groupby(keys, sort=False).agg(
        **{f"{o}": (o, "max") for o in OBJECTIVES},
        failed_plants=("failed", "sum"), plants=("plant", "count"), rule_stable=("rule_stable", "all"),
        failed_plants_bounded=("failed_bounded", "sum"),
        oscillating=("outcome", lambda s: bool((s == "oscillating").any())))
    nominal = runs[runs["plant"] == 0].set_index(keys)[list(OBJECTIVES)].add_suffix("_nominal")
    out = pd.concat([first[[*space.RANGES, "k_eff", "fuzzy_mode"]], agg, nominal], axis=1).reset_index()
    out["robust"] = out["failed_plants"] == 0
    out["robust_bounded"] = out["failed_plants_bounded"] == 0
    if "kind" in runs and (runs["kind"] == "vertex").any():
        corner = runs["box_corner"].astype(bool)
        base = runs["kind"].isin(["nominal", "draw"])
        by_kind = runs.assign(vertex_failed=runs["failed"] & (runs["kind"] == "vertex"),
                              corner_failed=runs["failed"] & corner,
                              other_failed=runs["failed"] & base)
        kinds = by_kind.groupby(keys, sort=False).agg(failed_vertices=("vertex_failed", "sum"),
                                                      failed_box_corners=("corner_failed", "sum"),
                                                      other_failed=("other_failed", "sum"))
        out = out.merge(kinds.reset_index(), on=keys, how="left")
        out["robust_on_matched_vertices"] = out["robust"]
        out["robust_on_box_corners"] = (out["other_failed"] == 0) & (out["failed_box_corners"] == 0)
        out["robust_without_vertices"] = out.pop("other_failed") == 0
    out["reference"] = out["design"].isin(list(space.REFERENCES))
    return out
