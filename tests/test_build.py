"""Build products: the FMUs validate, simulate standalone, are self-contained (sources/ and a binary that needs only
libc/libm), carry a GUID that tracks the model description, and build_fmu.py fails cleanly without a compiler."""
from __future__ import annotations

import copy
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from fmu_helpers import FMU_NAMES, ROOT, SRC, fmu_path, model_description, unzip_dir
from tools import require_tool

import build_fmu  # noqa: E402  (loads fmu_src/codegen.py by path; fmu_src/ is never put on sys.path)

Model, load_model = build_fmu._codegen.Model, build_fmu._codegen.load_model
model_guid, render_model_description = build_fmu._codegen.model_guid, build_fmu._codegen.render_model_description

ALLOWED_NEEDED = {"libc.so.6", "libm.so.6"}
ALLOWED_LDD = ALLOWED_NEEDED | {"linux-vdso.so.1", "ld-linux-x86-64.so.2"}
GUID_RE = re.compile(r"^\{[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\}$")


@pytest.fixture(params=FMU_NAMES)
def name(request: pytest.FixtureRequest) -> str:
    """Each FMU."""
    return request.param


def library(name: str) -> Path:
    """The extracted binaries/linux64/<id>.so of dist/<name>.fmu."""
    return Path(unzip_dir(name)) / "binaries" / "linux64" / f"{model_description(name).coSimulation.modelIdentifier}.so"


def source_files(name: str) -> list[str]:
    """The <SourceFiles> of the CoSimulation element, as fmpy reads them (into a build configuration)."""
    configs = model_description(name).buildConfigurations
    return [f for config in configs for file_set in config.sourceFileSets for f in file_set.sourceFiles]


def test_fmpy_validation_finds_no_problems(name: str) -> None:
    """fmpy's validate_fmu (schema, variable names, ModelStructure, start values, units) reports nothing."""
    problems = validate_fmu(str(fmu_path(name)))
    assert problems == [], problems


def test_simulates_standalone_with_default_experiment(name: str) -> None:
    """fmpy.simulate_fmu runs each FMU alone from its DefaultExperiment; outputs stay finite and physical."""
    md = model_description(name)
    de = md.defaultExperiment
    result = simulate_fmu(str(fmu_path(name)), validate=True)
    start, stop, step = float(de.startTime), float(de.stopTime), float(de.stepSize)
    assert result["time"][0] == pytest.approx(start) and result["time"][-1] == pytest.approx(stop)
    assert len(result) == round((stop - start) / step) + 1
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    for out in outputs:
        assert np.isfinite(result[out]).all(), out
    if name == "fsmc":  # constant default inputs, memoryless law: a constant voltage within the saturation
        assert np.ptp(result["u"]) == 0.0 and abs(result["u"][0]) <= 10.0 and result["u"][0] != 0.0
    elif name == "axis_sensors":  # the ideal sensor at its defaults: the constant default inputs, exactly
        for out, inp in (("x_meas", "x"), ("v_est", "v"), ("a_est", "a"), ("p_L_meas", "p_L")):
            start = next(v.start for v in md.modelVariables if v.name == inp)
            assert (result[out] == float(start)).all(), out
    elif name == "load_frequency_area":  # no load change, no setting change: every deviation stays exactly zero
        for out in outputs:
            assert (result[out] == 0.0).all(), out
    else:  # no valve input: the piston stays (nearly) where it started, within the stroke
        assert result["x"].min() >= 0.0 and result["x"].max() <= 0.442
        assert np.abs(result["x"] - 0.144).max() < 1e-3


def test_archive_contains_sources_and_linux64_binary(name: str) -> None:
    """modelDescription.xml, binaries/linux64/<id>.so and sources/ with every listed source file and header."""
    md = model_description(name)
    identifier = md.coSimulation.modelIdentifier
    with zipfile.ZipFile(fmu_path(name)) as fmu:
        names = set(fmu.namelist())
    assert "modelDescription.xml" in names
    assert f"binaries/linux64/{identifier}.so" in names
    listed = source_files(name)
    assert listed, "the modelDescription must list its SourceFiles"
    for required in [*listed, "fmu_glue.h", "model_vars.h", "fmi2Functions.h", "fmi2FunctionTypes.h",
                     "fmi2TypesPlatform.h"]:
        assert f"sources/{required}" in names, required


