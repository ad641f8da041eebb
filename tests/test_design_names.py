"""Names and units of a design file ([plant] states, state_units, inputs, input_units) in its FMUs (FMI 2.0 and
3.0), run-design's CSV, sidecar and figures, the `design` printout; the output of interest ([scenario] output)
and its metrics (harness/design/metrics.py) on signals whose settling time and overshoot are known in closed
form."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

from harness.cli.main import main
from harness.design import naming
from harness.design.metrics import design_metrics
from harness.design.scenario import load_design_scenario, run_design_scenario
from harness.design.synthesis import load_design
from harness.errors import InputError
from harness.simulation.master import Recording

ROOT = Path(__file__).resolve().parents[1]
DIST = ROOT / "dist"


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _variables(fmu: Path) -> tuple[dict[str, ElementTree.Element], set[str]]:
    """name -> the variable's element (FMI 2.0: the type element carries unit; FMI 3.0: the variable itself), with
    its description copied onto it; and the unit names of UnitDefinitions."""
    with zipfile.ZipFile(fmu) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    units = {u.get("name") for u in root.iter("Unit")}
    out = {}
    for var in root.find("ModelVariables"):
        typed = var[0] if var.tag == "ScalarVariable" else var
        typed.set("description", var.get("description"))
        out[var.get("name")] = typed
    return out, units


def test_fmi2_elements_carry_the_design_units_and_names() -> None:
    """excavator.toml names x = (position [m], velocity [m/s], acceleration [m/s2]) and u = valve_voltage [V]:
    each FMI 2.0 element declares its unit (defined in UnitDefinitions) and ends its description with its name;
    dx_ref, the plant's dx and w are per second; s is unit-less and names its input channel."""
    controller, units = _variables(DIST / "excavator.fmu")
    assert controller["x[3]"].get("unit") == "m/s2" and controller["x_ref[1]"].get("unit") == "m"
    assert controller["x[2]"].get("description").endswith("; x[2]: velocity [m/s]")
    assert controller["dx_ref[1]"].get("unit") == "m/s" and controller["dx_ref[3]"].get("unit") == "(m/s2)/s"
    for name in ("u[1]", "u_eq[1]", "u_sw[1]", "u_fuzzy[1]"):
        assert controller[name].get("unit") == "V", name
    assert controller["s[1]"].get("unit") is None and controller["s[1]"].get("description").endswith(
        "s[1]: for input valve_voltage")
    assert {"m", "m/s", "m/s2", "(m/s2)/s", "V"} <= units
    plant, plant_units = _variables(DIST / "excavator_plant.fmu")
    assert plant["x[1]"].get("unit") == "m" and plant["x0[3]"].get("unit") == "m/s2"
    assert plant["w[1]"].get("unit") == "m/s" and plant["dx[2]"].get("unit") == "(m/s)/s"
    assert plant["u[1]"].get("unit") == "V" and plant["w[3]"].get("description").endswith("w[3]: acceleration "
                                                                                          "[(m/s2)/s]")
    assert {"m", "m/s2", "V"} <= plant_units


def test_fmi3_arrays_carry_a_shared_unit_and_every_element_name() -> None:
    """An FMI 3.0 array has one unit: two_input's u (both N.m) declares it, x (rad and rad/s) declares none; the
    array's description lists every element with its unit."""
    controller, units = _variables(DIST / "fmi3" / "two_input.fmu")
    assert controller["u"].get("unit") == "N.m" and controller["x"].get("unit") is None
    assert controller["x"].get("description").endswith(
        "; elements: q1_dev [rad], q2_dev [rad], q1_dot [rad/s], q2_dot [rad/s]")
    assert controller["u_eq"].get("description").endswith("; elements: tau1 [N.m], tau2 [N.m]")
    assert "N.m" in units
    plant, _ = _variables(DIST / "fmi3" / "two_input_plant.fmu")
    assert plant["u"].get("unit") == "N.m" and "elements: q1_dev [rad]" in plant["x"].get("description")


def _unnamed(tmp_path: Path) -> Path:
    """two_mass_drive.toml without its [plant] names and units."""
    text = (ROOT / "designs" / "two_mass_drive.toml").read_text(encoding="utf-8")
    kept = [line for line in text.splitlines() if not line.startswith(("states", "state_units", "inputs",
                                                                       "input_units"))]
    path = tmp_path / "unnamed.toml"
    path.write_text("\n".join(kept) + "\n", encoding="utf-8")
    return path


