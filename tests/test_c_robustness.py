"""Robustness of the three model FMUs (fsmc, hydraulic_axis, axis_sensors) through the raw FMI 2.0 C API (issue: bad calls, bad inputs and saved state never crash a
host, and every fault is reported); the load-frequency plant (load_frequency_area) is fuzzed only (FUZZ_ONLY).

Runs the C programs of tests/c/:
  * fmi_robustness.c, built with -std=c99 -Wall -Wextra -Wpedantic -Werror, three ways:
      - against the libraries inside dist/*.fmu (the full program),
      - with -fsanitize=address,undefined against the libraries of build_fmu.py --sanitize (same compiler),
      - under valgrind --error-exitcode=1 --leak-check=full against the normal build;
    the sanitizer and valgrind runs use --quick: every check, but the plant's input grid without the stiff
    combinations (long steps resting on an end stop with a large |u|, seconds of CPU each);
  * fuzz_fmi.c, a libFuzzer target per FMU (clang), first on tests/c/regressions/<model>/, then FUZZ_RUNS[<model>]
    inputs (about 10 s here) with a fixed -seed from the seed corpus tests/c/corpus/<model>/ and the grown corpus
    tests/c/corpus/grown/<model>.zip; a crashing input is printed in hex in the failure message.
    The grown corpus holds the inputs of a longer run (120 s; see tests/c/README.md) that together cover every
    edge it reached: libFuzzer first runs all of them, so the 10 s run starts at the coverage that the 60 s run
    from the five seeds ended at, or beyond (fsmc 720 edges at the start vs 718 at the end of the 60 s run,
    hydraulic_axis 790 vs 771), and then fuzzes from there; docs/testing.md has the numbers for every target.

The tools come from tests/c/install_tools.sh. A missing tool fails the test under CI (CI=true) and skips it
elsewhere. Logs go to .build/c_tests/. Every program, fuzz target and the sanitizer build is built once per sources
and options in the test build cache (tests/build_cache.py, .build/test_cache/), shared with the other C test files
and across pytest-xdist workers.
"""
from __future__ import annotations

import functools
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Sequence
from pathlib import Path

import pytest

from build_cache import build_inputs, c_test_sources, cached, key, tool_identity
from tools import missing, require_tool

ROOT = Path(__file__).resolve().parents[1]
C_DIR = ROOT / "tests" / "c"
SRC = ROOT / "fmu_src"
DIST = ROOT / "dist"
BUILD = ROOT / ".build"  # the project's build output (harness.paths.build_dir of a checkout)
OUT = BUILD / "c_tests"
GROWN = C_DIR / "corpus" / "grown"
MODELS = ("fsmc", "hydraulic_axis", "axis_sensors")
#: Model FMUs fuzzed (test_fuzz) that fmi_robustness.c has no variable table for; their seeds are fsmc's corpus
#: (fuzz_fmi.c's programs are generic: variable indices wrap around the model's own variables).
FUZZ_ONLY = ("load_frequency_area",)
# The second FMU of each run, for the cross-FMU checks (foreign instances, states and GUIDs).
OTHER = {"fsmc": "hydraulic_axis", "hydraulic_axis": "fsmc", "axis_sensors": "fsmc"}
#: libFuzzer's -seed for every fuzz run (FUZZ_SEED overrides it to explore further by hand).
FUZZ_SEED = int(os.environ.get("FUZZ_SEED", "2001"))
#: Inputs per fuzz run, per target: what about 10 s (the models) or 5 s (the design, sensor and FMI 3.0 targets)
#: executed on this project's 2-core machine (exec/s measured in 60 s or 30 s runs from the seeds, in
#: parentheses). Each run first replays its grown corpus (tests/c/corpus/grown/<name>.zip), which starts it at the
#: coverage the former 60 s / 30 s runs from the seeds ended at (docs/testing.md), then fuzzes on. A fixed count
#: and a fixed -seed, not a time: the same work on any machine, however fast, and a crash found in CI happens again
#: on the same command. FUZZ_RUNS_FACTOR (default 1) scales them all for a longer hunt by hand.
FUZZ_RUNS = {
    "fsmc": 150_000,                  # (15 299 /s)
    "hydraulic_axis": 50_000,         # (4 954 /s)
    "axis_sensors": 120_000,          # (12 342 /s)
    "load_frequency_area": 50_000,    # (10 714 /s, 30 s run from the fsmc seeds)
    "excavator": 75_000,              # (15 224 /s)
    "excavator_plant": 26_000,        # (5 302 /s)
    "fuzz_two_input": 75_000,         # (15 099 /s)
    "fuzz_two_input_plant": 17_000,   # (3 350 /s)
    "fuzz_laws": 75_000,              # (test_design_robustness.py: the reaching laws' controller)
    "linked_axis_sensors": 68_000,    # (13 587 /s; test_sensors_robustness.py, then replayed under valgrind)
    "fmi3_fsmc": 84_000,              # (16 766 /s)
    "fmi3_hydraulic_axis": 70_000,    # (14 118 /s)
    "fmi3_excavator": 88_000,         # (17 568 /s)
    "fmi3_two_input": 78_000,         # (15 577 /s)
}
FUZZ_RUNS_FACTOR = float(os.environ.get("FUZZ_RUNS_FACTOR", "1"))
#: A hang guard for one fuzz process, not a speed check: libFuzzer's own -timeout=20 catches a slow input.
FUZZ_WALL_SECONDS = 3600
#: At most this many bytes of a crashing input are printed in hex (libFuzzer's inputs here are a few KB).
HEX_DUMP_LIMIT = 16384
STRICT_C = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]
# The plant's work limit per communication step, lowered in the fuzz build so that every input runs in milliseconds.
FUZZ_MAX_SUBSTEPS = "5000L"


