"""`fsmc-harness accept` on our FMUs (all checks pass) and on FMUs made wrong on purpose in the test: a controller
rebuilt with one gain changed by 1e-6, one with c1 of (32) changed by 1e-6 relative, one whose reported s is off by
1e-6 relative, and a plant with 1 % more Coulomb friction (each must fail, with a verdict naming the check and the
numbers), a controller that lacks the interface, and unreadable input (exit 2)."""
from __future__ import annotations

import re
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import build_fmu
from harness.reproduction import accept
from harness.reproduction import oracle_checks as acceptance
from harness.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
DIST = ROOT / "dist"


def start_value(model: str, variable: str) -> float:
    """The start value of `variable` in fmu_src/<model>/model.toml."""
    declared = tomllib.loads((ROOT / "fmu_src" / model / "model.toml").read_text())["variable"]
    (entry,) = [v for v in declared if v["name"] == variable]
    return float(entry["start"])


def rebuilt(tmp: Path, model: str, starts: dict[str, float] | None = None,
            patch: tuple[str, str] | None = None) -> Path:
    """Build fmu_src/<model>/ alone, linux64 and both FMI versions, into tmp/dist with build_fmu's API
    (build_fmu.build_model): with the start values `starts` instead of model.toml's, and, if patch = (old, new),
    from a copy of its model.c in which the one occurrence of `old` is `new`. Returns the FMI 2.0 FMU."""
    model_toml, sources = build_fmu.model_inputs(model)
    if patch is not None:
        old, new = patch
        (source,) = [s for s in sources if s.name == "model.c"]
        text = source.read_text()
        assert text.count(old) == 1, f"{old!r} is not once in {source}"
        copy = tmp / "src" / "model.c"
        copy.parent.mkdir(parents=True)
        copy.write_text(text.replace(old, new))
        sources = [copy if s == source else s for s in sources]
    products = build_fmu.build_model(model_toml, sources, tmp / "dist", tmp / "build", [build_fmu.linux64()],
                                     overrides={"starts": dict(starts or {})})
    return products[0]


@pytest.fixture(scope="module")
def wrong_gain(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """fsmc.fmu with the disturbance bound v of (31), the gain of the switching term (35), 0.11 -> 0.110001."""
    assert start_value("fsmc", "v_bound") == 0.11
    return rebuilt(tmp_path_factory.mktemp("gain"), "fsmc", {"v_bound": 0.110001})


@pytest.fixture(scope="module")
def wrong_c1(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """fsmc.fmu with c1 of the switching function (32) changed by 1e-6 relative: its default start value (100)
    times 1 + 1e-6."""
    return rebuilt(tmp_path_factory.mktemp("c1"), "fsmc", {"c1": start_value("fsmc", "c1") * (1 + 1e-6)})


@pytest.fixture(scope="module")
def more_friction(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """hydraulic_axis.fmu with 1 % more Coulomb friction: F_c 120 -> 121.2 N."""
    assert start_value("hydraulic_axis", "F_c") == 120.0
    return rebuilt(tmp_path_factory.mktemp("friction"), "hydraulic_axis", {"F_c": 121.2})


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


def test_controller_with_c1_off_by_1e6_relative_fails(wrong_c1: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """c1 * (1 + 1e-6) changes s = e3 + c2 e2 + c1 e1 by 1e-6 c1 e1: relative to |c1 e1| + |c2 e2| + |e3| at most
    1e-6, and close to it where the c1 e1 term dominates, which the message must show."""
    junit = tmp_path / "accept.xml"
    assert main(["accept", "--controller", str(wrong_c1), "--junit", str(junit)]) == 1
    rows = verdicts(capsys.readouterr().out)
    verdict = rows["controller vs oracle (identical inputs)"]
    assert verdict.startswith("FAIL")
    worst_s = float(re.search(r"\(\|c1 e1\| \+ \|c2 e2\| \+ \|e3\|\) = ([0-9.e+-]+) ", verdict).group(1))
    assert 0.9e-6 < worst_s < 1.001e-6, verdict
    assert f"tolerance {acceptance.S_TOLERANCE:g})" in verdict
    assert rows["interface contract (controller: fsmc)"].startswith("PASS")
    failure = {c.get("name"): c.find("failure") for c in ET.parse(junit).getroot().iter("testcase")}[
        "controller vs oracle (identical inputs)"]
    assert failure is not None and "max |s_FMU - s_oracle|" in failure.get("message")


def test_controller_reporting_a_wrong_s_fails(tmp_path: Path) -> None:
    """A controller whose law is right but whose output s is 1e-6 relative off (the model.c line `R(s) = s;`
    mutated) fails the law check on s alone: u and its terms still agree to 1e-9 V."""
    fmu = rebuilt(tmp_path, "fsmc", patch=("R(s) = s;", "R(s) = s * (1.0 + 1e-6);"))
    result = acceptance.check_controller_vs_oracle(acceptance.load_oracle_module(), samples=50, fmu_path=fmu)
    assert not result.passed
    worst_u = float(re.search(r"u_fuzzy = ([0-9.e+-]+) V", result.summary).group(1))
    worst_s = float(re.search(r"\|e3\|\) = ([0-9.e+-]+) ", result.summary).group(1))
    assert worst_u <= acceptance.U_TOLERANCE and 0.9e-6 < worst_s < 1.001e-6, result.summary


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
