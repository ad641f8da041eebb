"""The robustness set's designs (harness/analysis/robust_set.py): every vertex up to 10 parameters; beyond, the
fold-over of a Sylvester-Hadamard (Plackett-Burman) design, checked to have resolution IV: main-effect columns
balanced, mutually orthogonal and orthogonal to every two-factor interaction column. And the criteria's
definitions (harness/analysis/criteria.py) on hand-made signals."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from harness.analysis import criteria as crit
from harness.analysis.robust_set import (MAX_FULL_FACTORIAL, box_design, check_limits, fold_over_design,
                                         full_factorial, relative_box, vertex_plants)


@pytest.mark.parametrize("k", [1, 3, MAX_FULL_FACTORIAL])
def test_full_factorial_is_every_vertex(k: int) -> None:
    design = box_design(k)
    assert design.shape == (2 ** k, k)
    assert {tuple(r) for r in design} == set(itertools.product((-1.0, 1.0), repeat=k))


@pytest.mark.parametrize("k", range(MAX_FULL_FACTORIAL + 1, 41))
def test_fold_over_has_resolution_iv(k: int) -> None:
    design = box_design(k)
    assert np.array_equal(design, fold_over_design(k))
    runs = design.shape[0]
    assert design.shape[1] == k and runs < 2 ** k and runs <= 4 * (k + 1)
    assert set(np.unique(design)) == {-1.0, 1.0}
    assert np.all(design.sum(axis=0) == 0)                           # balanced
    assert np.array_equal(design.T @ design, runs * np.eye(k))       # main effects orthogonal
    assert len({tuple(r) for r in design}) == runs                   # no run twice
    for i, j in itertools.combinations(range(k), 2):                 # main effects vs two-factor interactions
        assert np.all(design.T @ (design[:, i] * design[:, j]) == 0), (i, j)


def test_a_plain_plackett_burman_design_would_fail_the_check() -> None:
    """The check above can fail: without the fold-over a main effect is aliased with a two-factor interaction."""
    half = fold_over_design(12)[:16]
    aliased = [(i, j) for i, j in itertools.combinations(range(12), 2)
               if np.any(half.T @ (half[:, i] * half[:, j]) != 0)]
    assert aliased


def test_vertex_plants_and_limits() -> None:
    low, high = relative_box(("a", "b"), {"a": 2.0, "b": -1.0}, 0.5)
    assert low == {"a": 1.0, "b": -1.5} and high == {"a": 3.0, "b": -0.5}
    plants = vertex_plants(("a", "b"), low, high)
    assert [p.params for p in plants] == [{"a": 1.0, "b": -1.5}, {"a": 3.0, "b": -1.5}, {"a": 1.0, "b": -0.5},
                                          {"a": 3.0, "b": -0.5}]
    assert plants[1].describe({"a": 2.0, "b": -1.0}) == "vertex 1 (a=3 (+50%), b=-1.5 (+50%))"
    check_limits(("a",), low, high, {"a": (0.0, None)}, "w")
    with pytest.raises(ValueError, match="leaves the plant FMU's min/max"):
        check_limits(("a",), low, high, {"a": (1.5, None)}, "w")
    with pytest.raises(ValueError, match="'c' is not a variable"):
        check_limits(("c",), low, high, {"a": (None, None)}, "w")


def _signals(t, y, y_ref, u, s) -> crit.Signals:
    return crit.Signals(t=t, y=y, y_ref=y_ref, u={"u": u}, s=s[:, None], output="x", output_unit="m",
                        input_units={"u": "V"})


def test_criteria_values_on_a_hand_made_run() -> None:
    t = np.arange(0, 1.001, 0.01)
    y_ref = np.ones_like(t)
    y = 1.0 - np.exp(-t / 0.1)
    y[50] = 1.1                                    # one sample 10 % above the target at t = 0.5
    u = np.where(t < 0.5, 2.0, -1.0)               # one jump of 3 over 1 s
    s = np.exp(-t / 0.05)
    table = crit.AcceptTable(settling_time_max=1, overshoot_max=1, steady_state_error_max=1, tracking_error_max=1,
                             tracking_error_after=0.4, u_abs_max={"u": 1}, u_total_variation_max={"u": 1},
                             reaching_time_max=1)
    criteria = crit.criteria_of(table, "x", "m", {"u": "V"}, "[accept]")
    values = {c.name: v for c, v in crit.evaluate(criteria, _signals(t, y, y_ref, u, s), 0.4)}
    assert values["settling_time"] == pytest.approx(0.51)          # back inside 2 % after t = 0.5
    assert values["overshoot"] == pytest.approx(10.0)
    assert values["tracking_error"] == pytest.approx(0.1)          # the spike at t = 0.5 (e(0.4) = exp(-4))
    assert values["u_abs[u]"] == 2.0 and values["u_total_variation[u]"] == pytest.approx(3.0)
    assert values["reaching_time"] == pytest.approx(0.2)           # exp(-t/0.05) <= 0.02 from t = 0.196 on
    assert values["steady_state_error"] < 1e-3
    incomplete = crit.Signals(**{**_signals(t, y, y_ref, u, s).__dict__, "complete": False})
    assert all(math.isinf(v) for _, v in crit.evaluate(criteria, incomplete))
    with pytest.raises(ValueError, match="'v' is not an input"):
        crit.criteria_of(crit.AcceptTable(u_abs_max={"v": 1}), "x", "m", {"u": "V"}, "[accept]")
    with pytest.raises(ValueError, match="the scenario's output is 'x'"):
        crit.criteria_of(crit.AcceptTable(output="y"), "x", "m", {"u": "V"}, "[accept]")