def missing_tool(message: str) -> None:
    """Fail under CI (a tool that install_tools.sh should have provided), skip elsewhere (tests/tools.py)."""
    missing(message + " (run tests/c/install_tools.sh)")


def c_compiler() -> list[str]:
    """$CC if set, else gcc, else cc; also used for build_fmu.py --sanitize so that the ASan runtimes match."""
    if os.environ.get("CC"):
        command = shlex.split(os.environ["CC"])
        if shutil.which(command[0]):
            return command
        missing_tool(f"the compiler CC={os.environ['CC']!r} is not on PATH")
    for name in ("gcc", "cc"):
        if shutil.which(name):
            return [name]
    missing_tool("no C compiler (gcc or cc) on PATH")
    raise AssertionError("unreachable")


def run(command: list[str], log_name: str, timeout: float, env: dict[str, str] | None = None,
        cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run a command, keep its output in .build/c_tests/<log_name>.log, and return the completed process."""
    OUT.mkdir(parents=True, exist_ok=True)
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd,
                                errors="replace")
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"timed out after {timeout} s: {' '.join(map(str, command))}\n{exc.stdout or ''}{exc.stderr or ''}")
    (OUT / f"{log_name}.log").write_text(f"$ {shlex.join(map(str, command))}\n{result.stdout}{result.stderr}")
    return result


def tail(text: str, lines: int = 60) -> str:
    return "\n".join(text.splitlines()[-lines:])


def compile_c(command: list[str], what: str, timeout: float = 180, on_failure=None) -> None:
    """Run a compile command (log: .build/c_tests/compile_<what>.log); on failure call on_failure(result) if given
    (a missing runtime: skip or fail as missing_tool does), then fail with the compiler's output."""
    result = run(command, f"compile_{what}", timeout=timeout)
    if result.returncode != 0 and on_failure is not None:
        on_failure(result)
    assert result.returncode == 0, f"compiling {what} failed:\n$ {shlex.join(command)}\n{result.stdout}{result.stderr}"


def compiled(what: str, command: list[str], exe_name: str, inputs: list[Path] = (), timeout: float = 180,
             on_failure=None) -> Path:
    """The program that `command -o <exe_name>` compiles (see compile_c), built once per content of its inputs (the
    FMU build inputs, tests/c/ and the given files), compiler and command in the test build cache; its path."""
    files = [*build_inputs(), *c_test_sources(), *inputs]
    entry = key(files, [tool_identity((command[0],)), *command, exe_name])
    folder = cached(f"program-{what}", entry,
                    lambda out: compile_c([*command, "-o", str(out / exe_name)], what, timeout, on_failure))
    return folder / exe_name


def sanitize_build(compiler: list[str]) -> Path:
    """The folder into which `build_fmu.py --sanitize --build-dir` (CC = compiler) wrote the ASan + UBSan libraries
    sanitize/<id>.so (FMI 2.0) and sanitize/fmi3/<id>.so (FMI 3.0) of the three models (--model: the design FMUs'
    instrumented libraries are not used here): run once per sources and compiler in the test build cache, shared by
    this file and test_fmi3_robustness.py."""
    def build(out: Path) -> None:
        env = dict(os.environ, CC=shlex.join(compiler))
        models = [arg for model in MODELS for arg in ("--model", model)]
        result = run([sys.executable, str(ROOT / "build_fmu.py"), "--sanitize", *models, "--build-dir", str(out)],
                     "build_sanitize", 300, env=env, cwd=ROOT)
        assert result.returncode == 0, f"build_fmu.py --sanitize failed:\n{result.stdout}{result.stderr}"

    return cached("sanitize", key(build_inputs(), [tool_identity(tuple(compiler)), *compiler]), build)


# ------------------------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, dict[str, str]]:
    """Each dist/<model>.fmu unzipped: {model: {"lib": path of the .so, "guid": GUID from modelDescription.xml}}."""
    root = tmp_path_factory.mktemp("fmus")
    found = {}
    for model in MODELS:
        fmu = DIST / f"{model}.fmu"
        assert fmu.is_file(), f"{fmu} is missing: run `make build`"
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(root / model)
        description = ET.parse(root / model / "modelDescription.xml").getroot()
        identifier = description.find("CoSimulation").get("modelIdentifier")
        lib = root / model / "binaries" / "linux64" / f"{identifier}.so"
        assert lib.is_file(), f"{fmu} has no binaries/linux64/{identifier}.so"
        found[model] = {"lib": str(lib), "guid": description.get("guid"), "xml": str(root / model / "modelDescription.xml")}
    return found


@pytest.fixture(scope="module")
def robustness_program() -> Path:
    """fmi_robustness built normally (also the binary that valgrind runs)."""
    compiler = c_compiler()
    return compiled("fmi_robustness", [*compiler, *STRICT_C, "-O2", "-g", f"-I{SRC / 'include'}",
                                       str(C_DIR / "fmi_robustness.c"), "-ldl", "-lpthread", "-lm"],
                    "fmi_robustness")


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory) -> tuple[Path, dict[str, Path]]:
    """fmi_robustness with ASan+UBSan, and the libraries of build_fmu.py --sanitize built with the same compiler."""
    compiler = c_compiler()
    probe_dir = tmp_path_factory.mktemp("asan_probe")
    (probe_dir / "main.c").write_text("int main(void) { return 0; }\n")
    probe = run([*compiler, *SANITIZE, str(probe_dir / "main.c"), "-o", str(probe_dir / "main")], "probe_asan", 60)
    if probe.returncode != 0:
        missing_tool(f"{compiler[0]} cannot link -fsanitize=address,undefined programs: {probe.stderr.strip()}")
    libs = {model: sanitize_build(compiler) / "sanitize" / f"{model}.so" for model in MODELS}
    for lib in libs.values():
        assert lib.is_file(), f"build_fmu.py --sanitize did not write {lib}"
    exe = compiled("fmi_robustness_asan", [*compiler, *STRICT_C, *SANITIZE, "-O1", "-g", f"-I{SRC / 'include'}",
                                           str(C_DIR / "fmi_robustness.c"), "-ldl", "-lpthread", "-lm"],
                   "fmi_robustness_asan")
    return exe, libs