def test_column_rule_named_and_unnamed(tmp_path: Path) -> None:
    """Columns base[k] become base[name] for the kinds the file names; an unnamed design keeps x[1], u[1]."""
    named = load_design(ROOT / "designs" / "two_mass_drive.toml")
    recorded = ["time", "x[1]", "x_ref[4]", "dx_ref[1]", "w[2]", "u[1]", "u_eq[1]", "s[1]", "phi[1]"]
    assert list(naming.column_names(named, recorded).values()) == [
        "time", "x[theta_2]", "x_ref[omega_1]", "dx_ref[theta_2]", "w[omega_2]", "u[m_e]", "u_eq[m_e]", "s[m_e]",
        "phi[m_e]"]
    assert naming.column_units(named, recorded) == {
        "time": "s", "x[1]": "pu.s", "x_ref[4]": "pu", "dx_ref[1]": "pu.s/s", "w[2]": "pu/s", "u[1]": "pu",
        "u_eq[1]": "pu", "s[1]": "", "phi[1]": ""}
    unnamed = load_design(_unnamed(tmp_path))
    assert naming.column_names(unnamed, recorded) == {c: c for c in recorded}
    assert set(naming.column_units(unnamed, recorded).values()) == {"s", ""}
    assert naming.per_second("") == "" and naming.per_second("rad") == "rad/s"


def test_run_design_csv_figures_and_printout(tmp_path: Path) -> None:
    """`run-design two_input_step` (3 s at 2 ms: 1501 samples) writes named columns with their units in the
    sidecar, three PNGs that decode, and prints the output of interest; `design` prints names and units."""
    import matplotlib.image

    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "harness", "run-design", "two_input_step", "--out", str(out)],
                            cwd=ROOT, capture_output=True, text=True, timeout=120, env=_env())
    assert result.returncode == 0, result.stderr
    assert "output of interest: q1_dev" in result.stdout
    folder = out / "design_runs"
    header = (folder / "two_input_step_design.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header[0] == "time" and {"x[q1_dev]", "x_ref[q2_dev]", "w[q2_dot]", "u[tau1]", "u_fuzzy[tau2]",
                                    "s[tau1]"} <= set(header)
    assert not any(c.startswith(("x[1]", "u[1]")) for c in header)
    sidecar = json.loads((folder / "two_input_step_design.csv-metadata.json").read_text(encoding="utf-8"))
    units = {c["name"]: c["schema:unitText"] for c in sidecar["tableSchema"]["columns"]}
    assert units["x[q1_dev]"] == "rad" and units["x[q1_dot]"] == "rad/s" and units["w[q1_dot]"] == "(rad/s)/s"
    assert units["u[tau2]"] == "N.m" and units["s[tau1]"] == "-" and units["time"] == "s"
    for kind in ("states", "control", "phase"):
        image = matplotlib.image.imread(folder / f"two_input_step_design_{kind}.png")
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200


def test_design_printout_names_and_units(capsys: pytest.CaptureFixture[str]) -> None:
    """`design two_input` prints each state and input with its name and unit."""
    assert main(["design", "two_input"]) == 0
    printed = capsys.readouterr().out
    assert "states x: x[1] = q1_dev [rad], x[2] = q2_dev [rad], x[3] = q1_dot [rad/s]" in printed
    assert "inputs u: u[1] = tau1 [N.m], u[2] = tau2 [N.m]" in printed


def test_figure_labels_use_the_names(tmp_path: Path) -> None:
    """The figures' axis labels are the design's names and units (0.5 s of two_mass_drive_step: 501 samples)."""
    from harness.design.figures import design_run_figures

    scenario = load_design_scenario("two_mass_drive_step")
    raw = scenario.raw
    scenario = dataclasses.replace(scenario, raw=raw.model_copy(update={"scenario": raw.scenario.model_copy(
        update={"duration": 0.5})}))
    rec = run_design_scenario(scenario, DIST)
    assert rec.complete, rec.error
    written = design_run_figures(rec, scenario, tmp_path, "short", "two_mass_drive_step")
    labels = {path.name: set(found) for path, found in written.items()}
    assert {"theta_2 [pu.s]", "omega_2 [pu]", "m_s [pu]", "omega_1 [pu]", "time [s]"} <= labels["short_states.png"]
    assert {"m_e [pu]", "s[1] (m_e)"} <= labels["short_control.png"]
    assert labels["short_phase.png"] == {"theta_2 error [pu.s]", "omega_2 error [pu]"}
    assert all(path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for path in written)


