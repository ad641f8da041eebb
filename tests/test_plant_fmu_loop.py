"""A plant FMU this project does not generate, in a design's loop from the command line (issue 19, items 3 and 5):
docs/your-plant.md is run command by command, as written, from a folder outside the checkout that has only the
checkout's .venv and designs/ (linked); its pythonfmu DC motor (designs/examples/dc_motor/dc_motor.py: Coulomb
friction, a 2 A current limit) then runs under the FSMC of its linear design, and the loop is checked against what
the physics says it must do. The same FMUs run from a wiring file that names them by paths relative to itself.
The scenario is 0.5 s at 1 ms (501 samples): long enough for the step to settle, short for CI."""
from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from test_docs_commands import OWN_PLANT, readme_commands
from tools import bash_block_commands

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "your-plant.md"
#: The page's commands that are the README's own-plant commands verbatim and expensive (two FMU builds, a run,
#: the acceptance suite): tests/test_docs_commands.py runs them as written; here they are only checked to be
#: the README's.
COVERED = ("fsmc-harness build --design my_plant/", "fsmc-harness run-design my_plant/", "fsmc-harness accept ")


def page_commands() -> list[str]:
    """The command lines of the page's ```bash blocks before the two-link arm's section (which
    tests/test_arm_walkthrough.py runs), in order."""
    return bash_block_commands(PAGE.read_text(encoding="utf-8").split("\n## 7. A nonlinear two-link arm")[0])


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Every command of the page, run in order in a fresh folder; name -> (command, stdout, stderr)."""
    work = tmp_path_factory.mktemp("your_plant")
    (work / ".venv").symlink_to(ROOT / ".venv")
    (work / "designs").symlink_to(ROOT / "designs")
    readme = set(readme_commands(OWN_PLANT))
    runs = []
    for command in page_commands():
        if any(part in command for part in COVERED):
            assert command in readme, f"{command!r} is not one of the README's own-plant commands"
            continue
        proc = subprocess.run(["bash", "-c", command], cwd=work, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{command}\n{proc.stdout}\n{proc.stderr}"
        runs.append((command, proc.stdout, proc.stderr))
    return {"work": work, "runs": runs}


def _run(walk: dict, needle: str) -> tuple[str, str, str]:
    return next(r for r in walk["runs"] if needle in r[0])


def _csv(walk: dict, name: str) -> pd.DataFrame:
    return pd.read_csv(walk["work"] / "my_motor" / "out" / "design_runs" / f"{name}_design.csv")


def test_page_has_the_dc_motor_walk_through(walk: dict) -> None:
    commands = [r[0] for r in walk["runs"]]
    assert any("pythonfmu build" in c for c in commands)
    assert any("run-design my_motor/step.toml" in c for c in commands)
    assert (walk["work"] / "my_motor" / "fmus" / "DcMotor.fmu").is_file()


def _motor_numbers(walk: dict) -> dict[str, float]:
    """The motor's parameters from its FMU's model description, and c1 of the design's switching function."""
    from fmpy import read_model_description

    from harness.design.synthesis import load_design

    folder = walk["work"] / "my_motor"
    starts = {v.name: float(v.start) for v in read_model_description(str(folder / "fmus" / "DcMotor.fmu")).modelVariables
              if v.causality == "parameter"}
    design = load_design(folder / "dc_motor.toml")
    return {**starts, "c1": float(design.C[0, 0])}


def test_motor_loop_reaches_the_step_within_the_friction_band(walk: dict) -> None:
    """On the FMU: the current never leaves its limit and reaches it; theta ends short of the step by what the
    Coulomb friction can hold on the sliding surface, |e1| <= (T_c/K + |s|)/c1, and at most 0.03 rad from 0.2 s
    on; on the linear plant theta ends at the step and the current goes past the motor's limit."""
    motor, linear = _csv(walk, "dc_motor_step"), _csv(walk, "dc_motor_step_linear")
    p = _motor_numbers(walk)
    assert list(motor.columns) == [c for c in linear.columns if not c.startswith("w[")]
    current = motor["x[current]"].to_numpy()
    assert np.abs(current).max() <= p["i_max"] + 1e-12
    held = motor["time"][np.abs(current) >= p["i_max"] - 1e-9].to_numpy()
    assert len(held) > 0  # the limit was active
    assert np.abs(linear["x[current]"]).max() > 1.2 * p["i_max"]  # the linear plant has none
    e_end = motor["x[theta]"].iloc[-1] - 1.0
    s_end = motor["s[voltage]"].iloc[-1]
    band = (p["T_c"] / p["K"] + abs(s_end)) / p["c1"]
    assert 0.005 < abs(e_end) <= band * (1 + 1e-6), (e_end, band)
    assert abs(motor["x[omega]"].iloc[-1]) < 1e-6  # at rest (stuck)
    late = motor["time"] >= 0.2
    assert np.abs(motor["x[theta]"][late] - 1.0).max() < 0.03
    assert abs(linear["x[theta]"].iloc[-1] - 1.0) < 1e-6
    # the numbers docs/your-plant.md states
    text = PAGE.read_text(encoding="utf-8")
    text = text.replace("\n", " ")
    assert f"{abs(e_end):.4f} rad short" in text and f"peaks at {np.abs(linear['x[current]']).max():.2f} A" in text
    assert f"({p['T_c'] / p['K']:g} A + {abs(s_end):.4f} A)/{p['c1']:g} A/rad" in text
    assert f"held at its 2 A limit from {held[0] * 1e3:.0f} to {held[-1] * 1e3:.0f} ms" in text


