"""`fsmc-harness accept --scenario FILE`: a scenario's [accept] criteria on its robustness set (nominal, vertices,
draws). The done-when case: a free-motion step with a sweep over the excavator's K_v only (+-10 %, 4 draws, 1 s at
1 ms: short runs, the same verdict logic as the paper's 2 s) whose settling-time limit the K_v -10 % vertex
violates while the nominal plant and every draw meet it (measured with the boundary_layer set: nominal 0.702 s,
vertex 0 0.984 s, worst draw 0.88 s); the same scenario with a limit all plants meet; `sweep --vertices-only`; a
design scenario with a [sweep] over entries of A and B; and the bad input of the issue (exit 2, one line)."""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest

from harness.cli.main import main

ROOT = Path(__file__).resolve().parent.parent

SCENARIO = """
[scenario]
name = "kv_step"
title = "Free-motion step 0.144 -> 0.070 m, 1 s"
source = "tests/test_accept_scenario.py"
duration = 1.0
plant_step = 0.001
controller_period = 0.001

[reference]
kind = "step"
final = 0.070

[plant]
x0 = 0.144

[sweep]
runs = 4
seed = 1
variation = 0.1
parameters = ["K_v"]

[accept]
"""


def write(tmp: Path, accept: str, name: str = "kv.toml", sweep_parameters: str = '["K_v"]') -> Path:
    path = tmp / name
    path.write_text(SCENARIO.replace('["K_v"]', sweep_parameters) + accept)
    return path


def cases(junit: Path) -> dict[str, ET.Element | None]:
    """testcase name -> its <failure> (None if it passed)."""
    return {c.get("name"): c.find("failure") for c in ET.parse(junit).getroot().iter("testcase")}


def test_a_vertex_violation_fails_and_names_the_vertex(tmp_path: Path, capsys) -> None:
    scenario = write(tmp_path, "settling_time_max = 0.95\nu_abs_max = {u = 5.0}\n")
    junit = tmp_path / "accept.xml"
    assert main(["accept", "--scenario", str(scenario), "--params", "boundary_layer", "--junit", str(junit)]) == 1
    out = capsys.readouterr().out
    assert "vertex 0 (K_v=1.8e-05 (-10%))" in out and "FAILED" in out
    verdicts = cases(junit)
    assert set(verdicts) == {f"{c} on {s}" for c in ("settling_time", "u_abs[u]")
                             for s in ("the nominal plant", "the vertices", "the draws")}
    failed = {name for name, failure in verdicts.items() if failure is not None}
    assert failed == {"settling_time on the vertices"}  # the draws never reach the corner that fails
    message = verdicts["settling_time on the vertices"].get("message")
    assert "vertex 0 (K_v=1.8e-05 (-10%))" in message and "> limit 0.95" in message and "1 of 2 plants" in message


def test_criteria_met_on_every_plant_pass(tmp_path: Path, capsys) -> None:
    scenario = write(tmp_path, "settling_time_max = 1.0\novershoot_max = 5\nu_abs_max = {u = 5.0}\n"
                               "u_total_variation_max = {u = 5000}\n")
    junit = tmp_path / "accept.xml"
    assert main(["accept", "--scenario", str(scenario), "--params", "boundary_layer", "--junit", str(junit)]) == 0
    assert all(f is None for f in cases(junit).values()) and len(cases(junit)) == 12
    assert "4 of 4 criteria met on all 7 plants" in capsys.readouterr().out


def test_sweep_vertices_only(tmp_path: Path, capsys) -> None:
    scenario = write(tmp_path, "", sweep_parameters='["K_v", "M"]')
    assert main(["sweep", str(scenario), "--vertices-only", "--controller", "fsmc", "--params", "boundary_layer",
                 "--out", str(tmp_path / "out")]) == 0
    runs = pd.read_csv(tmp_path / "out" / "sweep_kv_step_boundary_layer_fsmc_runs.csv")
    assert list(runs["plant"]) == ["nominal"] + ["vertex"] * 4
    assert sorted(zip(runs["K_v"].round(9), runs["M"].round(6)))[0] == (1.8e-05, round(0.9 * runs["M"][0], 6))
    summary = json.loads((tmp_path / "out" / "sweep_kv_step_boundary_layer_fsmc.json").read_text())
    worst, row = summary["worst"]["overshoot"], runs.loc[runs["overshoot"].idxmax()]
    assert worst["plant"] == f"vertex {int(row['run'])}" and worst["value"] == pytest.approx(row["overshoot"])
    assert worst["parameters"] == {"K_v": pytest.approx(row["K_v"]), "M": pytest.approx(row["M"])}
    assert "worst settling_time" in capsys.readouterr().out