def robustness_args(fmus: dict, model: str, libs: dict | None = None) -> list[str]:
    other = OTHER[model]
    lib = str(libs[model]) if libs else fmus[model]["lib"]
    other_lib = str(libs[other]) if libs else fmus[other]["lib"]
    return [model, lib, fmus[model]["guid"], other, other_lib, fmus[other]["guid"]]


def assert_all_checks_passed(result: subprocess.CompletedProcess, model: str) -> None:
    output = result.stdout + result.stderr
    summary = re.search(rf"^{model}: (\d+) checks, (\d+) failed$", result.stdout, re.M)
    failures = "\n".join(line for line in output.splitlines() if line.startswith("FAIL"))
    assert result.returncode == 0 and summary and summary.group(2) == "0", (
        f"fmi_robustness {model}: exit status {result.returncode}\n{failures[:20000]}\n...\n{tail(output)}")
    assert int(summary.group(1)) > 1000, f"only {summary.group(1)} checks ran"
    print(f"{model}: {summary.group(1)} checks passed")


# ------------------------------------------------------------------------------------------------ tests


@pytest.mark.parametrize("model", MODELS)
def test_variable_table_matches_model_description(fmus, robustness_program, model):
    """The robustness program's own variable table (names, value references, types, causality, variability, start,
    bounds) is the FMU's modelDescription.xml."""
    result = run([str(robustness_program), "--list", model], f"list_{model}", 30)
    assert result.returncode == 0, result.stderr
    expected = []
    for var in ET.parse(fmus[model]["xml"]).getroot().find("ModelVariables"):
        typed = next(iter(var))
        fields = [var.get("name"), var.get("valueReference"), typed.tag, var.get("causality"),
                  var.get("variability", "continuous")]
        for attribute in ("start", "min", "max"):
            value = typed.get(attribute)
            fields.append(f"{attribute}={float(value)!r}" if value is not None else f"{attribute}=-")
        expected.append(fields)
    listed = []
    for line in result.stdout.splitlines():
        fields = line.split()
        listed.append(fields[:5] + [f"{f.split('=')[0]}={float(f.split('=')[1])!r}" if not f.endswith("=-") else f
                                    for f in fields[5:]])
    assert listed == expected