def test_metrics_are_printed_for_both_runs(walk: dict) -> None:
    for needle in ("run-design my_motor/step.toml", "run-design my_motor/step_linear.toml"):
        out = _run(walk, needle)[1]
        settling = float(re.search(r"settling_time +([0-9.]+) s", out).group(1))
        assert 0.05 < settling < 0.3, out
        assert f"{settling:.3f} s on the" in " ".join(PAGE.read_text().split())


def test_fmu_without_dependency_lists_runs_with_a_note(walk: dict, tmp_path: Path) -> None:
    """The same FMU with its outputs' dependencies="" removed (as pythonfmu writes it): taken as states, a note on
    stderr, and the same samples as with the lists."""
    folder = walk["work"] / "my_motor"
    source, target = folder / "fmus" / "DcMotor.fmu", tmp_path / "DcMotor.fmu"
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                assert data.count(b' dependencies=""') == 3
                data = data.replace(b' dependencies=""', b"")
            zout.writestr(item, data)
    text = (folder / "step.toml").read_text().replace('fmu = "fmus/DcMotor.fmu"', f'fmu = "{target}"')
    text = text.replace('design = "dc_motor.toml"', f'design = "{folder / "dc_motor.toml"}"')
    (tmp_path / "step.toml").write_text(text.replace("duration = 0.5", "duration = 0.05"))
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "fsmc-harness"), "run-design", "step.toml", "--dist",
                           str(folder / "fmus"), "--out", "out"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "note: DcMotor.fmu declares no dependencies for theta, omega, current" in proc.stderr
    short = pd.read_csv(tmp_path / "out" / "design_runs" / "dc_motor_step_design.csv")
    assert len(short) == 51 and short.equals(_csv(walk, "dc_motor_step").iloc[:51].reset_index(drop=True))


def test_wiring_file_names_its_fmus_by_paths_relative_to_itself(walk: dict, tmp_path: Path) -> None:
    """The design scenario's loop written as a wiring file in another folder, its two FMUs named by paths relative
    to it, loaded with a dist folder that holds neither, runs the same samples as run-design."""
    from harness.design.scenario import load_design_scenario, scenario_system
    from harness.simulation.master import Master
    from harness.simulation.system import load_system, to_toml

    folder = walk["work"] / "my_motor"
    scenario = load_design_scenario(folder / "step.toml")
    text = to_toml(scenario_system(scenario))
    text = text.replace(f'fmu = "{folder / "fmus" / "DcMotor.fmu"}"', 'fmu = "../my_motor/fmus/DcMotor.fmu"')
    text = text.replace('fmu = "dc_motor.fmu"', 'fmu = "../my_motor/fmus/dc_motor.fmu"')
    assert text.count('fmu = "../my_motor/fmus/') == 2, text
    wiring = walk["work"] / "wiring" / "motor_loop.toml"
    wiring.parent.mkdir(exist_ok=True)
    wiring.write_text(text)
    system = load_system(wiring)
    assert {c.fmu for c in system.components} == {str(folder / "fmus" / "DcMotor.fmu"),
                                                  str(folder / "fmus" / "dc_motor.fmu")}
    times = scenario.times()[:51]
    signals = {k: v[:51] for k, v in scenario.signals(scenario.times()).items() if k in system.signals}
    with Master.load(system, tmp_path) as master:
        rec = master.run(times, signals, scenario.start_values())
    assert rec.complete, rec.error
    expected = _csv(walk, "dc_motor_step").iloc[:51]
    named = {"x[1]": "x[theta]", "x[2]": "x[omega]", "x[3]": "x[current]", "u[1]": "u[voltage]"}  # CSV names
    for column, csv_column in named.items():
        assert np.array_equal(rec.columns[column], expected[csv_column].to_numpy()), column


