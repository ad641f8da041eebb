"""Source FMU portability: each FMU of dist/ is unpacked, its binaries/ deleted, and rebuilt from its sources/
alone with fmpy's own build (fmpy.build.build_platform_binary: fmpy's generic CMakeLists.txt, the source files
named in modelDescription.xml, CMake Release flags instead of build_fmu.py's -O2). The rebuilt FMUs must give
the same results as the shipped ones.

Measured here (gcc 12, x86_64): bit for bit, for the plant open loop, the controller in all four fuzzy modes
and the closed loop through the SSP. One difference that is not in the numbers: fmpy's CMakeLists.txt does not
link libm, so the rebuilt .so has no NEEDED entry for libm.so.6 (build_fmu.py's has one); it loads in any host
that already has libm loaded, as CPython and libcosim do.
"""
from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.ssp.simulation import simulate_ssp
from fmpy.validation import validate_fmu
from fmu_helpers import load_packaging  # noqa: E402
from tools import require_tool

ROOT = Path(__file__).resolve().parents[1]
DIST = ROOT / "dist"
MODELS = {"fsmc": "fsmc.fmu", "hydraulic_axis": "hydraulic_axis.fmu"}
H = 1e-3




pk = load_packaging()


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with both FMUs rebuilt from their sources (and nothing else of the original binaries)."""
    require_tool("cmake", "fmpy.build.build_platform_binary runs it (apt-get install cmake; tests/c/install_tools.sh)")
    from fmpy.build import build_platform_binary

    work = tmp_path_factory.mktemp("source_rebuild")
    out = work / "fmus"
    out.mkdir()
    for identifier, fmu in MODELS.items():
        unzipdir = work / identifier
        with zipfile.ZipFile(DIST / fmu) as archive:
            archive.extractall(unzipdir)
        shutil.rmtree(unzipdir / "binaries")
        build_dir = work / f"build_{identifier}"
        build_dir.mkdir()
        build_platform_binary(unzipdir, build_dir=build_dir)
        assert (unzipdir / "binaries" / "linux64" / f"{identifier}.so").is_file()
        with zipfile.ZipFile(out / fmu, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(unzipdir.rglob("*")):
                if path.is_file():
                    archive.write(path, path.relative_to(unzipdir).as_posix())
    return out


def needed_libraries(fmu: Path, identifier: str, tmp: Path) -> set[str]:
    """The NEEDED entries of the FMU's linux64 library (readelf)."""
    with zipfile.ZipFile(fmu) as archive:
        library = Path(archive.extract(f"binaries/linux64/{identifier}.so", tmp / fmu.stem))
    readelf = require_tool("readelf", "it reads the rebuilt library's NEEDED entries (binutils)")
    dynamic = subprocess.run([readelf, "-d", str(library)], capture_output=True, text=True, check=True).stdout
    return {line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line}


def test_rebuilt_fmus_are_valid_and_really_rebuilt(rebuilt: Path, tmp_path: Path) -> None:
    for identifier, fmu in MODELS.items():
        assert validate_fmu(str(rebuilt / fmu)) == []
        assert read_model_description(str(rebuilt / fmu)).guid == read_model_description(str(DIST / fmu)).guid
        with zipfile.ZipFile(rebuilt / fmu) as new, zipfile.ZipFile(DIST / fmu) as old:
            binary = f"binaries/linux64/{identifier}.so"
            assert new.read(binary) != old.read(binary)  # another compiler invocation, not a copy
            assert sorted(n for n in new.namelist() if not n.startswith("binaries/")) == \
                sorted(n for n in old.namelist() if not n.startswith("binaries/"))
        needed_new = needed_libraries(rebuilt / fmu, identifier, tmp_path / "new")
        needed_old = needed_libraries(DIST / fmu, identifier, tmp_path / "old")
        if needed_old:
            assert "libm.so.6" in needed_old and "libm.so.6" not in needed_new  # the documented difference


def test_plant_rebuilt_gives_bit_identical_results(rebuilt: Path) -> None:
    """Valve voltage steps of both signs and a load step, 1 s at 1 ms: x, v, a, p_L identical."""
    table = np.array([(0.0, -0.3, 0.0), (0.2, -0.3, 0.0), (0.2, 0.5, 0.0), (0.5, 0.5, 0.0), (0.5, 0.5, 2000.0),
                      (0.7, 0.5, 2000.0), (0.7, -1.0, 2000.0), (1.0, -1.0, 2000.0)],
                     dtype=[("time", "f8"), ("u", "f8"), ("F_ext", "f8")])
    results = [simulate_fmu(str(d / MODELS["hydraulic_axis"]), stop_time=1.0, step_size=H, output_interval=H,
                            input=table, output=["x", "v", "a", "p_L"]) for d in (DIST, rebuilt)]
    for name in ("x", "v", "a", "p_L"):
        assert np.array_equal(results[0][name], results[1][name]), name
    assert np.ptp(results[0]["x"]) > 0.01


@pytest.mark.parametrize("fuzzy_mode", [0, 1, 2, 3])
def test_controller_rebuilt_gives_bit_identical_results(rebuilt: Path, fuzzy_mode: int) -> None:
    """A measured sine-swept x, v, a around x_ref: every output identical in each fuzzy mode."""
    t = np.arange(1001) * H
    x = 0.07 + 0.02 * np.sin(2 * np.pi * 3 * t)
    v = 0.02 * 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t)
    a = -0.02 * (2 * np.pi * 3) ** 2 * np.sin(2 * np.pi * 3 * t)
    table = np.array(list(zip(t, x, v, a)), dtype=[("time", "f8"), ("x", "f8"), ("v", "f8"), ("a", "f8")])
    outputs = ["u", "u_eq", "u_sw", "u_fuzzy", "s"]
    results = [simulate_fmu(str(d / MODELS["fsmc"]), stop_time=1.0, step_size=H, output_interval=H, input=table,
                            start_values={"fuzzy_mode": fuzzy_mode}, output=outputs) for d in (DIST, rebuilt)]
    for name in outputs:
        assert np.array_equal(results[0][name], results[1][name]), name
    assert np.ptp(results[0]["u"]) > 0.1


def test_closed_loop_of_rebuilt_fmus_is_bit_identical(rebuilt: Path, tmp_path: Path) -> None:
    """The SSP packaged from the rebuilt FMUs, FSMC free-motion step 2 s at 1 ms: every connector identical."""
    original = tmp_path / "original"
    original.mkdir()
    for fmu in MODELS.values():
        shutil.copyfile(DIST / fmu, original / fmu)
    runs = []
    for folder in (original, rebuilt):
        ssp = pk.build_ssp(folder)
        runs.append(simulate_ssp(str(ssp), stop_time=2.0, step_size=H, parameter_set=pk.fmpy_parameter_set(ssp),
                                 input={"x_ref": lambda t: 0.070, "v_ref": lambda t: 0.0, "a_ref": lambda t: 0.0,
                                        "F_ext": lambda t: 0.0}))
    assert runs[0].dtype == runs[1].dtype
    for name in runs[0].dtype.names:
        assert np.array_equal(runs[0][name], runs[1][name]), name
    assert np.ptp(runs[0]["plant.x"]) > 0.05