@pytest.mark.parametrize("model", MODELS)
def test_robustness_normal_build(fmus, robustness_program, model):
    """Every check against the library shipped in dist/<model>.fmu."""
    result = run([str(robustness_program), *robustness_args(fmus, model)], f"robustness_{model}", 300)
    assert_all_checks_passed(result, model)


@pytest.mark.parametrize("model", MODELS)
def test_robustness_asan_ubsan(fmus, sanitized, model):
    """The same program and the FMU library instrumented with AddressSanitizer (incl. leaks) and UBSan."""
    exe, libs = sanitized
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=0:exitcode=86",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:exitcode=87")
    result = run([str(exe), "--quick", *robustness_args(fmus, model, libs)], f"robustness_asan_{model}", 300, env=env)
    assert "Sanitizer" not in result.stderr and "runtime error" not in result.stderr, tail(result.stderr, 80)
    assert_all_checks_passed(result, model)


@pytest.mark.parametrize("model", MODELS)
def test_robustness_valgrind(fmus, robustness_program, model):
    """The normal build under valgrind's memcheck: no invalid access, no uninitialised use, no leak."""
    if not shutil.which("valgrind"):
        missing_tool("valgrind is not installed")
    result = run(["valgrind", "--error-exitcode=1", "--leak-check=full", "--track-origins=yes",
                  str(robustness_program), "--quick", *robustness_args(fmus, model)], f"robustness_valgrind_{model}",
                 400)
    assert "ERROR SUMMARY: 0 errors" in result.stderr, tail(result.stderr, 80)
    assert_all_checks_passed(result, model)


@pytest.fixture(scope="module")
def clang() -> str:
    path = shutil.which("clang")
    if path is None:
        missing_tool("clang is not installed")
    return path


@pytest.mark.parametrize("model", MODELS + FUZZ_ONLY)
def test_fuzz(clang, tmp_path, model):
    """libFuzzer on the model linked directly: first every committed regression input, then FUZZ_RUNS[model] inputs of fuzzing
    from the seed corpus. A crash is saved under .build/c_tests/fuzz_artifacts_<model>/: add it to
    tests/c/regressions/<model>/ with the fix."""
    gen = BUILD / "gen" / model
    assert (gen / "model_vars.h").is_file(), f"{gen / 'model_vars.h'} is missing: run `make build`"
    command = [clang, *STRICT_C, "-g", "-O1", "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all",
               f"-DMAX_SUBSTEPS={FUZZ_MAX_SUBSTEPS}", f"-I{SRC / 'include'}", f"-I{SRC / 'common'}", f"-I{gen}",
               str(C_DIR / "fuzz_fmi.c"), str(SRC / "common" / "fmu_core.c"), str(SRC / "common" / "fmu_glue.c"),
               *model_sources(model), "-lm"]
    exe = compiled(f"fuzz_{model}", command, f"fuzz_{model}", [gen / "model_vars.h"], 300, fuzzer_runtime_missing)

    seeds = C_DIR / "corpus" / ("fsmc" if model in FUZZ_ONLY else model)
    run_fuzzer(exe, model, seeds, tmp_path,
               sorted(p for p in (C_DIR / "regressions" / model).glob("*") if p.is_file()))


