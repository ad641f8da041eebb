"""The win64 binaries of the FMUs (issue: drop-in on Windows), tested on Linux with MinGW-w64 and Wine.

* Import and export tables (objdump -p) of every binaries/win64/<id>.dll (FMI 2.0) and
  binaries/x86_64-windows/<id>.dll (FMI 3.0): imports only from Windows system DLLs and the C runtime (KERNEL32,
  msvcrt or the UCRT's api-ms-win-crt-*), no MinGW runtime DLL (libgcc_s, libwinpthread, ...); exports exactly the
  functions the FMI version's header declares.
* One modelDescription.xml and GUID for both platforms, embedded in both binaries.
* tests/c/fmi_robustness.c, cross-compiled, against the DLLs under Wine: the same checks as on Linux.
* tests/c/closed_loop.c natively against the .so and under Wine against the .dll: the free-motion step
  (0.144 -> 0.070 m, FSMC, boundary layer phi_bl = 50, 1 ms, 2 s) agrees to 1e-9 m; a state serialized on Linux
  at t = 1 s is restored under Wine and continues as on Linux.

Wine runs in its own prefix build/wine (nothing under $HOME); one wineserver is kept for the module. A missing
cross compiler, objdump or Wine fails the tests under CI (CI=true) and skips them elsewhere (tests/tools.py;
tests/c/install_tools.sh installs them).
"""
from __future__ import annotations

import os
import re
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmu_helpers import ALL_FMU_NAMES
from tools import require_tool

from test_c_robustness import (BUILD, C_DIR, DIST, MODELS, OTHER, OUT, SRC, STRICT_C, assert_all_checks_passed,
                               compiled, missing_tool, run, tail)

MINGW = os.environ.get("MINGW_CC", "x86_64-w64-mingw32-gcc")
OBJDUMP = "x86_64-w64-mingw32-objdump"
WINE_PREFIX = BUILD / "wine"
SYSTEM_DLLS = {"kernel32.dll", "msvcrt.dll"}
UCRT = re.compile(r"^(api-ms-win-crt-[a-z0-9-]+|ucrtbase)\.dll$")
#: Windows system DLLs the container runtime (fmpy's container_fmu.dll, not built here) may import besides those.
WINDOWS_SYSTEM = re.compile(r"^(ntdll|bcryptprimitives|api-ms-win-core-[a-z0-9-]+)\.dll$")
TOLERANCE_M = 1e-9
STEP, STEPS, SAVE_AT = 1e-3, 2000, 1000
FMI_DIRS = {2: "win64", 3: "x86_64-windows"}
HEADERS = {2: "fmi2Functions.h", 3: "fmi3Functions.h"}


def fmu_file(model: str, fmi: int) -> Path:
    return DIST / f"{model}.fmu" if fmi == 2 else DIST / "fmi3" / f"{model}.fmu"


@pytest.fixture(scope="module")
def unpacked(tmp_path_factory) -> dict[tuple[str, int], Path]:
    """Every FMU of both FMI versions unzipped: {(model, fmi): folder}."""
    root = tmp_path_factory.mktemp("win64_fmus")
    folders = {}
    for model in ALL_FMU_NAMES:
        for fmi in (2, 3):
            path = fmu_file(model, fmi)
            assert path.is_file(), f"{path} is missing: run `make build`"
            with zipfile.ZipFile(path) as archive:
                if not any(n.startswith(f"binaries/{FMI_DIRS[fmi]}/") for n in archive.namelist()):
                    missing_tool(f"{path} has no binaries/{FMI_DIRS[fmi]}: build_fmu.py found no {MINGW}")
                archive.extractall(root / f"{model}_fmi{fmi}")
            folders[model, fmi] = root / f"{model}_fmi{fmi}"
    return folders


def dll(unpacked: dict, model: str, fmi: int) -> Path:
    return unpacked[model, fmi] / "binaries" / FMI_DIRS[fmi] / f"{model}.dll"


def so(unpacked: dict, model: str) -> Path:
    return unpacked[model, 2] / "binaries" / "linux64" / f"{model}.so"


def guid(model: str) -> str:
    return read_model_description(str(fmu_file(model, 2))).guid


