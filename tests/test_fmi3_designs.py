"""The design scenarios (designs/scenarios/) on the FMI 3.0 twins of the design FMUs (dist/fmi3/NAME.fmu and
NAME_plant.fmu, whose vectors and matrices are FMI 3.0 arrays): the harness names their elements by the FMI 2.0
names (harness/simulation/fmi3_elements.py), and every run equals the FMI 2.0 run bit for bit; setting one element writes the
whole array without disturbing the others; a bad element name is one InputError; `run-design --fmi 3` writes the
CSV of `--fmi 2` byte for byte and `accept --design --fmi 3` gives the verdicts of --fmi 2 on the twins."""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from fmpy import read_model_description

from fmu_helpers import DIST, ROOT

from harness.design.report_section import shipped_scenarios
from harness.design.scenario import design_system, load_design_scenario, run_design_scenario
from harness.errors import InputError
from harness.simulation.fmi3_elements import element_table, scalar_outputs
from harness.simulation.fmu import FMI_VERSION_ENV, Fmu, use_fmi_version
from harness.simulation.master import Master

CONTROLLERS = {"smc": {"fuzzy_mode": 0}, "design": {}}


@pytest.fixture
def fmi_env(monkeypatch: pytest.MonkeyPatch):
    """Leaves the harness's FMI version choice as it was after the test."""
    monkeypatch.delenv(FMI_VERSION_ENV, raising=False)
    yield
    os.environ.pop(FMI_VERSION_ENV, None)


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != FMI_VERSION_ENV}


@pytest.mark.parametrize("scenario", shipped_scenarios())
@pytest.mark.parametrize("controller", sorted(CONTROLLERS))
def test_design_scenarios_bit_identical(fmi_env, scenario: str, controller: str) -> None:
    """Every design scenario, plain SMC and the design's law, on dist/fmi3/ (the --fmi 3 path): the same columns
    and units, every column equal to the FMI 2.0 run bit for bit."""
    loaded = load_design_scenario(scenario)
    recordings = []
    for version in (2, 3):
        use_fmi_version(version)
        rec = run_design_scenario(loaded, DIST, CONTROLLERS[controller])
        assert rec.complete, rec.error
        recordings.append(rec)
    fmi2, fmi3 = recordings
    assert fmi2.rows == fmi3.rows == len(loaded.times())
    assert list(fmi2.columns) == list(fmi3.columns) and fmi2.units == fmi3.units
    for column in fmi2.columns:
        assert np.array_equal(fmi2.columns[column], fmi3.columns[column]), column
    n, m = loaded.design.n, loaded.design.m
    assert max(np.ptp(fmi2.columns[f"x[{i}]"]) for i in range(1, n + 1)) > 1e-3  # a run that does something
    assert max(np.ptp(fmi2.columns[f"u[{j}]"]) for j in range(1, m + 1)) > 0


@pytest.mark.parametrize("design", ["excavator", "two_input"])
def test_element_table_is_the_fmi2_scalar_list(design: str) -> None:
    """Derived from the FMI 3.0 description alone: the FMI 2.0 names in order, each keyed by the FMI 2.0 value
    reference, sharing the array's causality and type; the outputs' dependencies are FMI 2.0's."""
    for name in (design, f"{design}_plant"):
        md2 = read_model_description(str(DIST / f"{name}.fmu"))
        md3 = read_model_description(str(DIST / "fmi3" / f"{name}.fmu"))
        table = element_table(md3)
        table.pop("time")
        assert list(table) == [v.name for v in md2.modelVariables]
        for var in md2.modelVariables:
            assert table[var.name].key == var.valueReference, var.name
            assert table[var.name].variable.causality == var.causality, var.name
        assert sorted(scalar_outputs(md3), key=str) == sorted(scalar_outputs(md2), key=str)
        assert any(e.size > 1 for e in table.values())


def _values_after(path: Path, sets: list[dict[str, float]], names: list[str]) -> list[float]:
    """Apply each dict of start values in turn, initialize, read `names`."""
    fmu = Fmu(path, "rmw")
    try:
        for values in sets:
            fmu.set_values(values)
        fmu.initialize({})
        return fmu.get_values(names)
    finally:
        fmu.close()


