"""FMI 3.0 Co-Simulation versions of the FMUs (dist/fmi3/<id>.fmu), built from the same model.toml as the FMI 2.0
ones: fmpy validates and simulates them, their model description is the FMI 2.0 one in FMI 3.0 form, the harness
gets bit-identical results with --fmi 3, a state serialized by the FMI 2.0 FMU restores in the FMI 3.0 FMU, and
sources/buildDescription.xml (both versions) is valid and rebuilds the FMU from its sources alone.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from lxml import etree

from fmu_helpers import ALL_FMU_NAMES, DESIGN_FMU_NAMES, DIST, FMU_NAMES, ROOT, shortened
from tools import require_tool

from harness.simulation.fmu import FMI_VERSION_ENV, use_fmi_version
from harness.simulation.excavator import run_scenario
from harness.inputs.scenarios import available, load_scenario

H = 1e-3
TYPES = {"Real": "Float64", "Integer": "Int32"}
SCHEMA = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3BuildDescription.xsd"


def fmi3(name: str) -> Path:
    return DIST / "fmi3" / f"{name}.fmu"


def fmi2(name: str) -> Path:
    return DIST / f"{name}.fmu"


@pytest.fixture(params=FMU_NAMES)
def name(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def fmi_env(monkeypatch: pytest.MonkeyPatch):
    """Leaves the harness's FMI version choice as it was after the test."""
    monkeypatch.delenv(FMI_VERSION_ENV, raising=False)
    yield
    os.environ.pop(FMI_VERSION_ENV, None)


@pytest.mark.parametrize("any_name", ALL_FMU_NAMES)
def test_fmpy_validate_finds_no_problems(any_name: str) -> None:
    """Every FMI 3.0 FMU, the design FMUs with their arrays included."""
    assert validate_fmu(str(fmi3(any_name))) == []


def _scalars(md2) -> dict[str, list]:
    """FMI 2.0 variables grouped by array: {base name: [scalar variables in row-major order]}."""
    groups: dict[str, list] = {}
    for v in md2.modelVariables:
        groups.setdefault(v.name.split("[", 1)[0], []).append(v)
    return groups


@pytest.mark.parametrize("design", DESIGN_FMU_NAMES)
def test_design_arrays_are_fmi3_arrays(design: str) -> None:
    """Each array of a design FMU is one FMI 3.0 variable: the value reference of its first FMI 2.0 element,
    <Dimension> sizes whose product is the element count, and the FMI 2.0 elements' start values row-major."""
    md2, md3 = read_model_description(str(fmi2(design))), read_model_description(str(fmi3(design)))
    groups = _scalars(md2)
    arrays = [v for v in md3.modelVariables if v.dimensions]
    assert arrays, f"{design} has no FMI 3.0 array"
    for var in md3.modelVariables:
        if var.name == "time":
            continue
        elements = groups[var.name]
        assert var.valueReference == elements[0].valueReference
        assert [e.valueReference for e in elements] == list(range(var.valueReference,
                                                                   var.valueReference + len(elements)))
        size = int(np.prod([int(d.start) for d in var.dimensions])) if var.dimensions else 1
        assert size == len(elements), var.name
        if var.start is not None:
            starts = [float(x) for x in str(var.start).split()]
            assert starts == [float(e.start) for e in elements], var.name


@pytest.mark.parametrize("design", DESIGN_FMU_NAMES)
def test_design_fmu_arrays_through_nvalues(design: str) -> None:
    """The FMI 3.0 glue with arrays: every input array set with one value reference and nValues = its size, every
    output array read the same way, 200 steps: the same numbers as the FMI 2.0 FMU element by element; a wrong
    nValues is an error."""
    md2, md3 = read_model_description(str(fmi2(design))), read_model_description(str(fmi3(design)))
    groups = _scalars(md2)
    inputs = [v for v in md3.modelVariables if v.causality == "input"]
    outputs = [v for v in md3.modelVariables if v.causality == "output"]
    rng = np.random.default_rng(7)
    slaves = []
    for path, md, cls in ((fmi2(design), md2, FMU2Slave), (fmi3(design), md3, FMU3Slave)):
        unzip = fmpy.extract(str(path))
        slave = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=path.stem)
        slave.instantiate()
        slaves.append((slave, unzip))
    (s2, _), (s3, _) = slaves
    try:
        s2.setupExperiment(startTime=0.0)
        for slave in (s2,):
            slave.enterInitializationMode()
            slave.exitInitializationMode()
        s3.enterInitializationMode(startTime=0.0)
        s3.exitInitializationMode()
        for k in range(200):
            for var in inputs:
                values = list(0.01 * rng.standard_normal(len(groups[var.name])))
                s2.setReal([e.valueReference for e in groups[var.name]], values)
                s3.setFloat64([var.valueReference], values)
            for var in outputs:
                expected = s2.getReal([e.valueReference for e in groups[var.name]])
                assert s3.getFloat64([var.valueReference], nValues=len(expected)) == expected, (k, var.name)
            s2.doStep(k * H, H)
            s3.doStep(k * H, H)
        wide = next(v for v in inputs if len(groups[v.name]) > 1)
        with pytest.raises(Exception):
            s3.setFloat64([wide.valueReference], [0.0])  # nValues = 1 for an array of more elements
    finally:
        for slave, unzip in slaves:
            slave.freeInstance()
            shutil.rmtree(unzip, ignore_errors=True)