def test_design_scenario_with_a_sweep_over_a_and_b(tmp_path: Path, capsys) -> None:
    source = (ROOT / "designs" / "scenarios" / "two_mass_drive_step.toml").read_text()
    source = source.replace('design = "two_mass_drive"', f'design = "{ROOT / "designs" / "two_mass_drive.toml"}"')
    source = source.replace("duration = 3.0", "duration = 1.5")
    scenario = tmp_path / "drive.toml"
    # measured: tracking error from 0.5 s on 0.0182 nominal, 0.0234 and 0.0231 at the A[2,3] -20 % vertices
    scenario.write_text(source + '\n[sweep]\nparameters = ["B[4,1]", "A[2,3]"]\nvariation = 0.2\n\n'
                        "[accept]\ntracking_error_max = 0.02\ntracking_error_after = 0.5\nu_abs_max = {m_e = 50}\n")
    junit = tmp_path / "accept.xml"
    assert main(["accept", "--scenario", str(scenario), "--junit", str(junit)]) == 1
    verdicts = cases(junit)
    assert verdicts["tracking_error on the nominal plant"] is None and verdicts["u_abs[m_e] on the vertices"] is None
    message = verdicts["tracking_error on the vertices"].get("message")
    assert "A[2,3]=3.94089 (-20%)" in message and "2 of 4 plants failed" in message


@pytest.mark.parametrize("accept, extra, expected", [
    ("u_abs_max = {v = 1.0}\n", [], "'v' is not an input of the scenario"),
    ("settling_time_max = -1.0\n", [], "settling_time_max"),
    ("settling_time_max = inf\n", [], "settling_time_max"),
    ('output = "v"\nsettling_time_max = 1.0\n', [], "the scenario's output is 'x'"),
    ("settling_time_max = 1.0\n", ["--plant", "dist/hydraulic_axis.fmu"], "--plant does not apply"),
    ("", [], "no [accept] table"),
])
def test_bad_input(tmp_path: Path, capsys, accept: str, extra: list[str], expected: str) -> None:
    scenario = write(tmp_path, accept)
    if not accept:
        scenario.write_text(scenario.read_text().replace("[accept]\n", ""))
    assert main(["accept", "--scenario", str(scenario), *extra]) == 2
    err = capsys.readouterr().err
    assert expected in err and err.count("\n") == 1 and "Traceback" not in err


def test_bad_sweep_parameter(tmp_path: Path, capsys) -> None:
    scenario = write(tmp_path, "settling_time_max = 1.0\n", sweep_parameters='["K_x"]')
    assert main(["accept", "--scenario", str(scenario)]) == 2
    assert "'K_x' is not a variable of the plant FMU" in capsys.readouterr().err


@pytest.mark.parametrize("argv, expected", [
    (["accept"], "give --controller FMU"),
    (["accept", "--controller", "dist/fsmc.fmu", "--params", "literal"], "--params and --set apply with --scenario"),
    (["accept", "--scenario", "SCENARIO", "--fmi", "3"], "--fmi does not apply"),
    (["accept", "--scenario", "SCENARIO", "--controller", "dist/fsmc.fmu"], "--controller must be smc or fsmc"),
])
def test_options_that_do_not_apply(tmp_path: Path, capsys, argv: list[str], expected: str) -> None:
    scenario = write(tmp_path, "settling_time_max = 1.0\n")
    assert main([a.replace("SCENARIO", str(scenario)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert expected in err and err.count("\n") == 1


@pytest.mark.parametrize("sweep, expected", [
    ('parameters = ["A[9,9]"]\nvariation = 0.2\n', "'A[9,9]' is not a parameter of the plant FMU"),
    ('parameters = ["B[1,1]"]\nvariation = 0.2\n', "'B[1,1]' is 0 in the scenario's plant"),
    ('parameters = ["B[4,1]"]\n', "'B[4,1]' has no range"),
    ('parameters = ["B[4,1]"]\nranges = {"B[4,1]" = [2.0, 1.0]}\n', "must be [low, high] with low < high"),
])
def test_bad_design_sweep(tmp_path: Path, capsys, sweep: str, expected: str) -> None:
    source = (ROOT / "designs" / "scenarios" / "two_mass_drive_step.toml").read_text()
    source = source.replace('design = "two_mass_drive"', f'design = "{ROOT / "designs" / "two_mass_drive.toml"}"')
    scenario = tmp_path / "drive.toml"
    scenario.write_text(source + "\n[sweep]\n" + sweep + "\n[accept]\nu_abs_max = {m_e = 50}\n")
    assert main(["accept", "--scenario", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert expected in err and err.count("\n") == 1