def _refusal(path: Path, values: dict[str, float]) -> str:
    """The InputError of setting values the FMU refuses."""
    fmu = Fmu(path, "refuse")
    try:
        with pytest.raises(InputError) as caught:
            fmu.set_values(values)
        return str(caught.value)
    finally:
        fmu.close()


def test_one_element_set_keeps_the_others() -> None:
    """Read-modify-write: A[2,3], A[1,1] and x0[2] set one at a time on the plant leave every other element of A
    and x0 at its start value, phi_bl[2] of a two-input controller leaves phi_bl[1]; after a reset the starts are
    back; a value the FMU refuses in one element (phi_bl[1] < 0) is an InputError naming that element. The same
    numbers as FMI 2.0."""
    plant = [f"A[{i},{k}]" for i in (1, 2, 3) for k in (1, 2, 3)] + ["x0[1]", "x0[2]", "x0[3]", "B[3,1]"]
    results = {}
    for version in (2, 3):
        folder = DIST if version == 2 else DIST / "fmi3"
        values = _values_after(folder / "excavator_plant.fmu", [{"A[2,3]": 7.0}, {"A[1,1]": -2.0, "x0[2]": 0.5}],
                               plant)
        law = _values_after(folder / "two_input.fmu", [{"phi_bl[2]": 0.2}], ["phi_bl[1]", "phi_bl[2]"])
        refused = _refusal(folder / "two_input.fmu", {"phi_bl[2]": 0.1, "phi_bl[1]": -1.0})
        fmu = Fmu(folder / "excavator_plant.fmu", "reset")
        controller = Fmu(folder / "two_input.fmu", "starts")
        try:
            fmu.initialize({"A[3,3]": 5.0})
            fmu.reset()
            fmu.initialize({"B[3,1]": 1.5})
            after_reset = fmu.get_values(plant)
            starts = [fmu.start_value(n) for n in plant]
            phi_bl_start = controller.start_value("phi_bl[1]")
        finally:
            fmu.close()
            controller.close()
        assert "rejected phi_bl[1] = -1.0" in refused and "out of range" in refused and "\n" not in refused
        results[version] = (values, law, after_reset, starts, phi_bl_start)
    assert results[2] == results[3]
    values, law, after_reset, starts, phi_bl_start = results[3]
    changed = {0: -2.0, 5: 7.0, 10: 0.5}  # A[1,1], A[2,3] (row-major), x0[2]
    assert values == [changed.get(k, s) for k, s in enumerate(starts)] and values != starts
    assert law == [phi_bl_start, 0.2] and phi_bl_start >= 0
    assert after_reset == [1.5 if k == 12 else s for k, s in enumerate(starts)]


@pytest.mark.parametrize("name", ["phi_bl[2]", "x[4]", "C[1,4]", "K_E[1]", "C[3]", "x", "phi_bl"])
def test_bad_element_name_is_one_input_error(fmi_env, name: str) -> None:
    """Under FMI 3 an element that does not exist (index beyond the size, wrong rank, the FMI 3.0 array name
    itself) is one InputError naming it and the FMU, before the run starts."""
    use_fmi_version(3)
    scenario = load_design_scenario("excavator_linear_step")
    with pytest.raises(InputError) as caught:
        run_design_scenario(scenario, DIST, {name: 0.1})
    message = str(caught.value)
    assert f"unknown variable '{name}' of excavator.fmu" in message and "\n" not in message
    assert "phi_bl[1]" in message  # the known names are the FMI 2.0 ones


def test_feedthrough_check_sees_fmi3_arrays(fmi_env) -> None:
    """The master's order check reads the FMI 3.0 dependencies in FMI 2.0 names: the controller before the plant
    would read u[1] computed from a stale x[1..3], refused under both versions."""
    scenario = load_design_scenario("excavator_linear_step")
    system = design_system(scenario.design, 0.001, 0.001)
    reversed_order = dataclasses.replace(system, components=tuple(reversed(system.components)))
    for version in (2, 3):
        use_fmi_version(version)
        with pytest.raises(InputError, match=r"depends on it directly"):
            Master.load(reversed_order, DIST)