def test_model_description_is_the_fmi2_one_in_fmi3_form(name: str) -> None:
    """Same names, value references, causality, variability, units, start values and bounds; Float64/Int32; the
    instantiation token is the FMI 2.0 GUID; plus the independent variable time; the co-simulation capabilities
    the issue asks for are stated."""
    md2, md3 = read_model_description(str(fmi2(name))), read_model_description(str(fmi3(name)))
    assert md3.fmiVersion == "3.0" and md3.guid == md2.guid
    v3 = {v.name: v for v in md3.modelVariables}
    assert v3.pop("time").causality == "independent"
    assert list(v3) == [v.name for v in md2.modelVariables]
    for var in md2.modelVariables:
        other = v3[var.name]
        assert other.type == TYPES[var.type]
        for attribute in ("valueReference", "causality", "variability", "unit", "start", "min", "max"):
            assert getattr(other, attribute) == getattr(var, attribute), (var.name, attribute)
    with zipfile.ZipFile(fmi3(name)) as archive:
        cs = ET.fromstring(archive.read("modelDescription.xml")).find("CoSimulation")
    assert {k: cs.get(k) for k in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUState",
                                   "canSerializeFMUState", "maxOutputDerivativeOrder", "mightReturnEarlyFromDoStep",
                                   "providesIntermediateUpdate", "canReturnEarlyAfterIntermediateUpdate",
                                   "hasEventMode")} == {
        "canHandleVariableCommunicationStepSize": "true", "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true", "maxOutputDerivativeOrder": "0", "mightReturnEarlyFromDoStep": "false",
        "providesIntermediateUpdate": "false", "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false"}


def test_simulate_fmu_gives_the_fmi2_results(name: str) -> None:
    """fmpy.simulate_fmu on the default experiment: every output identical to the FMI 2.0 FMU's."""
    outputs = [v.name for v in read_model_description(str(fmi2(name))).modelVariables if v.causality == "output"]
    results = [simulate_fmu(str(path), output=outputs, validate=True) for path in (fmi2(name), fmi3(name))]
    assert len(results[0]) == len(results[1]) > 100
    for out in outputs:
        assert np.array_equal(results[0][out], results[1][out]), out
        assert np.isfinite(results[1][out]).all()


@pytest.mark.parametrize("scenario", available())
@pytest.mark.parametrize("controller", ["smc", "fsmc"])
def test_harness_paper_scenarios_bit_identical(fmi_env, scenario: str, controller: str) -> None:
    """Every paper scenario of the harness, both controllers, on dist/fmi3/ (the --fmi 3 path): every column of the
    recorded run equals the FMI 2.0 run bit for bit (free_motion_fine for 1 s, through its settling:
    fmu_helpers.shortened)."""
    frames = []
    for version in (2, 3):
        use_fmi_version(version)
        result = run_scenario(shortened(load_scenario(scenario)), controller)
        assert result.complete, result.error
        frames.append(result.frame)
    assert list(frames[0].columns) == list(frames[1].columns)
    for column in frames[0].columns:
        assert np.array_equal(frames[0][column].to_numpy(), frames[1][column].to_numpy()), column
    assert np.ptp(frames[0]["x"]) > 1e-3 and np.ptp(frames[0]["u"]) > 0.1  # a run that does something


