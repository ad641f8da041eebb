"""axis_sensors under libFuzzer with ASan and UBSan, then under valgrind.

The generic fuzz target tests/c/fuzz_fmi.c drives any model through its generated variable table (FMI call programs
with hostile values, states, serialized buffers), linked directly with the sensor model: the same run as the design
FMUs get (test_design_robustness.py). Besides crashes and sanitizer findings it aborts when a non-OK status goes
unlogged, a NaN/Inf leaves fmi2GetReal with fmi2OK, fmi2DoStep allocates, or a serialized state does not round-trip.
FUZZ_RUNS["linked_axis_sensors"] inputs with a fixed -seed (test_c_robustness.py), from the fsmc seeds and the grown corpus
tests/c/corpus/grown/linked_axis_sensors.zip (test_design_robustness.fuzz_linked_model). Every input of the corpus
that run grew, and every input of the grown corpus (the inputs of a long run that cover every edge it reached), is
then replayed through a plain (uninstrumented) build of the same target under valgrind's memcheck
(tests/c/replay_inputs.c).
"""
from __future__ import annotations

import shutil
from pathlib import Path

import build_fmu
from build_cache import build_inputs, cached, key
from test_c_robustness import C_DIR, SRC, STRICT_C, c_compiler, clang, compiled, missing_tool, run, tail  # noqa: F401
from test_design_robustness import fuzz_linked_model

MODEL = "axis_sensors"


def test_fuzz_axis_sensors_and_replay_under_valgrind(clang, tmp_path: Path) -> None:  # noqa: F811 (fixture)
    # the generated header in a fixed folder of the test build cache, so that the programs built on it are cached
    gen = cached(f"gen-{MODEL}", key(build_inputs()),
                 lambda out: build_fmu.generate(*build_fmu.model_inputs(MODEL), out))
    # its own name: test_c_robustness.py fuzzes axis_sensors too (another build), maybe at the same time
    fuzz_linked_model(clang, tmp_path, MODEL, SRC / MODEL / "model.c", gen, name=f"linked_{MODEL}")
    if not shutil.which("valgrind"):
        missing_tool("valgrind is not installed")
    corpus = sorted(p for p in (tmp_path / "corpus").iterdir() if p.is_file())
    assert len(corpus) > 50, f"the fuzz run grew only {len(corpus)} inputs"
    grown = tmp_path / "grown"  # extracted by run_fuzzer
    corpus += sorted(p for p in grown.iterdir() if p.is_file()) if grown.is_dir() else []
    command = [*c_compiler(), *STRICT_C, "-O1", "-g", f"-I{SRC / 'include'}", f"-I{SRC / 'common'}", f"-I{gen}",
               f"-I{C_DIR}", str(C_DIR / "replay_inputs.c"), str(C_DIR / "fuzz_fmi.c"),
               str(SRC / "common" / "fmu_core.c"), str(SRC / "common" / "fmu_glue.c"), str(SRC / "common" / "linalg.c"),
               str(SRC / MODEL / "model.c"), "-lm"]
    exe = compiled(f"replay_{MODEL}", command, "replay", [gen / "model_vars.h"], 300)
    result = run(["valgrind", "--error-exitcode=1", "--leak-check=full", "--track-origins=yes", str(exe),
                  *map(str, corpus)], f"replay_valgrind_{MODEL}", 600)
    assert result.returncode == 0 and "ERROR SUMMARY: 0 errors" in result.stderr, tail(result.stderr, 80)
    assert f"replayed {len(corpus)} inputs" in result.stdout
    print(f"valgrind: {len(corpus)} fuzz inputs on {MODEL}, 0 errors")
