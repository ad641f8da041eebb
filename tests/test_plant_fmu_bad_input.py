"""A design scenario with `[plant] fmu` (a plant FMU of the user's, harness/design/plant_fmu.py): every problem the
master can see in the FMU or the scenario is one line on stderr, exit code 2, and nothing written. The FMUs: the
pythonfmu DC motor of designs/examples/dc_motor/ (built once, FMI 2.0, with units and empty dependency lists) and
the design plant FMUs of dist/ (FMI 2.0 and 3.0; their dx[i] depend on u directly). The commands run in this
process (harness.cli.main.main, as the console command calls it) to keep the file cheap."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from harness import paths
from harness.cli.main import main
from harness.simulation.fmu import FMI_VERSION_ENV

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "designs" / "examples" / "dc_motor"
DIST = ROOT / "dist"
PYTHONFMU = Path(sys.executable).parent / "pythonfmu"

DC = f"""[scenario]
name = "bad"
title = "t"
source = "s"
design = "dc_motor.toml"
duration = 0.01
plant_step = 0.001
controller_period = 0.001

[initial]
x0 = [0.0, 0.0, 0.0]

[reference]
kind = "step"
value = [1.0, 0.0, 0.0]

[plant]
fmu = "DcMotor.fmu"
states = ["theta", "omega", "current"]
inputs = ["voltage"]
"""

TWO_MASS = """[scenario]
name = "bad"
title = "t"
source = "s"
design = "two_mass_drive"
duration = 0.01
plant_step = 0.001
controller_period = 0.001

[initial]
x0 = [0.0, 0.0, 0.0, 0.0]

[plant]
fmu = "{fmu}"
states = [{states}]
inputs = ["u[1]"]
"""
X = '"x[1]", "x[2]", "x[3]", "x[4]"'


def _with(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new)


def _no_cosimulation(folder: Path) -> None:
    source, target = folder / "DcMotor.fmu", folder / "NoCs.fmu"
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                start = text.index("<CoSimulation")
                text = text[:start] + text[text.index("/>", start) + 2:]
                data = text.encode()
            zout.writestr(item, data)


def _edit_motor(*replacements: tuple[str, str]):
    """A preparation that rewrites DcMotor.fmu's modelDescription.xml in the folder (each old text must occur)."""
    def prepare(folder: Path) -> None:
        source, target = folder / "DcMotor.fmu", folder / "Edited.fmu"
        with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item)
                if item.filename == "modelDescription.xml":
                    text = data.decode()
                    for old, new in replacements:
                        assert old in text, old
                        text = text.replace(old, new, 1)
                    data = text.encode()
                zout.writestr(item, data)
        target.replace(source)
    return prepare


CURRENT = '<ScalarVariable name="current" valueReference="2" causality="output">\n\t\t\t<Real unit="A"/>'
THETA = '<ScalarVariable name="theta" valueReference="0" causality="output">\n\t\t\t<Real unit="rad"/>'
R = '<ScalarVariable name="R" valueReference="4" causality="parameter" variability="fixed">'