def test_cli_run_design_fmi3_writes_the_same_csv(tmp_path: Path) -> None:
    """`python -m harness run-design excavator_linear_step --fmi 3` exits 0 and writes the CSV (and its metadata)
    of the --fmi 2 run byte for byte; a bad element name exits 2 with one line and no traceback."""
    written = {}
    for version in (2, 3):
        out = tmp_path / f"fmi{version}"
        result = subprocess.run([sys.executable, "-m", "harness", "run-design", "excavator_linear_step", "--fmi",
                                 str(version), "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                                timeout=120, env=_env())
        assert result.returncode == 0, result.stderr
        written[version] = {p.name: p.read_bytes() for p in (out / "design_runs").iterdir()}
    assert any(name.endswith(".csv") for name in written[2]) and written[2] == written[3]
    bad = subprocess.run([sys.executable, "-m", "harness", "run-design", "excavator_linear_step", "--fmi", "3",
                          "--set", "phi_bl[2]=0.1", "--out", str(tmp_path / "bad")], cwd=ROOT, capture_output=True,
                         text=True, timeout=120, env=_env())
    assert bad.returncode == 2
    assert "unknown variable 'phi_bl[2]'" in bad.stderr and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def _accept(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "harness", "accept", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env=_env())


def test_cli_accept_design_fmi3(tmp_path: Path) -> None:
    """`accept --design designs/two_input.toml --controller dist/two_input.fmu --fmi 3` checks the FMI 3.0 twins
    (the JUnit XML names them): every check passes with the verdict table of --fmi 2, number for number; the twin
    of another design fails the contract naming a missing element; --fmi 3 without --design is bad input."""
    junit = tmp_path / "accept.xml"
    design, controller = "designs/two_input.toml", str(DIST / "two_input.fmu")
    fmi3 = _accept("--design", design, "--controller", controller, "--fmi", "3", "--junit", str(junit))
    assert fmi3.returncode == 0, fmi3.stdout + fmi3.stderr
    assert "3 of 3 checks passed" in fmi3.stdout
    text = junit.read_text(encoding="utf-8")
    assert str(DIST / "fmi3" / "two_input.fmu") in text and str(DIST / "fmi3" / "two_input_plant.fmu") in text
    fmi2 = _accept("--design", design, "--controller", controller)
    assert fmi2.returncode == 0 and fmi2.stdout.splitlines()[:-1] == fmi3.stdout.splitlines()[:-1]  # the table
    other = _accept("--design", design, "--controller", str(DIST / "excavator.fmu"), "--fmi", "3")
    assert other.returncode == 1 and "excavator.fmu lacks" in other.stdout, other.stdout + other.stderr
    bad = _accept("--controller", str(DIST / "fsmc.fmu"), "--fmi", "3")
    assert bad.returncode == 2 and "needs --design" in bad.stderr and "Traceback" not in bad.stderr


def _variable(name: str, vr: int, dims: list, start: str | None = None, causality: str = "parameter"):
    return SimpleNamespace(name=name, valueReference=vr, type="Float64", causality=causality, start=start,
                           dimensions=[SimpleNamespace(start=d, valueReference=r) for d, r in dims])


def test_element_table_sizes_from_structural_parameters_and_refused_overlaps() -> None:
    """A <Dimension> may name a structural parameter for its size; an array whose elements at value reference +
    offset would meet another variable's value reference is refused with one InputError naming both."""
    n = _variable("n", 9, [], "2", "structuralParameter")
    matrix = _variable("M", 1, [("3", None), (None, 9)], " ".join(["0.5"] * 6))
    table = element_table(SimpleNamespace(fmiVersion="3.0", modelVariables=[n, matrix]), "fake.fmu")
    assert list(table) == ["n", "M[1,1]", "M[1,2]", "M[2,1]", "M[2,2]", "M[3,1]", "M[3,2]"]
    assert [e.key for e in table.values()] == [9, 1, 2, 3, 4, 5, 6]
    clash = _variable("y", 3, [])
    with pytest.raises(InputError) as caught:
        element_table(SimpleNamespace(fmiVersion="3.0", modelVariables=[matrix, clash, n]), "fake.fmu")
    assert "fake.fmu" in str(caught.value) and "y" in str(caught.value) and "M[" in str(caught.value)
    bad = _variable("Z", 20, [(None, 99)])
    with pytest.raises(InputError, match="Z has a <Dimension> without a usable size"):
        element_table(SimpleNamespace(fmiVersion="3.0", modelVariables=[bad]), "fake.fmu")
