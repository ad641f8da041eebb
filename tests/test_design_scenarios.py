"""Design scenarios (designs/scenarios/*.toml): schema, the design's loop as a system, runs through the generic
master, and the report section of the design examples."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from harness.design.metrics import design_metrics
from harness.design.report_section import section, shipped_scenarios
from harness.design.scenario import design_system, load_design_scenario, run_design_scenario
from harness.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
DIST = ROOT / "dist"


@pytest.mark.parametrize("name", shipped_scenarios())
def test_shipped_design_scenarios_run(name: str) -> None:
    scenario = load_design_scenario(name)
    rec = run_design_scenario(scenario, DIST, {"fuzzy_mode": 0})
    assert rec.complete, rec.error
    assert rec.rows == len(scenario.times())
    metrics = design_metrics(rec, scenario.design.n, scenario.design.m, scenario.step_times(), scenario.design.phi_bl)
    assert set(metrics) >= {"settling_time", "reaching_time", "max_abs_u"}
    assert metrics["max_abs_u"] <= float(scenario.design.u_max.max()) + 1e-12


def test_design_system_wiring() -> None:
    scenario = load_design_scenario("excavator_linear_step")
    system = design_system(scenario.design, 0.001, 0.01)
    assert [c.name for c in system.components] == ["plant", "controller"]
    assert [c.ratio for c in system.components] == [1, 10]
    assert {str(c.source) for c in system.connections} == {"plant.x[1]", "plant.x[2]", "plant.x[3]",
                                                           "controller.u[1]"}
    assert sorted(system.signals) == sorted([f"{s}[{i}]" for s in ("x_ref", "dx_ref", "w") for i in (1, 2, 3)])
    with pytest.raises(InputError, match="not an integer multiple"):
        design_system(scenario.design, 0.001, 0.0015)


def test_excavator_linear_step_follows_the_sliding_motion() -> None:
    """SMC with the boundary layer on the nominal linear model: once on s = 0, e1 obeys e1'' + 20 e1' + 100 e1 = 0
    ((32) with both eigenvalues at -10), so e1 settles to 2 % of its start in about 0.58 s after reaching."""
    scenario = load_design_scenario("excavator_linear_step")
    rec = run_design_scenario(scenario, DIST, {"fuzzy_mode": 0})
    metrics = design_metrics(rec, 3, 1, scenario.step_times(), scenario.design.phi_bl)
    assert metrics["reaching_time"] < 0.1
    t = rec.columns["time"]
    e1 = rec.columns["x[1]"] - rec.columns["x_ref[1]"]
    settle_e1 = t[np.nonzero(np.abs(e1) > 0.02 * abs(e1[0]))[0][-1] + 1]
    assert 0.55 < settle_e1 < 0.75, settle_e1
    assert abs(e1[-1]) < 1e-6


BASE = """
[scenario]
name = "bad"
title = "t"
source = "s"
design = "excavator"
duration = 0.1
plant_step = 0.001
controller_period = 0.001
[initial]
x0 = [0.1, 0.0, 0.0]
"""


@pytest.mark.parametrize("text, message", [
    (BASE + "[reference]\nkind = \"step\"\nvalue = [0.1]\n", "[reference] value: must be 3 finite numbers"),
    (BASE.replace("design = \"excavator\"", "design = \"nope\""), "[scenario] design: unknown design 'nope'"),
    (BASE.replace("duration", "durration"), "unknown key 'durration' (did you mean 'duration'?)"),
    (BASE + "[disturbnce]\nkind = \"none\"\n", "unknown key 'disturbnce' (did you mean 'disturbance'?)"),
    (BASE.replace("x0 = [0.1, 0.0, 0.0]", "x0 = [0.1, 0.0]"), "[initial] x0: must be 3 finite numbers"),
    (BASE.replace("controller_period = 0.001", "controller_period = 0.0015"), "not an integer multiple"),
    (BASE + "[plant]\nA_scale = [[1.0]]\n", "[plant] A_scale: must be a 3 x 3 matrix"),
])
def test_bad_design_scenarios(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as caught:
        load_design_scenario(path)
    assert message in str(caught.value)
    assert "\n" not in str(caught.value)


def test_section_renders_tables_with_equal_cells() -> None:
    from harness.design.report_section import run_all

    runs = run_all(DIST, ["excavator_linear_step"])
    text = section(runs, {"excavator_linear_step": "figures/x.png"})
    rows = [line for line in text.splitlines() if line.startswith("|")]
    cells = {len(line.replace("\\|", "").split("|")) for line in rows}
    assert len(rows) == 4 and len(cells) == 1
    assert "python -m harness run-design excavator_linear_step" in text
    assert not math.isnan(runs[0].metrics["settling_time"])
