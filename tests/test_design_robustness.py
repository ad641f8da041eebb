"""The design FMUs under libFuzzer with ASan and UBSan (the fuzz target of tests/c/fuzz_fmi.c, which drives any
model through its generated variable table): the excavator design's controller and plant (n = 3, m = 1) and the
controller and plant of a two-input design (n = 4, m = 2) made here, so that every matrix loop runs with m > 1,
and the controller of a second two-input design (fuzz_laws: [sliding] method = "lq", the discrete reaching law by
default with T_s = 1 ms, the seeds' step, and every other reaching law's parameters nonzero, so that a mutated
switching_mode 2..5 runs the other reaching laws; its initialization computes Phi, Gamma, (C Gamma)^-1).

The seed corpus is the fsmc one: its programs of FMI calls pick value references through the model's own table,
so they are valid starting points for any model; with them, each target's grown corpus
tests/c/corpus/grown/<identifier>.zip (a 60 s run's inputs that cover every edge it reached, so that the short run
starts at the coverage the former 30 s run ended at: docs/testing.md). FUZZ_RUNS[<name>] inputs
per model (test_c_robustness.py: about 5 s here) with a fixed -seed; a crash is dumped in hex in the failure message.
"""
from __future__ import annotations

from pathlib import Path

import pytest

import build_fmu
from build_cache import build_inputs, cached, key
from test_c_robustness import C_DIR, SRC, STRICT_C, clang, compiled, fuzzer_runtime_missing, run_fuzzer  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
TWO_INPUT = """
[design]
name = "fuzz_two_input"
description = "n = 4, m = 2 design for the fuzz test"
source = "made up for the test"
[plant]
A = [[0.0, 1.0, 0.0, 0.0], [-2.0, -0.5, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [1.0, 0.0, -3.0, -0.7]]
B = [[0.0, 0.0], [1.0, 0.2], [0.0, 0.0], [0.1, 2.0]]
[sliding]
poles = [-3.0, -4.0]
[bounds]
delta = [0.1, 0.1, 0.1, 0.1]
epsilon = 0.2
upsilon = [0.5, 0.5]
[switching]
law = "robust"
phi_bl = [0.0, 0.1]
[fuzzy]
law = "gamma_delta"
gamma_m = [1.0, 2.0]
sigma_s = [1.0, 1.0]
sigma_ds = [0.1, 0.1]
[limits]
u_max = [10.0, 10.0]
"""

LAWS = TWO_INPUT.replace('name = "fuzz_two_input"', 'name = "fuzz_laws"').replace(
    "poles = [-3.0, -4.0]", 'method = "lq"\nQ = [[2.0, 0.3, 0.0, 0.0], [0.3, 1.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0], '
    "[0.0, 0.0, 0.0, 1.0]]").replace(
    'law = "robust"', 'law = "discrete"\neta = [1.0, 2.0]\nk = [3.0, 4.0]\nalpha = [0.5, 0.7]\nL = [4.0, 9.0]\n'
    "q = [50.0, 100.0]\neps = [1.0, 2.0]\nT_s = 0.001")
DESIGN_TEXTS = {"fuzz_two_input": TWO_INPUT, "fuzz_laws": LAWS}


def _targets(tmp: Path) -> dict[str, tuple[str, Path]]:
    """{identifier: (template folder, generated-header folder)} for the four design FMUs fuzzed here."""
    files = []
    for name, text in DESIGN_TEXTS.items():
        files.append(tmp / f"{name}.toml")
        files[-1].write_text(text, encoding="utf-8")
    out = {}
    for path in (ROOT / "designs" / "excavator.toml", *files):
        for template, identifier, sizes, overrides in build_fmu.design_models(path):
            gen = tmp / "gen" / identifier
            build_fmu.generate(*build_fmu.model_inputs(template, sizes), gen, sizes, overrides)
            out[identifier] = (template, gen)
    return out


@pytest.fixture(scope="module")
def targets() -> dict[str, tuple[str, Path]]:
    """The generated headers, made once per sources in the test build cache (a fixed folder, so that the fuzz
    targets compiled against them are cached too)."""
    folder = cached("design-fuzz-gen", key(build_inputs(), list(DESIGN_TEXTS.values())), _targets)
    return _targets_in(folder)


def _targets_in(folder: Path) -> dict[str, tuple[str, Path]]:
    """_targets' mapping for a folder that _targets has filled."""
    return {identifier: (template, folder / "gen" / identifier)
            for path in (ROOT / "designs" / "excavator.toml", *(folder / f"{name}.toml" for name in DESIGN_TEXTS))
            for template, identifier, _, _ in build_fmu.design_models(path)}


@pytest.mark.parametrize("identifier", ["excavator", "excavator_plant", "fuzz_two_input", "fuzz_two_input_plant",
                                        "fuzz_laws"])
def test_fuzz_design(clang, tmp_path, targets, identifier):  # noqa: F811 (clang is a fixture)
    template, gen = targets[identifier]
    fuzz_linked_model(clang, tmp_path, identifier, SRC / template / "model.c", gen)


def fuzz_linked_model(clang: str, tmp_path: Path, identifier: str, model_c: Path, gen: Path,
                      name: str | None = None) -> None:
    """Build fuzz_fmi.c linked with the glue, linalg.c and one model.c (its model_vars.h in gen), fuzz it for
    FUZZ_RUNS[name] inputs from the fsmc seed corpus and the target's grown corpus (test_c_robustness.run_fuzzer; name: the
    run's name for its logs, artifacts and grown corpus, default the identifier), and fail on any finding."""
    command = [clang, *STRICT_C, "-g", "-O1", "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all",
               f"-I{SRC / 'include'}", f"-I{SRC / 'common'}", f"-I{gen}", str(C_DIR / "fuzz_fmi.c"),
               str(SRC / "common" / "fmu_core.c"), str(SRC / "common" / "fmu_glue.c"), str(SRC / "common" / "linalg.c"),
               str(model_c),
               "-lm"]
    exe = compiled(f"fuzz_linked_{identifier}", command, f"fuzz_{identifier}", [gen / "model_vars.h"], 300,
                   fuzzer_runtime_missing)
    run_fuzzer(exe, name or identifier, C_DIR / "corpus" / "fsmc", tmp_path)
