"""Robustness of the FMI 3.0 glue through its raw C API: tests/c/fmi3_robustness.c (the FMI 3.0 twin of
fmi_robustness.c) against each dist/fmi3/<id>.fmu library, built with -std=c99 -Wall -Wextra -Wpedantic -Werror:
  * natively against the shipped binaries/x86_64-linux library;
  * with -fsanitize=address,undefined against the sanitize/fmi3/<id>.so of build_fmu.py --sanitize;
  * under valgrind --error-exitcode=1 --leak-check=full;
  * cross-compiled, under Wine against binaries/x86_64-windows/<id>.dll;
and tests/c/fuzz_fmi3.c, a libFuzzer target (ASan/UBSan) compiled from the sources/ of each FMI 3.0 FMU
(fsmc, hydraulic_axis and two design FMUs with their arrays), FUZZ_RUNS["fmi3_<id>"] inputs each (about 5 s here,
test_c_robustness.py) with a fixed -seed, from the
seed corpus and the target's grown corpus tests/c/corpus/grown/fmi3_<id>.zip (a 60 s run's inputs that cover
every edge it reached: the short run starts at the coverage that the former 30 s run ended at, docs/testing.md).
Missing tools fail under CI and skip elsewhere (tests/c/install_tools.sh). The programs, the fuzz targets and the
sanitizer build come from the test build cache (tests/build_cache.py), shared with test_c_robustness.py.
"""
from __future__ import annotations

import os
import re
import shutil
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from build_cache import build_inputs, c_test_sources, cached, key, tool_identity
from fmu_helpers import ALL_FMU_NAMES
from test_c_robustness import (C_DIR, DIST, FUZZ_MAX_SUBSTEPS, MODELS, OTHER, SANITIZE, SRC, STRICT_C, c_compiler,
                               clang, compile_c, compiled, fuzzer_runtime_missing, missing_tool, run, run_fuzzer,
                               sanitize_build, tail)

MIN_CHECKS = 300


def fmu(model: str) -> Path:
    return DIST / "fmi3" / f"{model}.fmu"


@pytest.fixture(scope="module")
def fmi3_fmus(tmp_path_factory) -> dict[str, dict[str, str]]:
    """Each dist/fmi3/<model>.fmu unzipped: library paths, instantiation token, and the variables file."""
    root = tmp_path_factory.mktemp("fmi3_fmus")
    found = {}
    for model in MODELS:
        assert fmu(model).is_file(), f"{fmu(model)} is missing: run `make build`"
        with zipfile.ZipFile(fmu(model)) as archive:
            archive.extractall(root / model)
        md = read_model_description(str(fmu(model)))
        lines = []
        for v in md.modelVariables:
            fields = [v.start, v.min, v.max]
            lines.append(" ".join([str(v.valueReference), v.type, v.causality, v.variability or "continuous",
                                   *["-" if f is None else repr(float(f)) for f in fields]]))
        (root / f"{model}.vars").write_text("\n".join(lines) + "\n")
        found[model] = {"so": str(root / model / "binaries" / "x86_64-linux" / f"{model}.so"),
                        "dll": str(root / model / "binaries" / "x86_64-windows" / f"{model}.dll"),
                        "token": md.guid, "vars": str(root / f"{model}.vars")}
    return found


def arguments(fmus: dict, model: str, lib: str = "so", libs: dict | None = None) -> list[str]:
    other = OTHER[model]
    mine = str(libs[model]) if libs else fmus[model][lib]
    theirs = str(libs[other]) if libs else fmus[other][lib]
    return [model, mine, fmus[model]["token"], fmus[model]["vars"], theirs, fmus[other]["token"]]


def assert_passed(result, model: str) -> None:
    output = result.stdout + result.stderr
    summary = re.search(rf"^{model}: (\d+) checks, (\d+) failed$", result.stdout, re.M)
    failures = "\n".join(line for line in output.splitlines() if line.startswith("FAIL"))
    assert result.returncode == 0 and summary and summary.group(2) == "0", (
        f"fmi3_robustness {model}: exit status {result.returncode}\n{failures[:20000]}\n{tail(output)}")
    assert int(summary.group(1)) >= MIN_CHECKS, f"only {summary.group(1)} checks ran"
    print(f"{model} FMI 3.0: {summary.group(1)} checks passed")


def compile_program(compiler: list[str], exe_name: str, extra: list[str], libs: list[str], what: str) -> Path:
    """fmi3_robustness.c compiled (once per sources, compiler and flags: the test build cache)."""
    return compiled(what, [*compiler, *STRICT_C, *extra, f"-I{SRC / 'include'}", str(C_DIR / "fmi3_robustness.c"),
                           *libs], exe_name)