def _recording(t: np.ndarray, y: np.ndarray, r: np.ndarray) -> Recording:
    """A two-state, one-input record whose first state is y with reference r (the others zero)."""
    zero = np.zeros_like(t)
    columns = {"time": t, "x[1]": y, "x[2]": zero, "x_ref[1]": r, "x_ref[2]": zero, "s[1]": zero,
               "phi[1]": zero, "u[1]": zero}
    return Recording(columns=columns, units={}, rows=len(t))


def test_output_metrics_of_known_responses() -> None:
    """First order y = 2 (1 - e^(-t/tau)): 2 % settling at tau ln 50, no overshoot. Second order, zeta = 0.5:
    overshoot 100 exp(-zeta pi / sqrt(1 - zeta^2)) = 16.3 %. A step in the output of interest is found in the
    second state as well (output=1). A constant offset of y is its steady-state error."""
    t = np.arange(0, 10.0 + 1e-9, 1e-4)
    tau = 0.5
    y = 2.0 * (1.0 - np.exp(-t / tau))
    r = np.full_like(t, 2.0)
    metrics = design_metrics(_recording(t, y, r), 2, 1)
    assert metrics["settling_time"] == pytest.approx(tau * math.log(50), abs=2e-4)
    assert metrics["overshoot"] == 0.0 and metrics["steady_state_error"] < 1e-6
    zeta, wn = 0.5, 4.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    y2 = 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    metrics = design_metrics(_recording(t, y2, np.ones_like(t)), 2, 1)
    assert metrics["overshoot"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)),
                                                 rel=1e-4)
    rec = _recording(t, np.zeros_like(t), np.zeros_like(t))
    rec.columns["x[2]"], rec.columns["x_ref[2]"] = y + 0.01, r
    metrics = design_metrics(rec, 2, 1, output=1)
    assert metrics["steady_state_error"] == pytest.approx(0.01, rel=1e-3)
    # the step is from y(0) = 0.01 to r = 2: |y - y_end| = 2 e^(-t/tau) within 2 % of 1.99
    assert metrics["settling_time"] == pytest.approx(tau * math.log(2 / (0.02 * 1.99)), abs=2e-4)
    still = design_metrics(_recording(t, np.zeros_like(t), np.zeros_like(t)), 2, 1)
    assert still["settling_time"] == 0.0 and math.isnan(still["overshoot"])


def test_output_must_be_a_state(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """[scenario] output that is not a state name: one line naming the file and key; the CLI exits 2 and writes
    nothing."""
    text = (ROOT / "designs" / "scenarios" / "two_input_step.toml").read_text(encoding="utf-8")
    path = tmp_path / "bad.toml"
    path.write_text(text.replace('output = "q1_dev"', 'output = "theta"').replace(
        'design = "two_input"', f'design = "{(ROOT / "designs" / "two_input.toml").as_posix()}"'), encoding="utf-8")
    with pytest.raises(InputError, match=r"\[scenario\] output: 'theta' is not a state of design two_input "
                                         r"\(states: q1_dev, q2_dev, q1_dot, q2_dot\)"):
        load_design_scenario(path)
    assert main(["run-design", str(path), "--out", str(tmp_path / "out")]) == 2
    stderr = capsys.readouterr().err
    assert len(stderr.strip().splitlines()) == 1 and "[scenario] output" in stderr
    assert not (tmp_path / "out").exists()


def test_unnamed_design_declares_no_units_and_bad_element_overrides_fail(tmp_path: Path) -> None:
    """A design without names and units generates FMUs without unit attributes or UnitDefinitions (as before);
    element overrides of the wrong length, or on a scalar, are refused naming the file and variable."""
    sys.path.insert(0, str(ROOT))
    import build_fmu

    codegen = build_fmu._codegen
    for template, identifier, sizes, overrides in build_fmu.design_models(_unnamed(tmp_path)):
        model = codegen.load_model(ROOT / "fmu_src" / template / "model.toml", sizes, overrides)
        for text in (codegen.render_model_description(model, "{0}"), codegen.render_model_description_fmi3(model,
                                                                                                           "{0}")):
            assert "UnitDefinitions" not in text and " unit=" not in text, identifier
        assert model.scalars()[0].description.endswith(("x[1]: x1", "u[1]: u1"))  # the default names describe it
    path = ROOT / "fmu_src" / "design_plant" / "model.toml"
    with pytest.raises(codegen.ModelDefinitionError, match=r"variable #1 \(u\): 2 units for 1 elements"):
        codegen.load_model(path, {"n": 3, "m": 1}, {"elements": {"u": {"units": ["V", "A"]}}})
    with pytest.raises(codegen.ModelDefinitionError, match=r"no variables named \['y'\]"):
        codegen.load_model(path, {"n": 3, "m": 1}, {"elements": {"y": {"units": ["V"]}}})