# (label, scenario text, design edit (old, new) or None, preparation of the folder or None, message)
CASES = [
    ("fmu file missing", _with(DC, '"DcMotor.fmu"', '"Missing.fmu"'), None, None, "Missing.fmu: no such file"),
    ("fmu not readable", DC, None, lambda d: (d / "DcMotor.fmu").chmod(0), "cannot be read (permission denied)"),
    ("fmu not an FMU", _with(DC, '"DcMotor.fmu"', '"dc_motor.toml"'), None, None, "not a zip archive"),
    ("fmu without Co-Simulation", _with(DC, '"DcMotor.fmu"', '"NoCs.fmu"'), None, _no_cosimulation,
     "not a Co-Simulation FMU"),
    ("fmu with A", _with(DC, "[plant]\n", "[plant]\nA_scale = [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]]\n"),
     None, None, "A_scale (perturbations of that plant) cannot come with it"),
    ("fmu with a disturbance", DC + '\n[disturbance]\nkind = "step"\nvalue = [0.0, 1.0, 0.0]\n', None, None,
     "w enters the design's linear plant only"),
    ("states without fmu", _with(DC, 'fmu = "DcMotor.fmu"\n', ""), None, None,
     "states, inputs and start name variables of a plant FMU"),
    ("no states", _with(DC, 'states = ["theta", "omega", "current"]\n', ""), None, None, "fmu needs `states`"),
    ("too few states", _with(DC, '"theta", "omega", "current"', '"theta", "omega"'), None, None,
     "[plant] states: 2 names, the design has 3"),
    ("too many inputs", _with(DC, '["voltage"]', '["voltage", "voltage"]'), None, None,
     "[plant] inputs: 2 names, the design has 1"),
    ("unknown state", _with(DC, '"omega"', '"speed"'), None, None,
     "has no variable 'speed' (its outputs: current, omega, theta)"),
    ("state that is an input", _with(DC, '"current"', '"voltage"'), None, None,
     "voltage of DcMotor.fmu has causality input, not output"),
    ("input that is an output", _with(DC, '["voltage"]', '["current"]'), None, None,
     "current of DcMotor.fmu has causality output, not input"),
    ("state unit differs", DC, ('state_units = ["rad", "rad/s", "A"]', 'state_units = ["deg", "rad/s", "A"]'), None,
     "theta of DcMotor.fmu is in 'rad', the design dc_motor.toml declares 'deg'"),
    ("input unit differs", DC, ('input_units = ["V"]', 'input_units = ["mV"]'), None,
     "voltage of DcMotor.fmu is in 'V', the design dc_motor.toml declares 'mV'"),
    ("state not Real", DC, None, _edit_motor((CURRENT, CURRENT.replace('causality="output">', 'causality="output" '
                                                                    'variability="discrete">').replace(
        '<Real unit="A"/>', "<Integer/>"))),
     "current of DcMotor.fmu is Integer; the master connects Real (FMI 2.0) and Float64 (FMI 3.0) variables only"),
    ("state unit of its declaredType differs", DC, None, _edit_motor(
        ('<Unit name="A"/>', '<Unit name="A"/>\n\t\t<Unit name="deg"/>'),
        ("</UnitDefinitions>", '</UnitDefinitions>\n\t<TypeDefinitions>\n\t\t<SimpleType name="Angle">\n\t\t\t'
                               '<Real unit="deg"/>\n\t\t</SimpleType>\n\t</TypeDefinitions>'),
        (THETA, THETA.replace('<Real unit="rad"/>', '<Real declaredType="Angle"/>'))),
     "theta of DcMotor.fmu is in 'deg', the design dc_motor.toml declares 'rad'"),
    ("start of a constant", DC + "start = { R = 1.0 }\n", None, _edit_motor((R, R.replace(
        'causality="parameter" variability="fixed"', 'variability="constant"'))), "R of DcMotor.fmu is a constant"),
    ("start of an unknown variable", DC + "start = { theta0 = 1.0 }\n", None, None,
     "[plant] start: DcMotor.fmu has no variable 'theta0'"),
    ("start not finite", DC + "start = { theta_0 = nan }\n", None, None, "theta_0 = nan is not a finite number"),
    ("start of a calculated output", DC + "start = { theta = 1.0 }\n", None, None,
     "theta of DcMotor.fmu is calculated"),
    ("state with direct feedthrough", TWO_MASS.format(fmu=DIST / "two_mass_drive_plant.fmu",
                                                      states='"x[1]", "dx[2]", "x[3]", "x[4]"'), None, None,
     "dx[2] of two_mass_drive_plant.fmu depends directly on the input u[1]"),
    ("FMI 3.0: state that is an input", TWO_MASS.format(fmu=DIST / "fmi3" / "two_mass_drive_plant.fmu",
                                                        states='"x[1]", "x[2]", "w[3]", "x[4]"'), None, None,
     "w[3] of two_mass_drive_plant.fmu has causality input, not output"),
    ("FMI 3.0: state with direct feedthrough", TWO_MASS.format(fmu=DIST / "fmi3" / "two_mass_drive_plant.fmu",
                                                               states='"x[1]", "x[2]", "x[3]", "dx[4]"'), None, None,
     "dx[4] of two_mass_drive_plant.fmu depends directly on the input u[1]"),
    ("initial state differs from x0", TWO_MASS.format(fmu=DIST / "two_mass_drive_plant.fmu", states=X)
     + 'start = { "x0[1]" = 0.5 }\n', None, None, "[initial] x0 = [0.0, 0.0, 0.0, 0.0], but two_mass_drive_plant.fmu "
     "starts at x[1] = 0.5"),
]


@pytest.fixture(scope="module")
def motor_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """DcMotor.fmu, exported by pythonfmu from the example's class."""
    folder = tmp_path_factory.mktemp("dc_motor_fmu")
    subprocess.run([str(PYTHONFMU), "build", "-f", str(EXAMPLE / "dc_motor.py"), "-d", str(folder)], check=True,
                   capture_output=True, timeout=120)
    return folder / "DcMotor.fmu"


@pytest.mark.parametrize("label, text, edit, prepare, message", CASES, ids=[c[0] for c in CASES])
def test_plant_fmu_bad_input(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture,
                             motor_fmu: Path, label: str, text: str, edit, prepare, message: str) -> None:
    if label == "fmu not readable" and os.geteuid() == 0:
        monkeypatch.setattr(os, "access", lambda path, mode, **kw: not (mode == os.R_OK and
                                                                          Path(path).name == "DcMotor.fmu"))
    shutil.copy(motor_fmu, tmp_path / "DcMotor.fmu")
    design = (EXAMPLE / "dc_motor.toml").read_text()
    (tmp_path / "dc_motor.toml").write_text(design.replace(*edit) if edit else design)
    if prepare is not None:
        prepare(tmp_path)
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    monkeypatch.setenv(paths.DIST_ENV, str(DIST))
    monkeypatch.setenv(FMI_VERSION_ENV, "2")
    monkeypatch.chdir(tmp_path)
    code = main(["run-design", str(scenario), "--dist", str(DIST), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2, (code, captured.out, captured.err)
    assert captured.err.startswith("error: ") and captured.err.count("\n") == 1, captured.err
    assert message in captured.err, captured.err
    assert not out.exists(), sorted(out.rglob("*"))