def test_fmi3_plant_fmu_by_path_gives_the_design_loop_bit_for_bit(tmp_path: Path) -> None:
    """The design's own FMI 3.0 plant FMU named as a user's plant (states x[1..4], elements of its array output x;
    input u[1]) runs the two-mass drive's step exactly as the design's loop does (FMI 2.0 plant), for 0.2 s
    (before the scenario's disturbance step, which a plant FMU does not take)."""
    from harness.design.scenario import load_design_scenario, run_design_scenario

    shipped = (ROOT / "designs" / "scenarios" / "two_mass_drive_step.toml").read_text()
    base = shipped.replace("duration = 3.0", "duration = 0.2").replace('design = "two_mass_drive"',
                                                                        f'design = "{ROOT / "designs" / "two_mass_drive.toml"}"')
    (tmp_path / "design.toml").write_text(base)
    mine = base[:base.index("[disturbance]")] + (
        f'[plant]\nfmu = "{ROOT / "dist" / "fmi3" / "two_mass_drive_plant.fmu"}"\n'
        'states = ["x[1]", "x[2]", "x[3]", "x[4]"]\ninputs = ["u[1]"]\n')
    (tmp_path / "fmu.toml").write_text(mine)
    reference = run_design_scenario(load_design_scenario(tmp_path / "design.toml"), ROOT / "dist")
    scenario = load_design_scenario(tmp_path / "fmu.toml")
    assert scenario.plant_fmu is not None and scenario.plant_fmu.notes == ()  # FMI 3.0 dependencies were read
    rec = run_design_scenario(scenario, ROOT / "dist")
    assert rec.complete and reference.complete and rec.rows == reference.rows == 201
    assert set(reference.columns) - set(rec.columns) == {"w[1]", "w[2]", "w[3]", "w[4]"}
    for name, values in rec.columns.items():
        assert np.array_equal(values, reference.columns[name]), name
    assert np.abs(rec.columns["x[1]"]).max() > 0.01  # it moved


def test_fmi_3_option_changes_only_the_controller(walk: dict, tmp_path: Path) -> None:
    """run-design --fmi 3 loads the controller's FMI 3.0 twin and the plant FMU as it is (pythonfmu's FMI 2.0):
    the same samples as with --fmi 2."""
    folder = walk["work"] / "my_motor"
    text = (folder / "step.toml").read_text().replace("duration = 0.5", "duration = 0.05")
    text = text.replace('fmu = "fmus/DcMotor.fmu"', f'fmu = "{folder / "fmus" / "DcMotor.fmu"}"')
    (tmp_path / "step.toml").write_text(text.replace('design = "dc_motor.toml"',
                                                     f'design = "{folder / "dc_motor.toml"}"'))
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "fsmc-harness"), "run-design", "step.toml", "--fmi", "3",
                           "--dist", str(folder / "fmus"), "--out", "out"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    short = pd.read_csv(tmp_path / "out" / "design_runs" / "dc_motor_step_design.csv")
    assert len(short) == 51 and short.equals(_csv(walk, "dc_motor_step").iloc[:51].reset_index(drop=True))


def test_wiring_file_fmu_names_and_paths(tmp_path: Path) -> None:
    """A component's fmu without a folder stays a file name of the dist folder; with one it becomes the absolute
    path relative to the wiring file ('~' expanded); outputs_are_states is read and written back."""
    from harness.simulation.system import load_system, to_toml

    (tmp_path / "sub").mkdir()
    wiring = tmp_path / "sub" / "loop.toml"
    wiring.write_text('[system]\nname = "s"\nstep = 0.001\n\n[[component]]\nname = "a"\nfmu = "plain.fmu"\n\n'
                      '[[component]]\nname = "b"\nfmu = "../fmus/b.fmu"\noutputs_are_states = true\n\n'
                      '[[component]]\nname = "c"\nfmu = "~/c.fmu"\n')
    system = load_system(wiring)
    a, b, c = system.components
    assert (a.fmu, a.by_path, a.outputs_are_states) == ("plain.fmu", False, False)
    assert (b.fmu, b.by_path, b.outputs_are_states) == (str(tmp_path / "fmus" / "b.fmu"), True, True)
    assert c.fmu == str(Path("~/c.fmu").expanduser().resolve()) and c.by_path
    again = tmp_path / "again.toml"
    again.write_text(to_toml(system))
    assert load_system(again) == system