@pytest.fixture(scope="module")
def mingw() -> list[str]:
    return [require_tool(MINGW, "the MinGW-w64 cross compiler (Debian: gcc-mingw-w64-x86-64; tests/c/install_tools.sh)")]


@pytest.fixture(scope="module")
def wine():
    """A function that runs a Windows program under Wine in build/wine; one persistent wineserver for the module."""
    for program in ("wine", "wineserver"):
        require_tool(program, "Wine runs the DLLs (Debian: wine64; tests/c/install_tools.sh)")
    WINE_PREFIX.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, WINEPREFIX=str(WINE_PREFIX), WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=",
               WINEARCH="win64")
    env.pop("DISPLAY", None)

    def run_wine(args: list[str], log_name: str, timeout: float = 120) -> subprocess.CompletedProcess:
        """Wine's helper processes (services.exe, winedevice.exe, ...) outlive the program and would hold a pipe
        open: the output goes to files, not pipes, and is read back when the program itself has exited."""
        command = ["wine", *map(str, args)]
        OUT.mkdir(parents=True, exist_ok=True)
        out_path, err_path = OUT / f"{log_name}.stdout", OUT / f"{log_name}.stderr"
        with out_path.open("wb") as out, err_path.open("wb") as err:
            try:
                code = subprocess.run(command, stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env,
                                      timeout=timeout).returncode
            except subprocess.TimeoutExpired:
                pytest.fail(f"timed out after {timeout} s: {' '.join(command)}")
        stdout, stderr = (p.read_text(errors="replace") for p in (out_path, err_path))
        (OUT / f"{log_name}.log").write_text(f"$ {' '.join(command)}\n{stdout}{stderr}")
        return subprocess.CompletedProcess(command, code, stdout, stderr)

    # a persistent wineserver for this prefix (it detaches itself), then a first start that creates or updates the
    # prefix (about 15 s the first time, well under a second afterwards)
    subprocess.run(["wineserver", "-p"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=30)
    try:
        warm_up = run_wine(["cmd.exe", "/c", "exit 0"], "wine_start", timeout=180)
        assert warm_up.returncode == 0, f"Wine does not start in {WINE_PREFIX}:\n{tail(warm_up.stderr)}"
        yield run_wine
    finally:
        subprocess.run(["wineserver", "-k"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=30)


def objdump(path: Path) -> str:
    tool = require_tool(OBJDUMP, "it reads the DLLs' import and export tables (Debian: binutils-mingw-w64-x86-64)")
    return subprocess.run([tool, "-p", str(path)], capture_output=True, text=True, check=True).stdout


def imported_dlls(dump: str) -> set[str]:
    return {name.lower() for name in re.findall(r"^\s*DLL Name: (\S+)", dump, re.M)}


def exported_names(dump: str) -> set[str]:
    table = dump.split("[Ordinal/Name Pointer] Table", 1)
    return set(re.findall(r"^\s*\[\s*\d+\] (\w+)$", table[1], re.M)) if len(table) == 2 else set()


def declared_functions(fmi: int, model_exchange: bool = False) -> set[str]:
    """The functions an FMU exports: every function the FMI header declares for export (FMI2_Export /
    FMI3_Export lines), except, in FMI 2.0, the Model Exchange ones unless the FMU provides Model Exchange (FMI 3.0
    asks for every function)."""
    text = (SRC / "include" / HEADERS[fmi]).read_text()
    if fmi == 2 and not model_exchange:  # the declarations of the ME-only functions stand between these two section comments
        me = text.rindex("Functions for FMI2 for Model Exchange")
        text = text[:me] + text[text.index("Functions for FMI2 for Co-Simulation", me):]
    return set(re.findall(rf"FMI{fmi}_Export\s+\w+TYPE\s+(fmi{fmi}\w+);", text))


# ------------------------------------------------------------------------------------------------ binaries


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("model", ALL_FMU_NAMES)
def test_dll_imports_only_system_dlls_and_exports_exactly_the_fmi_functions(unpacked, model, fmi):
    """No MinGW runtime DLL among the imports (static libgcc, no winpthread); exactly the header's functions
    exported -- no model hook, no core function."""
    dump = objdump(dll(unpacked, model, fmi))
    imports = imported_dlls(dump)
    assert imports, f"no import table found in {dll(unpacked, model, fmi)}"
    foreign = {name for name in imports if name not in SYSTEM_DLLS and not UCRT.match(name)}
    assert not foreign, f"{model} FMI {fmi}.0 DLL imports {sorted(foreign)}"
    declared = declared_functions(fmi, read_model_description(str(fmu_file(model, fmi))).modelExchange is not None)
    assert len(declared) > 20
    assert exported_names(dump) == declared
    print(f"{model} FMI {fmi}.0 win64: imports {sorted(imports)}, exports {len(declared)} fmi{fmi} functions")


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("model", ALL_FMU_NAMES)
def test_one_model_description_and_guid_for_both_platforms(unpacked, model, fmi):
    """An FMU has one modelDescription.xml; its GUID (FMI 3.0: instantiation token, the same GUID) is compiled
    into the Linux and the Windows binary alike."""
    token = guid(model)
    md = read_model_description(str(fmu_file(model, fmi)))
    assert md.guid == token
    linux = unpacked[model, fmi] / "binaries" / ("linux64" if fmi == 2 else "x86_64-linux") / f"{model}.so"
    for binary in (linux, dll(unpacked, model, fmi)):
        assert token.encode() in binary.read_bytes(), binary


def test_container_fmu_carries_win64(unpacked, tmp_path):
    """The closed-loop container FMU keeps its win64 runtime once both nested FMUs have win64 binaries; the
    runtime (fmpy's container_fmu.dll) imports only Windows system DLLs and the UCRT."""
    with zipfile.ZipFile(DIST / "fsmc_axis_loop.fmu") as archive:
        names = set(archive.namelist())
        runtime = Path(archive.extract("binaries/win64/container_fmu.dll", tmp_path))
    for model in ("fsmc", "hydraulic_axis"):  # the loop's two FMUs; the sensor block is not in this container
        assert f"resources/{model}/binaries/win64/{model}.dll" in names
    imports = imported_dlls(objdump(runtime))
    foreign = {n for n in imports if n not in SYSTEM_DLLS and not UCRT.match(n) and not WINDOWS_SYSTEM.match(n)}
    assert imports and not foreign, sorted(foreign)


# ------------------------------------------------------------------------------------------------ under Wine


@pytest.fixture(scope="module")
def windows_programs(mingw) -> dict[str, Path]:
    """fmi_robustness.exe and closed_loop.exe, cross-compiled with the project's strict flags, C runtime static
    (once per sources and compiler: the test build cache)."""
    return {name: compiled(f"{name}_win64", [*mingw, *STRICT_C, "-O2", f"-I{SRC / 'include'}", str(C_DIR / f"{name}.c"),
                                             "-static", *libs], f"{name}.exe")
            for name, libs in (("fmi_robustness", ["-lpthread", "-lm"]), ("closed_loop", ["-lm"]))}


@pytest.fixture(scope="module")
def closed_loop_linux() -> Path:
    return compiled("closed_loop_linux", ["gcc", *STRICT_C, "-O2", f"-I{SRC / 'include'}", str(C_DIR / "closed_loop.c"),
                                          "-ldl", "-lm"], "closed_loop")


@pytest.mark.parametrize("model", MODELS)
def test_robustness_program_under_wine(unpacked, windows_programs, wine, model):
    """Every check of fmi_robustness.c (the full run, as on Linux) against the win64 DLLs."""
    other = OTHER[model]
    args = [windows_programs["fmi_robustness"], model, dll(unpacked, model, 2), guid(model), other,
            dll(unpacked, other, 2), guid(other)]
    result = wine(args, f"robustness_wine_{model}", timeout=300)
    assert_all_checks_passed(result, model)


def loop_arguments() -> list[str]:
    """The free-motion step: wiring, reference and start values by value reference, from the model descriptions."""
    c = {v.name: v.valueReference for v in read_model_description(str(fmu_file("fsmc", 2))).modelVariables}
    p = {v.name: v.valueReference for v in read_model_description(str(fmu_file("hydraulic_axis", 2))).modelVariables}
    wire = [p["x"], p["v"], p["a"], c["x_ref"], c["v_ref"], c["a_ref"], c["x"], c["v"], c["a"], c["u"], p["u"]]
    return ["--wire", ",".join(map(str, wire)), "--ref", "0.070,0,0", "--steps", str(STEPS), "--h", repr(STEP),
            "--ci", f"{c['fuzzy_mode']}=1", "--c", f"{c['phi_bl']}=50", "--p", f"{p['x0']}=0.144"]


def trajectory(result: subprocess.CompletedProcess) -> np.ndarray:
    """The 'k x v a u' lines of closed_loop as an array (one row per communication point)."""
    assert result.returncode == 0, tail(result.stdout + result.stderr)
    return np.array([[float(f) for f in line.split()] for line in result.stdout.splitlines()])


def libs(unpacked: dict, windows: bool) -> list[str]:
    pick = (lambda m: dll(unpacked, m, 2)) if windows else (lambda m: so(unpacked, m))
    return [str(pick("fsmc")), guid("fsmc"), str(pick("hydraulic_axis")), guid("hydraulic_axis")]


def test_closed_loop_under_wine_agrees_with_linux(unpacked, windows_programs, closed_loop_linux, wine, tmp_path):
    """The same C master loop, Linux .so vs win64 .dll under Wine: max |x_wine - x_linux| <= 1e-9 m over 2 s; the
    state serialized on Linux at t = 1 s is accepted under Wine, restores x, v, a bit for bit and continues within
    the same tolerance."""
    state = tmp_path / "state_t1.bin"
    linux = trajectory(run([str(closed_loop_linux), *libs(unpacked, False), *loop_arguments(),
                            "--save", str(SAVE_AT), str(state)], "closed_loop_linux", 120))
    windows = trajectory(wine([windows_programs["closed_loop"], *libs(unpacked, True), *loop_arguments()],
                              "closed_loop_wine"))
    assert linux.shape == windows.shape == (STEPS + 1, 5)
    assert abs(linux[-1, 1] - 0.070) < 0.05 * (0.144 - 0.070), "the step did not settle: the test would prove nothing"
    dx = np.abs(windows[:, 1] - linux[:, 1])
    identical = int(np.sum(windows[:, 1:] == linux[:, 1:]))
    print(f"closed loop Wine vs Linux: max |dx| = {dx.max():.3g} m, max |du| = "
          f"{np.abs(windows[:, 4] - linux[:, 4]).max():.3g} V, {identical} of {linux[:, 1:].size} values identical")
    assert dx.max() <= TOLERANCE_M

    restored = trajectory(wine([windows_programs["closed_loop"], *libs(unpacked, True), *loop_arguments(),
                                "--restore", str(state)], "closed_loop_wine_restored"))
    assert restored.shape == (STEPS + 1 - SAVE_AT, 5) and restored[0, 0] == SAVE_AT
    assert np.array_equal(restored[0, 1:4], linux[SAVE_AT, 1:4]), "x, v, a after the restore differ from Linux"
    after = np.abs(restored[:, 1] - linux[SAVE_AT:, 1])
    same = bool(np.array_equal(restored[:, 1:], linux[SAVE_AT:, 1:]))
    print(f"Linux state at t = {SAVE_AT * STEP:g} s restored under Wine: continuation "
          f"{'bit-identical to Linux' if same else f'max |dx| = {after.max():.3g} m from Linux'}")
    assert after.max() <= TOLERANCE_M


def test_build_without_cross_compiler_skips_win64_and_says_so(tmp_path):
    """With no MinGW-w64 (MINGW_CC names a missing program) build_fmu.py still builds, linux64 only, and says on
    stderr that win64 was skipped."""
    import sys

    env = dict(os.environ, MINGW_CC="/nonexistent/x86_64-w64-mingw32-gcc")
    result = subprocess.run([sys.executable, str(SRC.parent / "build_fmu.py"), "--design",
                             str(SRC.parent / "designs" / "excavator.toml"), "--dist", str(tmp_path / "dist"),
                             "--build-dir", str(tmp_path / "build")], env=env, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    assert "win64 skipped" in result.stderr and "gcc-mingw-w64-x86-64" in result.stderr, result.stderr
    for fmu in [*(tmp_path / "dist").glob("*.fmu"), *(tmp_path / "dist" / "fmi3").glob("*.fmu")]:
        with zipfile.ZipFile(fmu) as archive:
            platforms = {n.split("/")[1] for n in archive.namelist() if n.startswith("binaries/")}
        assert platforms in ({"linux64"}, {"x86_64-linux"}), (fmu, platforms)
