"""Design scenarios of the tracking modes "output" and "model" ([tracking] of a design file, issue 22 item 2): the
scenario's `[reference] r` (m values) reaches the controller FMU as the exogenous inputs r[j], the run records
r[j] and y[j] = (C_y x)_j, and `accept --design` feeds r to the FMU and the oracle alike.

The designs and scenarios are the shipped examples of designs/examples/tracking/: designs/two_input.toml (the
two-link arm, n = 4, m = 2) with [tracking] added, y = the two joint deviations (C_y picks q1_dev, q2_dev), and
for "model" the reference model's poles -4, -5, -6, -7; their FMUs are built once, linux64 only, into the test
build cache. The runs (OUTPUT_step.toml) are 3 s at 2 ms (1500 steps, as the shipped two_input_step) with the step
r = (0.1, -0.1) rad at t = 0.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from build_cache import build_inputs, cached, key
from fmu_helpers import ROOT
from harness.cli.main import main
from harness.design.accept import sample_by_sample
from harness.design.scenario import load_design_scenario
from harness.errors import InputError

EXAMPLES = ROOT / "designs" / "examples" / "tracking"
TRACKING = ("output", "model")
R_STEP = [0.1, -0.1]


def design_text(mode: str) -> str:
    """The shipped design two_input_<mode> (designs/examples/tracking/)."""
    return (EXAMPLES / f"two_input_{mode}.toml").read_text(encoding="utf-8")


def scenario_text(mode: str, reference: str = f'kind = "step"\nr = {R_STEP}\ntime = 0.0', output: str = "") -> str:
    return f"""
[scenario]
name = "two_input_{mode}_step"
title = "two-link arm, step of r"
source = "made up for the test"
design = "two_input_{mode}.toml"
duration = 3.0
plant_step = 0.002
controller_period = 0.002
{output}
[initial]
x0 = [0.0, 0.0, 0.0, 0.0]
[reference]
{reference}
"""


def _build(folder: Path) -> None:
    env = {**os.environ, "MINGW_CC": "no-such-cross-compiler"}
    for mode in TRACKING:
        path = folder / f"two_input_{mode}.toml"
        path.write_text(design_text(mode), encoding="utf-8")
        result = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--design", str(path), "--dist",
                                 str(folder / "dist"), "--build-dir", str(folder / "build")],
                                capture_output=True, text=True, env=env)
        assert result.returncode == 0, result.stderr


@pytest.fixture(scope="module")
def built() -> Path:
    """The folder with two_input_output.toml, two_input_model.toml and dist/ (their FMUs, FMI 2.0 and 3.0,
    linux64)."""
    return cached("design-tracking", key(build_inputs(), [design_text(m) for m in TRACKING]), _build)


@pytest.fixture
def harness(capsys: pytest.CaptureFixture):
    """fsmc-harness in this process (no interpreter start-up per command): (exit code, stdout, stderr); its
    commands are given no --dist (the harness's FMU folder is fixed at its import)."""

    def run(*args: str) -> tuple[int, str, str]:
        code = main(list(args))
        captured = capsys.readouterr()
        return code, captured.out, captured.err
    return run


def write_scenario(tmp_path: Path, mode: str, **kwargs) -> Path:
    (tmp_path / f"two_input_{mode}.toml").write_text(design_text(mode), encoding="utf-8")
    path = tmp_path / f"{mode}_step.toml"
    path.write_text(scenario_text(mode, **kwargs), encoding="utf-8")
    return path


@pytest.mark.parametrize("mode", list(TRACKING))
def test_accept_design_feeds_r(built: Path, harness, mode: str) -> None:
    """`accept --design` of each mode's design passes: the law check gives the FMU and the oracle the same random
    r (and the FMU other random x_ref, dx_ref, which it ignores), the oracle making x_ref from r itself. Measured:
    law vs oracle 1.6e-11 (output) and 1.7e-11 (model) of its scale (tolerance 1e-9); the check as it was before r
    was fed (x_ref only) gives 6.2e4 for the output design."""
    dist = built / "dist"
    code, out, err = harness("accept", "--controller", str(dist / f"two_input_{mode}.fmu"), "--plant",
                             str(dist / f"two_input_{mode}_plant.fmu"), "--design",
                             str(EXAMPLES / f"two_input_{mode}.toml"))
    assert code == 0, out + err
    assert "law vs oracle" in out


@pytest.mark.parametrize("mode", list(TRACKING))
def test_run_design_step_of_r(built: Path, tmp_path: Path, mode: str) -> None:
    """`run-design` of the shipped step of r (designs/examples/tracking/MODE_step.toml): the CSV has r[j] and y[j]
    (and no x_ref: the FMU makes its own), y settles at r, and sample by sample the loop is the oracle's (its law
    at the oracle's x_ref of r, its exact plant step) to 1e-9. Measured (3 s at 2 ms): |y(3 s) - r| = 8.9e-7 rad (output), 1.8e-6 rad (model), tolerance 1e-4 rad
    (1e-3 of |r_j|; a 2 s run leaves 9.8e-5 in mode model, too close to it); sample by sample law 2.1e-14
    (output), 7.2e-13 (model), plant step 5.6e-16."""
    path = EXAMPLES / f"{mode}_step.toml"
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "harness", "run-design", str(path), "--dist", str(built / "dist"),
                             "--out", str(out)], capture_output=True, text=True, cwd=ROOT)  # --dist: a new process
    assert result.returncode == 0, result.stdout + result.stderr
    assert "output of interest: y1" in result.stdout
    frame = pd.read_csv(out / "design_runs" / f"two_input_{mode}_step_design.csv")
    assert {"r[1]", "r[2]", "y[1]", "y[2]"} <= set(frame.columns)
    assert not any(c.startswith("x_ref") for c in frame.columns)
    y_end = frame[["y[1]", "y[2]"]].to_numpy()[-1]
    print(f"mode {mode}: y(end) - r = {y_end - R_STEP}")
    np.testing.assert_allclose(frame[["r[1]", "r[2]"]].to_numpy()[-1], R_STEP)
    np.testing.assert_allclose(y_end, R_STEP, atol=1e-3 * 0.1)
    law, step = sample_by_sample(load_design_scenario(path), built / "dist")
    print(f"mode {mode}: sample by sample law {law:.2e}, plant step {step:.2e}")
    assert law <= 1e-9 and step <= 1e-9


