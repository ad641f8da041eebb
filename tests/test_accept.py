"""`fsmc-harness accept` on our FMUs (all checks pass) and on FMUs made wrong on purpose in the test: a controller
rebuilt with one gain changed by 1e-6 and a plant with 1 % more Coulomb friction (each must fail, with a verdict
naming the check and the numbers), a controller that lacks the interface, and unreadable input (exit 2)."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from harness.reproduction import accept
from harness.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
DIST = ROOT / "dist"


def rebuilt(tmp: Path, model: str, variable: str, old: str, new: str) -> Path:
    """Build both FMUs from a copy of fmu_src/ in which `variable`'s start value of `model` is `new` instead of
    `old`; return the patched model's FMU."""
    shutil.copytree(ROOT / "fmu_src", tmp / "fmu_src", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "build_fmu.py", tmp / "build_fmu.py")
    for tree in ("harness", "native"):  # the build's design loader and SSP wiring, and the batch runner it builds
        shutil.copytree(ROOT / tree, tmp / tree, ignore=shutil.ignore_patterns("__pycache__"))
    toml = tmp / "fmu_src" / model / "model.toml"
    text = toml.read_text()
    pattern = re.compile(rf'(name = "{variable}"\n(?:[^\[]*?\n)*?start = ){re.escape(old)}\n')
    patched, count = pattern.subn(rf"\g<1>{new}\n", text)
    assert count == 1, f"{variable} start = {old} not found in {toml}"
    toml.write_text(patched)
    subprocess.run([sys.executable, str(tmp / "build_fmu.py"), "--dist", str(tmp / "dist"), "--build-dir",
                    str(tmp / "build")], check=True, capture_output=True, text=True)
    return tmp / "dist" / f"{model}.fmu"


@pytest.fixture(scope="module")
def wrong_gain(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """fsmc.fmu with the disturbance bound v of (31), the gain of the switching term (35), 0.11 -> 0.110001."""
    return rebuilt(tmp_path_factory.mktemp("gain"), "fsmc", "v_bound", "0.11", "0.110001")


@pytest.fixture(scope="module")
def more_friction(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """hydraulic_axis.fmu with 1 % more Coulomb friction: F_c 120 -> 121.2 N."""
    return rebuilt(tmp_path_factory.mktemp("friction"), "hydraulic_axis", "F_c", "120.0", "121.2")


def verdicts(output: str) -> dict[str, str]:
    """check name -> the verdict line's rest ('PASS  ...' / 'FAIL  ...') from the printed table."""
    rows = {}
    for line in output.splitlines():
        match = re.match(r"^(.*?)\s{2,}(PASS|FAIL)\s{2,}(.*)$", line)
        if match:
            rows[match.group(1)] = f"{match.group(2)} {match.group(3)}"
    return rows


def test_our_fmus_pass_and_junit_is_written(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    junit = tmp_path / "accept.xml"
    assert main(["accept", "--controller", str(DIST / "fsmc.fmu"), "--junit", str(junit)]) == 0
    rows = verdicts(capsys.readouterr().out)
    assert len(rows) == 5 and all(v.startswith("PASS") for v in rows.values()), rows
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite.get("tests") == "5" and suite.get("failures") == "0"
    assert [c.get("name") for c in suite.iter("testcase")] == list(rows)


def test_controller_with_one_gain_off_by_1e6_fails(wrong_gain: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    junit = tmp_path / "accept.xml"
    assert main(["accept", "--controller", str(wrong_gain), "--junit", str(junit)]) == 1
    rows = verdicts(capsys.readouterr().out)
    verdict = rows["controller vs oracle (identical inputs)"]
    assert verdict.startswith("FAIL")
    worst = float(re.search(r"= ([0-9.e+-]+) V", verdict).group(1))
    assert worst > 1e-9  # the numbers: above the 1e-9 V tolerance, and of the size of the change
    assert worst < 1e-4
    assert rows["interface contract (controller: fsmc)"].startswith("PASS")
    failures = {c.get("name"): c.find("failure") for c in ET.parse(junit).getroot().iter("testcase")}
    assert failures["controller vs oracle (identical inputs)"] is not None
    assert "max |u_FMU - u_oracle|" in failures["controller vs oracle (identical inputs)"].get("message")


def test_plant_with_one_percent_more_friction_fails(more_friction: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["accept", "--controller", str(DIST / "fsmc.fmu"), "--plant", str(more_friction)]) == 1
    rows = verdicts(capsys.readouterr().out)
    verdict = rows["closed loop vs oracle (x)"]
    assert verdict.startswith("FAIL") and "tolerance 1e-06 m" in verdict
    assert float(re.search(r"= ([0-9.e+-]+) m over", verdict).group(1)) > 1e-6
    assert rows["controller vs oracle (identical inputs)"].startswith("PASS")  # the controller is ours


def test_a_plant_given_as_controller_fails_the_contract(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["accept", "--controller", str(DIST / "hydraulic_axis.fmu")]) == 1
    rows = verdicts(capsys.readouterr().out)
    contract = rows["interface contract (controller: fsmc)"]
    assert contract.startswith("FAIL") and "no input 'x_ref'" in contract
    assert rows["controller_vs_oracle"] == "FAIL not run: an interface contract check failed"


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "missing.fmu", "FMU not found"),
    (lambda d: (d / "text.fmu").write_text("not a zip") and d / "text.fmu", "not a zip archive"),
])
def test_unreadable_controller_is_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str], make,
                                            message: str) -> None:
    junit = tmp_path / "accept.xml"
    assert main(["accept", "--controller", str(make(tmp_path)), "--junit", str(junit)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not junit.exists()


def test_contracts_agree_with_the_model_definitions() -> None:
    """Every contract variable is declared in fmu_src/<model>/model.toml with that causality, type and unit."""
    import tomllib

    for name, interface in accept.load_contracts().items():
        model = tomllib.loads((ROOT / "fmu_src" / name / "model.toml").read_text())
        declared = {v["name"]: v for v in model["variable"]}
        for var in interface.variables:
            got = declared[var.name]
            assert (got["causality"], got["type"], got.get("unit")) == (var.causality, var.type, var.unit), var.name
