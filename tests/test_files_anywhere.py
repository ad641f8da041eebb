"""Files anywhere: every command that takes a scenario, design scenario, design or wiring file takes a path (a
shipped name keeps working); a path inside a file is relative to that file; every command that loads FMUs takes
--dist DIR; a path that names no readable file is one line and exit 2, with nothing written. The commands run as
a user runs them: `python -m harness ...` from a folder that is not the checkout."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from harness.design.scenario import load_design_scenario
from harness.inputs.scenarios import load_scenario

ROOT = Path(__file__).resolve().parent.parent
DIST = ROOT / "dist"


def harness(cwd: Path, *args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """`python -m harness ARGS` in cwd, with no FSMC_* variable set (unless env gives one)."""
    base = {k: v for k, v in os.environ.items() if not k.startswith("FSMC_")}
    return subprocess.run([sys.executable, "-m", "harness", *args], cwd=cwd, env={**base, **(env or {})},
                          capture_output=True, text=True, timeout=600)


def one_line_exit_2(proc: subprocess.CompletedProcess, *fragments: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert len(proc.stderr.splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for fragment in fragments:
        assert fragment in proc.stderr, proc.stderr


def own_scenario(folder: Path, system: str, name: str = "own_step") -> Path:
    """The free-motion scenario, shortened to 0.2 s, as a file of the user's naming `system`."""
    text = (ROOT / "harness" / "scenarios" / "free_motion.toml").read_text()
    text = text.replace('name = "free_motion"', f'name = "{name}"')
    text = text.replace("[scenario]\n", f"[scenario]\nsystem = {system!r}\n".replace("'", '"'), 1)
    lines = [("duration = 0.2" if line.startswith("duration") else line) for line in text.splitlines()]
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_scenario_names_its_wiring_file_relative_to_itself(tmp_path: Path) -> None:
    (tmp_path / "scn" / "wiring").mkdir(parents=True)
    shutil.copy(ROOT / "harness" / "systems" / "excavator_axis.toml", tmp_path / "scn" / "wiring" / "my_axis.toml")
    path = own_scenario(tmp_path / "scn", "wiring/my_axis.toml")
    assert load_scenario(path).system == str(tmp_path / "scn" / "wiring" / "my_axis.toml")
    assert load_scenario(path).duration == 0.2
    proc = harness(tmp_path, "run", "scn/own_step.toml", "--out", "out", "--dist", str(DIST))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "own_step_literal_fsmc.csv").is_file()


def test_a_scenario_names_its_wiring_file_absolute_or_shipped(tmp_path: Path) -> None:
    wiring = ROOT / "harness" / "systems" / "excavator_axis_sensed.toml"
    assert load_scenario(own_scenario(tmp_path, str(wiring), "absolute")).system == str(wiring)
    assert load_scenario(own_scenario(tmp_path, "excavator_axis_sensed", "named")).system == "excavator_axis_sensed"


