"""A nonlinear two-link arm end to end (issue 20, item 4): section 7 of docs/your-plant.md is run command by command,
as written, from a folder outside the checkout that has only the checkout's .venv and designs/ (linked): the
pythonfmu arm of designs/examples/two_link_arm/, linearized about a pose held by u_op, its design, the controller
FMU, a 0.1 rad step of both joints on the arm FMU (1 s at 1 ms) and `accept --scenario` over the FMU's m2 and
payload (0.5 s per plant, 5 plants); then one criterion tightened so that a named vertex fails."""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tools import bash_block_commands

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "your-plant.md"
SECTION = "## 7. A nonlinear two-link arm"


def section_commands() -> list[str]:
    """The command lines of the ```bash blocks of the arm's section, in order."""
    return bash_block_commands(PAGE.read_text(encoding="utf-8").split(SECTION)[1].split("\n## ")[0])


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Every command of the section, run in order in a fresh folder; (command, stdout) per command."""
    work = tmp_path_factory.mktemp("arm")
    (work / ".venv").symlink_to(ROOT / ".venv")
    (work / "designs").symlink_to(ROOT / "designs")
    runs = []
    for command in section_commands():
        proc = subprocess.run(["bash", "-c", command], cwd=work, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{command}\n{proc.stdout}\n{proc.stderr}"
        runs.append((command, proc.stdout))
    return {"work": work, "runs": runs}


def test_section_runs_the_whole_chain(walk: dict) -> None:
    commands = " ".join(r[0] for r in walk["runs"])
    for needle in ("pythonfmu build", "linearize", "build --design", "run-design", "accept --scenario"):
        assert needle in commands, needle


def test_linearization_is_the_shipped_design(walk: dict) -> None:
    """The skeleton's A, B and operating point are the filled design's (to its 6 significant digits), and its
    --vary bounds are the ones the design rounds up."""
    from harness.design.synthesis import load_design
    import tomllib

    work = walk["work"] / "my_arm"
    design = load_design(work / "two_link_arm.toml")
    skeleton = tomllib.loads((work / "skeleton.toml").read_text())
    assert np.allclose(np.array(skeleton["plant"]["A"]), design.A, rtol=1e-5, atol=1e-5)
    assert np.allclose(np.array(skeleton["plant"]["B"]), design.B, rtol=1e-5, atol=1e-5)
    assert skeleton["operating_point"]["x"] == [0.5, 0.3, 0.0, 0.0]
    bounds = skeleton["bounds"]
    assert np.all(np.array(bounds["delta"]) <= np.array([0.14, 0.36, 0.021, 0.16]))
    assert bounds["epsilon"] <= 0.54 < 1


def test_step_settles_near_the_target(walk: dict) -> None:
    """Both joints end within the band docs/your-plant.md states (0.002 rad for q1, 0.008 rad for q2) of the
    0.1 rad step, at rest, and moved (not stuck at the start)."""
    run = pd.read_csv(walk["work"] / "my_arm" / "out" / "design_runs" / "two_link_arm_step_design.csv")
    end = run.iloc[-1]
    assert abs(end["x[q1]"] - 0.6) < 0.002 and abs(end["x[q2]"] - 0.4) < 0.008, end
    assert abs(end["x[qd1]"]) < 0.01 and abs(end["x[qd2]"]) < 0.01
    late = run["time"] >= 0.5
    assert np.abs(run["x[q1]"][late] - 0.6).max() < 0.01 and np.abs(run["x[q2]"][late] - 0.4).max() < 0.02
    assert np.abs(run[["u[tau1]", "u[tau2]"]].to_numpy()).max() <= 10.0 + 1e-9  # u_max
    text = " ".join(PAGE.read_text().split())
    assert "within 0.002 rad of q1's target and 0.008 rad of q2's" in text


def test_accept_meets_its_criteria_on_every_plant(walk: dict) -> None:
    out = next(r[1] for r in walk["runs"] if "accept --scenario" in r[0])
    assert "3 of 3 criteria met on all 5 plants" in out
    assert "vertex 3 (m2=0.66 (+10%), payload=0.3 (+50%))" in out  # the FMU's own parameters were swept


def test_a_tightened_criterion_fails_on_a_named_vertex(walk: dict, tmp_path: Path) -> None:
    """steady_state_error_max 0.02 -> 0.015 rad: the light-payload, light-link vertex misses it (exit 1)."""
    work = walk["work"] / "my_arm"
    text = (work / "accept.toml").read_text()
    assert "steady_state_error_max = 0.02 " in text
    text = text.replace("steady_state_error_max = 0.02 ", "steady_state_error_max = 0.015 ")
    text = text.replace('design = "two_link_arm.toml"', f'design = "{work / "two_link_arm.toml"}"')
    text = text.replace('fmu = "fmus/TwoLinkArm.fmu"', f'fmu = "{work / "fmus" / "TwoLinkArm.fmu"}"')
    (tmp_path / "tight.toml").write_text(text)
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "fsmc-harness"), "accept", "--scenario", "tight.toml",
                           "--dist", str(work / "fmus")], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    failed = [line for line in proc.stdout.splitlines() if line.rstrip().endswith("FAILED")]
    assert failed and all(line.startswith("steady_state_error") for line in failed), proc.stdout
    assert any("vertex 0 (m2=0.54 (-10%), payload=0.1 (-50%))" in line for line in failed), proc.stdout
    assert "failed: steady_state_error" in proc.stdout


def test_linearization_matches_the_jacobian_of_the_arm_equations(walk: dict) -> None:
    """linearize's A, B from short simulations of the FMU against central differences (h = 1e-6) of the class's own
    state derivative at the operating point (an equilibrium): within 1e-8 of the largest entry (measured 1.9e-9;
    docs/command-line.md)."""
    import importlib.util
    import tomllib
    import types

    work = walk["work"] / "my_arm"
    spec = importlib.util.spec_from_file_location("two_link_arm", work / "two_link_arm.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    values = dict(m1=1.0, m2=0.6, l1=0.3, l2=0.25, payload=0.2, friction=0.05, coulomb=0.01,
                  tau1=2.71389207461136, tau2=0.8796579064655399)
    z0, h = np.array([0.5, 0.3, 0.0, 0.0]), 1e-6

    def f(z: np.ndarray, **change: float) -> np.ndarray:
        plant = types.SimpleNamespace(**{**values, **{k: values[k] + d for k, d in change.items()}})
        return np.array(module.TwoLinkArm._derivative(plant, list(z)))

    assert np.abs(f(z0)).max() < 1e-12  # gravity held by u_op: an equilibrium
    A = np.column_stack([(f(z0 + h * e) - f(z0 - h * e)) / (2 * h) for e in np.eye(4)])
    B = np.column_stack([(f(z0, **{k: h}) - f(z0, **{k: -h})) / (2 * h) for k in ("tau1", "tau2")])
    skeleton = tomllib.loads((work / "skeleton.toml").read_text())
    assert np.abs(np.array(skeleton["plant"]["A"]) - A).max() < 1e-8 * np.abs(A).max()
    assert np.abs(np.array(skeleton["plant"]["B"]) - B).max() < 1e-8 * np.abs(B).max()


def test_sweep_of_a_parameter_the_plant_fmu_lacks_is_one_line(walk: dict, tmp_path: Path) -> None:
    """[sweep] names a parameter the scenario's own plant FMU does not have: one line naming it and the FMU, exit 2,
    before anything runs."""
    work = walk["work"] / "my_arm"
    text = (work / "accept.toml").read_text().replace('parameters = ["m2", "payload"]', 'parameters = ["m3"]')
    text = text.replace('design = "two_link_arm.toml"', f'design = "{work / "two_link_arm.toml"}"')
    text = text.replace('fmu = "fmus/TwoLinkArm.fmu"', f'fmu = "{work / "fmus" / "TwoLinkArm.fmu"}"')
    (tmp_path / "bad.toml").write_text(text)
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "fsmc-harness"), "accept", "--scenario", "bad.toml",
                           "--dist", str(work / "fmus")], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == "", proc.stdout + proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.strip().endswith(
        "[sweep] parameters: 'm3' is not a parameter of the plant FMU TwoLinkArm.fmu"), proc.stderr