@pytest.fixture(scope="module")
def program() -> Path:
    return compile_program(c_compiler(), "fmi3_robustness", ["-O2", "-g"], ["-ldl", "-lm"], "fmi3_robustness")


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_robustness_normal_build(fmi3_fmus, program, model):
    result = run([str(program), *arguments(fmi3_fmus, model)], f"fmi3_robustness_{model}", 120)
    assert_passed(result, model)


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory) -> tuple[Path, dict[str, Path]]:
    """The program with ASan+UBSan and sanitize/fmi3/*.so of build_fmu.py --sanitize (same compiler; the build that
    test_c_robustness.py uses, made once: test_c_robustness.sanitize_build)."""
    compiler = c_compiler()
    probe_dir = tmp_path_factory.mktemp("asan3_probe")
    (probe_dir / "main.c").write_text("int main(void) { return 0; }\n")
    probe = run([*compiler, *SANITIZE, str(probe_dir / "main.c"), "-o", str(probe_dir / "main")], "probe_asan3", 60)
    if probe.returncode != 0:
        missing_tool(f"{compiler[0]} cannot link -fsanitize=address,undefined programs: {probe.stderr.strip()}")
    libs = {model: sanitize_build(compiler) / "sanitize" / "fmi3" / f"{model}.so" for model in MODELS}
    for lib in libs.values():
        assert lib.is_file(), f"build_fmu.py --sanitize did not write {lib}"
    exe = compile_program(compiler, "fmi3_robustness_asan", [*SANITIZE, "-O1", "-g"], ["-ldl", "-lm"],
                          "fmi3_robustness_asan")
    return exe, libs


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_robustness_asan_ubsan(fmi3_fmus, sanitized, model):
    exe, libs = sanitized
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=0:exitcode=86",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:exitcode=87")
    result = run([str(exe), *arguments(fmi3_fmus, model, libs=libs)], f"fmi3_robustness_asan_{model}", 300, env=env)
    assert "Sanitizer" not in result.stderr and "runtime error" not in result.stderr, tail(result.stderr, 80)
    assert_passed(result, model)


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_robustness_valgrind(fmi3_fmus, program, model):
    if not shutil.which("valgrind"):
        missing_tool("valgrind is not installed")
    result = run(["valgrind", "--error-exitcode=1", "--leak-check=full", "--track-origins=yes", str(program),
                  *arguments(fmi3_fmus, model)], f"fmi3_robustness_valgrind_{model}", 300)
    assert "ERROR SUMMARY: 0 errors" in result.stderr, tail(result.stderr, 80)
    assert_passed(result, model)


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_robustness_under_wine(fmi3_fmus, mingw, wine, model):
    """The same program cross-compiled, against the x86_64-windows DLLs under Wine."""
    if not Path(fmi3_fmus[model]["dll"]).is_file():
        missing_tool(f"{fmu(model)} has no x86_64-windows binary (no MinGW-w64 at build time)")
    exe = compile_program(mingw, "fmi3_robustness.exe", ["-O2"], ["-static", "-lm"], "fmi3_robustness_win64")
    result = wine([exe, *arguments(fmi3_fmus, model, lib="dll")], f"fmi3_robustness_wine_{model}")
    assert_passed(result, model)


#: The FMI 3.0 glue is the same for every FMU; fuzzed on the two scalar models and on a single- and a two-input
#: design (array variables of other shapes), FUZZ_RUNS["fmi3_<id>"] inputs each.
FUZZ3_FMUS = tuple(n for n in ("fsmc", "hydraulic_axis", "excavator", "two_input") if n in ALL_FMU_NAMES)


@pytest.mark.parametrize("identifier", FUZZ3_FMUS)
def test_fuzz_fmi3(clang, tmp_path, identifier):  # noqa: F811 (clang is a fixture)
    """libFuzzer on the FMI 3.0 glue, the target built from the FMU's own sources/ (core, glue, model, generated
    tables); seeds: the committed FMI 2.0 corpus of the model (fsmc's for the designs) read as FMI 3.0 programs."""
    flags = [*STRICT_C, "-g", "-O1", "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all",
             f"-DMAX_SUBSTEPS={FUZZ_MAX_SUBSTEPS}"]

    def build(out: Path) -> None:  # the FMU's sources/ next to the target (the FMU is built from build_inputs())
        src = out / "sources"
        with zipfile.ZipFile(fmu(identifier)) as archive:
            for name in archive.namelist():
                if name.startswith("sources/"):
                    archive.extract(name, out)
        c_files = sorted(str(p) for p in src.glob("*.c"))
        compile_c([clang, *flags, f"-I{src}", f"-I{C_DIR}", str(C_DIR / "fuzz_fmi3.c"), *c_files, "-lm", "-o",
                   str(out / f"fuzz3_{identifier}")], f"fuzz3_{identifier}", 300, fuzzer_runtime_missing)

    entry = key([*build_inputs(), *c_test_sources()], [tool_identity((clang,)), identifier, *flags])
    exe = cached(f"fuzz3-{identifier}", entry, build) / f"fuzz3_{identifier}"
    seeds = C_DIR / "corpus" / (identifier if (C_DIR / "corpus" / identifier).is_dir() else "fsmc")
    run_fuzzer(exe, f"fmi3_{identifier}", seeds, tmp_path)


from test_win64 import mingw, wine  # noqa: E402,F401  (the MinGW-w64 and Wine fixtures)
