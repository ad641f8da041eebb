"""The commands and examples of the README and the docs run as written: the fmpy simulate_fmu example of fsmc.fmu
alone (docs/using-the-fmu.md) prints what the page says, the console command works from another directory, and
the docs' sample-period table is what the harness gives."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / "tests"
README = (ROOT / "README.md").read_text(encoding="utf-8")
USING_THE_FMU = (ROOT / "docs" / "using-the-fmu.md").read_text(encoding="utf-8")


def python_block(text: str, heading: str) -> str:
    """The first ```python block after the given heading of a Markdown text."""
    section = text[text.index(heading):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_simulate_fmu_example_runs_and_prints_the_sliding_function() -> None:
    code = python_block(USING_THE_FMU, "## fsmc.fmu alone with fmpy")
    assert "simulate_fmu" in code and "dist/fsmc.fmu" in code
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 11
    # s of (32) with c1 = 100, c2 = 20 for e1 = 0.144 - 0.070 m, e2 = -0.07 m/s, e3 = 0 (computed here)
    s0 = 100.0 * (0.144 - 0.070) + 20.0 * (-0.07)
    assert float(re.search(r"s = +([-0-9.]+)", lines[0]).group(1)) == round(s0, 3)
    assert f"s = {s0:7.3f}" in lines[0] and "s = 6.000" in USING_THE_FMU
    u = [float(re.search(r"u = ([-+0-9.]+) V", line).group(1)) for line in lines]
    assert all(abs(v) < 10.0 for v in u) and len(set(u)) > 5


def test_console_command_works_from_any_directory(tmp_path: Path) -> None:
    command = Path(sys.executable).parent / "fsmc-harness"
    assert command.is_file() or shutil.which("fsmc-harness"), "pip install -e . (make setup) installs fsmc-harness"
    proc = subprocess.run([str(command if command.is_file() else "fsmc-harness"), "list"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "free_motion" in proc.stdout and "boundary_layer" in proc.stdout, proc.stderr


def test_sample_period_table_of_the_docs_is_what_the_harness_master_gives() -> None:
    """docs/using-the-fmu.md measures its sample-period table with harness.simulation.excavator.ClosedLoop; two of its rows."""
    import dataclasses

    from harness.simulation.excavator import ClosedLoop
    from harness.inputs.scenarios import load_scenario

    docs = (ROOT / "docs" / "using-the-fmu.md").read_text(encoding="utf-8")
    scenario = dataclasses.replace(load_scenario("free_motion"), duration=1.0)
    with ClosedLoop() as loop:
        for phi_bl, row in ((20.0, "| SMC | 1 ms | 20 | 0.1071 | 0.0708 |"), (50.0, "| SMC | 1 ms | 50 | 0.0904 | 0.0701 |")):
            x = loop.run(scenario, "smc", controller_params={"phi_bl": phi_bl}).frame["x"].to_numpy()
            assert row in docs and f"| {x[300]:.4f} | {x[1000]:.4f} |" in row


def readme_commands(section: str | None = None) -> list[str]:
    """The shell command lines of the README's code blocks (``` fences without a language), comments after two
    spaces and a '#' cut off; only those under the given '## ' heading if one is named."""
    text = README
    if section is not None:
        start = text.index(section)
        end = text.find("\n## ", start + len(section))
        text = text[start:end if end >= 0 else None]
    blocks = re.findall(r"^```\n(.*?)^```", text, re.S | re.M)
    return [line.split("  #")[0].strip() for block in blocks for line in block.splitlines()
            if line.strip() and not line.startswith(" ")]


OWN_PLANT = "## Your own plant in five commands"


def test_own_plant_commands_run_as_written(tmp_path: Path) -> None:
    """The README's own-plant commands, run one by one as a user types them after `make validate`: from a folder
    that has the checkout's .venv and designs/ (linked) and nothing else, so every file they write lands there."""
    (tmp_path / ".venv").symlink_to(ROOT / ".venv")
    (tmp_path / "designs").symlink_to(ROOT / "designs")
    commands = readme_commands(OWN_PLANT)
    assert len(commands) == 7 and sum(c.startswith(".venv/bin/fsmc-harness") for c in commands) == 5
    outputs = []
    for command in commands:
        proc = subprocess.run(["bash", "-c", command], cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{command}\n{proc.stdout}\n{proc.stderr}"
        outputs.append(proc.stdout)
    plant = tmp_path / "my_plant"
    assert (plant / "fmus" / "drive.fmu").is_file() and (plant / "fmus" / "drive_plant.fmu").is_file()
    assert (plant / "out" / "design_runs" / "two_mass_drive_step_design.csv").is_file()
    accept_output = next(o for c, o in zip(commands, outputs) if " accept " in c)
    assert "PASS" in accept_output and "FAIL" not in accept_output
    closed = next(line for line in accept_output.splitlines() if line.startswith("closed loop vs oracle"))
    assert "two_mass_drive_step" in closed and "nothing to run" not in closed  # the user's scenario beside the design
    assert "design scenarios" in outputs[-1]


def test_every_readme_command_is_run_by_a_test() -> None:
    """Each command line of the README is either run above (the own-plant section) or one of the two make
    targets, whose recipes are checked here: `make test` is what CI runs (.ci/run), `make validate` ends in the
    validate command that tests/test_report.py runs."""
    commands = readme_commands()
    own = set(readme_commands(OWN_PLANT))
    rest = [c for c in commands if c not in own]
    assert sorted(rest) == ["make test", "make validate"], rest
    assert re.search(r"^make test$", (ROOT / ".ci" / "run").read_text(), re.M)
    for target, needle in (("validate", "fsmc-harness validate"), ("test", "-m pytest")):
        proc = subprocess.run(["make", "-n", target], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0 and needle in proc.stdout, proc.stdout + proc.stderr
    assert '"validate"' in (TESTS / "test_report.py").read_text()