def fuzzer_runtime_missing(result: subprocess.CompletedProcess) -> None:
    """on_failure of a libFuzzer target's compilation: clang without its runtimes is a missing tool."""
    if "libclang_rt" in result.stderr:
        missing_tool(f"clang lacks its libFuzzer/sanitizer runtimes: {result.stderr.strip()[:300]}")


def model_sources(model: str) -> list[str]:
    """The C files of fmu_src/<model>/model.toml's `sources`: model.c from the model's folder, any other (linalg.c)
    from fmu_src/common/."""
    sources = tomllib.loads((SRC / model / "model.toml").read_text(encoding="utf-8"))["model"]["sources"]
    return [str(SRC / model / name if (SRC / model / name).is_file() else SRC / "common" / name) for name in sources]


def grown_corpus(name: str, tmp_path: Path) -> Path | None:
    """tests/c/corpus/grown/<name>.zip (the inputs of a long fuzz run of this target that add coverage; see
    store_grown_corpus) extracted into tmp_path/grown, or None if the target has none."""
    archive = GROWN / f"{name}.zip"
    if not archive.is_file():
        return None
    folder = tmp_path / "grown"
    with zipfile.ZipFile(archive) as zipped:
        zipped.extractall(folder)
    return folder


def store_grown_corpus(exe: Path, name: str, corpora: list[Path], tmp_path: Path) -> None:
    """With FUZZ_GROW_CORPUS=1: merge the corpora (the run's new units, the old grown corpus, the seeds) with
    libFuzzer's -merge=1 -use_counters=0 (the smallest set of inputs that covers every edge they cover) and write
    it to tests/c/corpus/grown/<name>.zip, reproducibly (sorted names, fixed timestamps)."""
    merged = tmp_path / "merged"
    merged.mkdir()
    result = run([str(exe), "-merge=1", "-use_counters=0", str(merged), *map(str, corpora)], f"fuzz_merge_{name}",
                 600, env=dict(os.environ, ASAN_OPTIONS="detect_leaks=0"))
    assert result.returncode == 0, f"merging the corpus of {name} failed:\n{tail(result.stderr)}"
    seeds = {p.read_bytes() for p in corpora[-1].iterdir() if p.is_file()}  # committed already, as themselves
    for path in list(merged.iterdir()):
        if path.read_bytes() in seeds:
            path.unlink()
    GROWN.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(GROWN / f"{name}.zip", "w", zipfile.ZIP_DEFLATED) as zipped:
        for path in sorted(merged.iterdir()):
            zipped.writestr(zipfile.ZipInfo(path.name, date_time=(1980, 1, 1, 0, 0, 0)), path.read_bytes(),
                            zipfile.ZIP_DEFLATED)
    print(f"grown corpus of {name}: {len(list(merged.iterdir()))} inputs -> {GROWN / f'{name}.zip'}")


def hex_dump(path: Path, limit: int = HEX_DUMP_LIMIT) -> str:
    """The file as `xxd` shows it: offset, 16 bytes in hex, the printable ASCII; at most `limit` bytes."""
    data = path.read_bytes()
    lines = []
    for offset in range(0, min(len(data), limit), 16):
        chunk = data[offset:offset + 16]
        hexes = " ".join(chunk[i:i + 2].hex() for i in range(0, len(chunk), 2))
        text = "".join(chr(b) if 32 <= b < 127 else "." for b in chunk)
        lines.append(f"{offset:08x}: {hexes:<39}  {text}")
    if len(data) > limit:
        lines.append(f"... {len(data) - limit} more bytes in the file")
    return "\n".join(lines)


def findings_report(artifacts: Path, exe: Path, replay: str) -> str:
    """Every file libFuzzer left in `artifacts` (crash-, leak-, timeout-, oom-, slow-unit-...): its path, size and
    hex dump, and the command that replays it, for the failure message (and so for the CI log)."""
    parts = []
    for path in sorted(p for p in artifacts.iterdir() if p.is_file()):
        parts.append(f"--- {path} ({path.stat().st_size} bytes); replay: {exe} {path}\n{hex_dump(path)}")
    parts.append(f"the run, to repeat it: {replay}")
    return "\n".join(parts)