def test_reference_key_must_fit_the_mode(tmp_path: Path, harness) -> None:
    """`value` (x_ref) for a design that tracks outputs, `r` for one in mode 'state', a state as the output of
    interest of a design that tracks outputs, and r of the wrong length: one line each, exit 2 from the command."""
    path = write_scenario(tmp_path, "output", reference='kind = "step"\nvalue = [0.1, 0.0, 0.0, 0.0]')
    code, _, err = harness("run-design", str(path), "--out", str(tmp_path / "out"))
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "[reference] value" in err and "give r" in err
    assert not (tmp_path / "out").exists()
    cases = {"[reference] r: must be 2": dict(reference='kind = "step"\nr = [0.1]'),
             "[scenario] output: 'q1_dev' is not an output": dict(output='output = "q1_dev"')}
    for message, kwargs in cases.items():
        with pytest.raises(InputError, match=message.replace("[", r"\[").replace("]", r"\]")):
            load_design_scenario(write_scenario(tmp_path, "output", **kwargs))
    state = tmp_path / "state_step.toml"
    state.write_text(scenario_text("x").replace('design = "two_input_x.toml"',
                                                f'design = "{ROOT / "designs" / "two_input.toml"}"'), encoding="utf-8")
    with pytest.raises(InputError, match=r"\[reference\] r: design two_input is in \[tracking\] mode 'state'"):
        load_design_scenario(state)


def test_accept_scenario_reads_y(built: Path, tmp_path: Path) -> None:
    """`accept --scenario`'s criteria read the output of interest y1 = q1_dev against r1 in mode output (the
    nominal plant, no [sweep]): settling within 1.5 s (measured 1.066 s) and |y1 - r1| below 1e-4 rad from 2.5 s
    on; a limit of 1e-7 rad fails (measured: the peak |y1 - r1| from 2.5 s is 6.6e-6 rad)."""
    from harness.reproduction.scenario_accept import design_verdicts

    text = (EXAMPLES / "output_step.toml").read_text(encoding="utf-8")
    (tmp_path / "two_input_output.toml").write_text(design_text("output"), encoding="utf-8")
    limits = {}
    for limit in (1e-4, 1e-7):
        path = tmp_path / f"accept_{limit:g}.toml"
        path.write_text(text + f"\n[accept]\nsettling_time_max = 1.5\ntracking_error_max = {limit}\n"
                        "tracking_error_after = 2.5\n", encoding="utf-8")
        verdicts, _, _ = design_verdicts(str(path), "design", {}, built / "dist")
        limits[limit] = {v.criterion.name: (v.value, v.met) for v in verdicts}
    print(limits)
    assert all(met for _, met in limits[1e-4].values())
    assert limits[1e-7]["settling_time"][1] and not limits[1e-7]["tracking_error"][1]