def test_cli_run_with_fmi3_writes_the_same_csv(tmp_path: Path) -> None:
    """`python -m harness run free_motion --fmi 3` exits 0 and writes the CSVs of the --fmi 2 run, byte for byte."""
    csv = {}
    env = {k: v for k, v in os.environ.items() if k != FMI_VERSION_ENV}
    for version in (2, 3):
        out = tmp_path / f"fmi{version}"
        result = subprocess.run([sys.executable, "-m", "harness", "run", "free_motion", "--fmi", str(version),
                                 "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120, env=env)
        assert result.returncode == 0, result.stderr
        csv[version] = {p.name: p.read_bytes() for p in out.glob("*.csv")}
    assert csv[2] and csv[2] == csv[3]


def _run_fmi2(path: Path, steps: int, state_at: int) -> tuple[list[list[float]], bytes]:
    md = read_model_description(str(path))
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    inputs = {v.name: v.valueReference for v in md.modelVariables if v.causality == "input"}
    unzip = fmpy.extract(str(path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="fmi2")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    rows, state = [], b""
    for k in range(steps):
        slave.setReal([inputs[n] for n in sorted(inputs)], [0.01 * np.sin(0.01 * k * (i + 1))
                                                             for i, n in enumerate(sorted(inputs))])
        if k == state_at:
            state = bytes(slave.serializeFMUstate(slave.getFMUstate()))
        rows.append(slave.getReal(outs))
        slave.doStep(k * H, H)
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return rows, state


def test_state_serialized_by_fmi2_continues_in_fmi3(name: str) -> None:
    """One state format for both versions: a state serialized by the FMI 2.0 FMU after 300 steps deserializes in
    the FMI 3.0 FMU and the run continues with identical outputs; serialized again by FMI 3.0 it is the same
    bytes."""
    rows, state = _run_fmi2(fmi2(name), 600, 300)
    md = read_model_description(str(fmi3(name)))
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    inputs = {v.name: v.valueReference for v in md.modelVariables if v.causality == "input"}
    unzip = fmpy.extract(str(fmi3(name)))
    slave = FMU3Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="fmi3")
    try:
        slave.instantiate()
        slave.enterInitializationMode(startTime=0.0)
        slave.exitInitializationMode()
        slave.setFMUState(slave.deserializeFMUState(state))
        assert bytes(slave.serializeFMUState(slave.getFMUState())) == state
        time_vr = next(v.valueReference for v in md.modelVariables if v.name == "time")
        assert abs(slave.getFloat64([time_vr])[0] - 300 * H) < 1e-12  # the independent variable is the FMU time
        for k in range(300, 600):
            slave.setFloat64([inputs[n] for n in sorted(inputs)], [0.01 * np.sin(0.01 * k * (i + 1))
                                                                   for i, n in enumerate(sorted(inputs))])
            assert slave.getFloat64(outs) == rows[k], k
            slave.doStep(k * H, H)
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)


@pytest.mark.parametrize("version", [2, 3])
def test_build_description_is_valid(name: str, version: int) -> None:
    """sources/buildDescription.xml validates against the FMI 3.0 schema and names every C file of sources/."""
    path = fmi2(name) if version == 2 else fmi3(name)
    with zipfile.ZipFile(path) as archive:
        text = archive.read("sources/buildDescription.xml")
        c_files = {Path(n).name for n in archive.namelist() if n.startswith("sources/") and n.endswith(".c")}
    schema = etree.XMLSchema(etree.parse(str(SCHEMA)))
    document = etree.fromstring(text)
    assert schema.validate(document), schema.error_log
    listed = {f.get("name") for f in document.iter("SourceFile")}
    assert listed == c_files
    assert document.find("BuildConfiguration").get("modelIdentifier") == name


@pytest.fixture(scope="module")
def rebuilt_fmi3(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Both FMI 3.0 FMUs rebuilt with fmpy.build (CMake) from sources/ and buildDescription.xml alone."""
    require_tool("cmake", "fmpy.build.build_platform_binary runs it (tests/c/install_tools.sh)")
    from fmpy.build import build_platform_binary

    work = tmp_path_factory.mktemp("fmi3_rebuild")
    for identifier in FMU_NAMES:
        unzipdir = work / identifier
        with zipfile.ZipFile(fmi3(identifier)) as archive:
            archive.extractall(unzipdir)
        shutil.rmtree(unzipdir / "binaries")
        (work / f"build_{identifier}").mkdir()
        build_platform_binary(unzipdir, build_dir=work / f"build_{identifier}")
        assert (unzipdir / "binaries" / "x86_64-linux" / f"{identifier}.so").is_file()
        with zipfile.ZipFile(work / f"{identifier}.fmu", "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(unzipdir.rglob("*")):
                if path.is_file():
                    archive.write(path, path.relative_to(unzipdir).as_posix())
    return work


def test_fmi3_rebuilt_from_sources_gives_identical_results(rebuilt_fmi3: Path, name: str) -> None:
    """The rebuilt FMI 3.0 FMU validates, its binary is a new one, and simulate_fmu gives the shipped results."""
    rebuilt = rebuilt_fmi3 / f"{name}.fmu"
    assert validate_fmu(str(rebuilt)) == []
    binary = f"binaries/x86_64-linux/{name}.so"
    with zipfile.ZipFile(rebuilt) as new, zipfile.ZipFile(fmi3(name)) as old:
        assert new.read(binary) != old.read(binary)
    outputs = [v.name for v in read_model_description(str(fmi3(name))).modelVariables if v.causality == "output"]
    results = [simulate_fmu(str(path), output=outputs) for path in (fmi3(name), rebuilt)]
    for out in outputs:
        assert np.array_equal(results[0][out], results[1][out]), out