@functools.lru_cache(maxsize=None)
def no_aslr_prefix() -> tuple[str, ...]:
    """`setarch <machine> -R`: the command prefix that runs a program with address randomisation off.

    The fuzz targets compare pointers (instances, states), and libFuzzer feeds compared values back into its
    mutations, so with randomised addresses two runs of one -seed part ways after a few thousand inputs; without,
    they are the same run (the same corpus, file for file)."""
    setarch = require_tool("setarch", "it runs the fuzzer with address randomisation off, so that -seed repeats a run")
    prefix = (setarch, platform.machine(), "-R")
    probe = subprocess.run([*prefix, "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        missing(f"{shlex.join(prefix)} cannot turn address randomisation off here: {probe.stderr.strip()}")
    return prefix


def run_fuzzer(exe: Path, name: str, seeds: Path, tmp_path: Path, regressions: Sequence[Path] = ()) -> int:
    """Run a libFuzzer target: first on every regression input, then FUZZ_RUNS[name] inputs from the seed corpus
    and the target's grown corpus (tests/c/corpus/grown/<name>.zip: libFuzzer first runs every input of both, so
    the run starts from the coverage a long run reached; new units go to a scratch corpus), with -seed=FUZZ_SEED
    and address randomisation off (no_aslr_prefix: the same command on the same binary is the same run); fail on
    any finding, with each input libFuzzer kept (fuzz_artifacts_<name>/ of the C tests' log folder) dumped in hex
    and the command that repeats the run. Returns the number of inputs run. No speed is asserted: a slow machine
    takes longer for the same work."""
    artifacts = OUT / f"fuzz_artifacts_{name}"
    shutil.rmtree(artifacts, ignore_errors=True)
    artifacts.mkdir(parents=True)
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1", UBSAN_OPTIONS="print_stacktrace=1")
    if regressions:
        result = run([str(exe), f"-artifact_prefix={artifacts}/", *map(str, regressions)], f"fuzz_regressions_{name}",
                     120, env=env)
        assert result.returncode == 0, (f"a regression input fails again:\n{tail(result.stderr, 80)}\n"
                                        f"{findings_report(artifacts, exe, str(exe))}")
    assert len(list(seeds.glob("*"))) >= 3, f"the seed corpus {seeds} is missing"
    grown = grown_corpus(name, tmp_path)
    work_corpus = tmp_path / "corpus"  # new units go here; the committed seeds stay untouched
    work_corpus.mkdir()
    runs = max(1, round(FUZZ_RUNS[name] * FUZZ_RUNS_FACTOR))
    # -reload=0: the corpus is read once, so the run depends on the seed, the corpora and the binary only.
    command = [*no_aslr_prefix(), str(exe), f"-seed={FUZZ_SEED}", f"-runs={runs}", "-reload=0", "-timeout=20",
               "-rss_limit_mb=2048", "-print_final_stats=1", f"-artifact_prefix={artifacts}/", str(work_corpus),
               str(seeds), *([str(grown)] if grown else [])]
    result = run(command, f"fuzz_{name}", FUZZ_WALL_SECONDS, env=env)
    found = sorted(p.name for p in artifacts.iterdir())
    assert result.returncode == 0 and not found, (
        f"the fuzzer found a problem (inputs in {artifacts}: {found}):\n{tail(result.stderr, 80)}\n"
        f"{findings_report(artifacts, exe, shlex.join(command))}")
    done = re.findall(r"^#(\d+)\s+DONE\s+cov: (\d+) ft: (\d+) corp: (\d+)/\S+.*?exec/s: (\d+)", result.stderr, re.M)
    assert done, f"no libFuzzer summary in the output:\n{tail(result.stderr)}"
    executed, cov, features, units, per_second = done[-1]
    print(f"fuzz {name}: {executed} runs (seed {FUZZ_SEED}, {per_second} exec/s), coverage {cov} edges, "
          f"{features} features, corpus {units} inputs, no crash")
    if os.environ.get("FUZZ_GROW_CORPUS") == "1":
        store_grown_corpus(exe, name, [work_corpus, *([grown] if grown else []), seeds], tmp_path)
    return int(executed)