def test_sources_compile_standalone(name: str, tmp_path: Path) -> None:
    """sources/ alone rebuilds a working library: same GUID, every FMI 2.0 Co-Simulation entry point."""
    compiler = shutil.which(os.environ.get("CC", "cc")) or require_tool("gcc", "sources/ are compiled to check them")
    md = model_description(name)
    src = Path(unzip_dir(name)) / "sources"
    output = tmp_path / "rebuilt.so"
    c_files = [str(src / f) for f in source_files(name)]
    assert c_files
    result = subprocess.run([compiler, "-std=c99", "-O2", "-fPIC", "-shared", f"-I{src}", *c_files, "-o",
                             str(output), "-lm"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert md.guid.encode() in output.read_bytes()
    nm = require_tool("nm", "it lists the rebuilt library's exported FMI functions (binutils)")
    symbols = subprocess.run([nm, "-D", "--defined-only", str(output)], capture_output=True, text=True).stdout
    for fn in ("fmi2Instantiate", "fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2GetFMUstate",
               "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate", "fmi2FreeInstance"):
        assert re.search(rf"\bT {fn}\b", symbols), fn


def test_binary_needs_only_libc_and_libm(name: str) -> None:
    """readelf NEEDED entries are only libc/libm; ldd resolves nothing beyond those, the loader and the vDSO."""
    so = library(name)
    readelf = require_tool("readelf", "it reads the library's NEEDED entries (binutils)")
    dynamic = subprocess.run([readelf, "-d", str(so)], capture_output=True, text=True, check=True).stdout
    needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", dynamic))
    assert needed and needed <= ALLOWED_NEEDED, needed
    ldd = require_tool("ldd", "it resolves the library's dependencies (libc-bin)")
    lines = subprocess.run([ldd, str(so)], capture_output=True, text=True, check=True).stdout.splitlines()
    resolved = {Path(line.split()[0]).name for line in lines if line.strip()}
    assert resolved <= ALLOWED_LDD, resolved
    assert model_description(name).guid.encode() in so.read_bytes(), "the binary must embed its GUID"


def test_guid_is_stable_and_matches_the_build(name: str) -> None:
    """model_guid is deterministic, well-formed, and equals the GUID in the built FMU."""
    path = SRC / name / "model.toml"
    guid = model_guid(load_model(path))
    assert guid == model_guid(load_model(path))
    assert GUID_RE.match(guid), guid
    assert guid == model_description(name).guid
    assert f'guid="{guid}"' in render_model_description(load_model(path), guid)


def _modifications() -> dict[str, Callable[[Model], None]]:
    """Ways of changing a Model that change its modelDescription.xml."""
    def description(m: Model) -> None:
        m.description += " (changed)"

    def start_value(m: Model) -> None:
        var = next(v for v in m.variables if v.start is not None and v.type == "Real")
        var.start = float(var.start) * 1.000001 + 1e-9

    def variable_description(m: Model) -> None:
        m.variables[-1].description += "."

    def default_experiment(m: Model) -> None:
        m.default_experiment["stop"] = float(m.default_experiment["stop"]) + 1.0

    def value_reference(m: Model) -> None:
        m.variables[0].vr = max(v.vr for v in m.variables) + 1

    def drop_dependency(m: Model) -> None:
        var = next((v for v in m.variables if v.depends_on), None)
        if var is None:  # a model without direct feedthrough (load_frequency_area): give an output one instead
            var = next(v for v in m.variables if v.causality == "output")
            var.depends_on = [next(v.name for v in m.variables if v.causality == "input")]
            return
        var.depends_on = var.depends_on[1:]

    def add_variable(m: Model) -> None:
        extra = copy.deepcopy(next(v for v in m.variables if v.causality == "parameter"))
        extra.name, extra.vr = extra.name + "_extra", max(v.vr for v in m.variables) + 1
        m.variables.append(extra)

    def version(m: Model) -> None:
        m.version += ".1"

    return {f.__name__: f for f in (description, start_value, variable_description, default_experiment,
                                    value_reference, drop_dependency, add_variable, version)}


@pytest.mark.parametrize("change", list(_modifications()))
def test_guid_changes_with_the_model_description(name: str, change: str) -> None:
    """Any change to the model description, made on a copy of the Model, gives a different GUID; the original
    is untouched and keeps its GUID."""
    model = load_model(SRC / name / "model.toml")
    guid = model_guid(model)
    modified = copy.deepcopy(model)
    _modifications()[change](modified)
    assert render_model_description(modified, "{x}") != render_model_description(model, "{x}")
    new_guid = model_guid(modified)
    assert GUID_RE.match(new_guid)
    assert new_guid != guid
    assert model_guid(model) == guid
    assert model_guid(copy.deepcopy(modified)) == new_guid


def _run_build_without_compiler(tmp_path: Path, env_cc: str | None) -> subprocess.CompletedProcess[str]:
    env = {"PATH": ""}
    if env_cc is not None:
        env["CC"] = env_cc
    return subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--dist", str(tmp_path / "dist"),
                           "--build-dir", str(tmp_path / "build")], env=env, capture_output=True, text=True,
                          cwd=tmp_path, timeout=60)


@pytest.mark.parametrize("env_cc", ["/nonexistent/bin/cc", None], ids=["CC_missing", "no_CC_empty_PATH"])
def test_build_without_compiler_exits_2_with_clear_message(tmp_path: Path, env_cc: str | None) -> None:
    """build_fmu.py with CC naming a nonexistent compiler (or no CC) and an empty PATH exits 2, says which
    compiler is missing, and writes no FMU (dist/ of the repository is not touched)."""
    before = {p: p.stat().st_mtime_ns for p in (fmu_path(n) for n in FMU_NAMES)}
    result = _run_build_without_compiler(tmp_path, env_cc)
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    message = result.stderr.strip()
    assert message.startswith("build_fmu.py: error:"), message
    assert "Traceback" not in result.stderr
    if env_cc is not None:
        assert env_cc in message and "not found" in message, message
    else:
        assert "no C compiler found" in message, message
    assert not list(tmp_path.rglob("*.fmu"))
    assert {p: p.stat().st_mtime_ns for p in before} == before