@pytest.mark.parametrize("system, fragments", [
    ("wiring/missing.toml", ("[scenario] system: system file wiring/missing.toml: no such file (looked in",)),
    ("no_such_system", ("[scenario] system: unknown system 'no_such_system'", "excavator_axis_sensed")),
])
def test_a_scenario_naming_no_wiring_file_is_one_line(tmp_path: Path, system: str, fragments: tuple) -> None:
    own_scenario(tmp_path, system)
    proc = harness(tmp_path, "run", "own_step.toml", "--out", "out")
    one_line_exit_2(proc, "own_step.toml", *fragments)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, fragments", [
    (["run", "nowhere/x.toml"], ("scenario file nowhere/x.toml: no such file",)),
    (["sweep", "./x.toml"], ("scenario file ./x.toml: no such file",)),
    (["run", "no_such_name"], ("unknown scenario 'no_such_name'", "free_motion")),
    (["run-design", "gone.toml"], ("design scenario file gone.toml: no such file",)),
    (["design", "gone/d.toml"], ("design file gone/d.toml: no such file",)),
    (["build", "--design", "gone.toml", "--out", "o"], ("design file gone.toml: no such file",)),
    (["accept", "--controller", "c.fmu", "--design", "nope"], ("unknown design 'nope'", "excavator")),
    (["run", "free_motion", "--dist", "no_folder"], ("--dist no_folder: not a folder",)),
    (["run-design", "two_input_step", "--dist", "no_folder"], ("--dist no_folder: not a folder",)),
    (["study", "--dist", "no_folder"], ("--dist no_folder: not a folder",)),
])
def test_a_path_that_names_no_file_is_one_line(tmp_path: Path, args: list[str], fragments: tuple) -> None:
    one_line_exit_2(harness(tmp_path, *args), *fragments)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_design_scenario_names_its_design_by_path(tmp_path: Path) -> None:
    """The design of a design scenario: relative to the scenario file, absolute, or a shipped name."""
    (tmp_path / "designs").mkdir()
    shutil.copy(ROOT / "designs" / "two_input.toml", tmp_path / "designs" / "arm.toml")
    text = (ROOT / "designs" / "scenarios" / "two_input_step.toml").read_text()
    assert 'design = "two_input"' in text
    (tmp_path / "scn").mkdir()
    for name, design in (("relative", "../designs/arm.toml"), ("absolute", str(tmp_path / "designs" / "arm.toml")),
                         ("named", "two_input")):
        path = tmp_path / "scn" / f"{name}.toml"
        path.write_text(text.replace('design = "two_input"', f'design = "{design}"'))
        scenario = load_design_scenario(path)
        expected = ROOT / "designs" / "two_input.toml" if name == "named" else tmp_path / "designs" / "arm.toml"
        assert scenario.design.path == expected and scenario.design.n == 4


def test_run_design_takes_dist(tmp_path: Path) -> None:
    fmus = tmp_path / "fmus"
    (fmus / "fmi3").mkdir(parents=True)
    for name in ("two_input.fmu", "two_input_plant.fmu"):
        shutil.copy(DIST / name, fmus / name)
    proc = harness(tmp_path, "run-design", "two_input_step", "--dist", "fmus", "--out", "out")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "design_runs" / "two_input_step_design.csv").is_file()
    empty = tmp_path / "empty"
    empty.mkdir()
    proc = harness(tmp_path, "run-design", "two_input_step", "--dist", "empty", "--out", "out2")
    one_line_exit_2(proc, str(empty / "two_input.fmu"), "is missing", "fsmc-harness build --design")
    assert not (tmp_path / "out2").exists()


def test_build_without_a_compiler_is_one_line(tmp_path: Path) -> None:
    env = {"PATH": str(tmp_path / "no_bin"), "CC": ""}
    proc = harness(tmp_path, "build", "--design", "excavator", "--out", "o", env=env)
    one_line_exit_2(proc, "no C compiler found")
    assert not (tmp_path / "o").exists()


def test_design_takes_a_shipped_name_or_a_path(tmp_path: Path) -> None:
    shutil.copy(ROOT / "designs" / "excavator.toml", tmp_path / "mine.toml")
    by_name, by_path = harness(tmp_path, "design", "excavator"), harness(tmp_path, "design", "mine.toml")
    assert by_name.returncode == 0 and by_path.returncode == 0, by_name.stderr + by_path.stderr
    assert by_name.stdout.splitlines()[1:] == by_path.stdout.splitlines()[1:]  # the first line names the file


def test_list_shows_every_kind_of_shipped_file(tmp_path: Path) -> None:
    proc = harness(tmp_path, "list")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    headings = ["scenarios (run, sweep):", "design scenarios (run-design):", "designs (", "systems (",
                "parameter sets (--params):"]
    positions = [out.index(h) for h in headings]
    assert positions == sorted(positions)
    for name in ("free_motion", "experiment_digging", "two_input_step", "load_frequency_step_load",
                 "two_mass_drive", "excavator_axis_sensed", "literal", "boundary_layer"):
        assert f"  {name} " in out, name
