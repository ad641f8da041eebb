"""The native runner built with AddressSanitizer and UBSan, driven from Python (the runtimes preloaded): batches with
traces, a rejected parameter set, two threads and a failing call run without a sanitizer report."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from tools import missing

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / ".build" / "sanitize"
FLAGS = ["-std=c99", "-O1", "-g", "-fPIC", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fsanitize=address,undefined",
         "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-shared"]
DRIVER = """
from pathlib import Path
from harness.simulation import native
from harness.simulation.excavator import CONTROLLER, scenario_signals
from harness.simulation.native_plan import build_plan
from harness.inputs.scenarios import load_scenario

runner = Path({runner!r})
scenario = load_scenario("digging_10ms")
sets = [{{}}, {{"plant": {{"M": -1.0}}}}, {{"controller": {{"phi_bl": 50.0}}}}, {{"plant": {{"x0": float("nan")}}}}]
table = native.run_batch(scenario, "fsmc", sets, traces=[0, 2], runner=runner, jobs=2)
assert table["complete"].tolist() == [True, False, True, False], table
assert len(table.loc[2, "trace"]) == len(scenario.times())
system = native.native_system()
plan = build_plan(system.system, system.vrs(), scenario.times(), scenario_signals(scenario), scenario.plant_step,
                  {{CONTROLLER: scenario.controller_period}})
plan.action_vr[plan.actions[1, 4]] = 4242  # the plant's GET: a value reference the FMU does not have
out = native._call(plan, system, [native.excavator_starts(scenario, "smc", {{}})] * 2, [0], runner)
assert out["status"].tolist() == [1, 1] and "4242" in out["errors"][1], out["errors"]
print("sanitized runner ok")
"""


def _runtime(name: str) -> str | None:
    path = subprocess.run(["gcc", f"-print-file-name={name}"], capture_output=True, text=True).stdout.strip()
    return path if os.path.isabs(path) and Path(path).is_file() else None


def test_runner_under_asan_and_ubsan():
    asan, ubsan = _runtime("libasan.so"), _runtime("libubsan.so")
    if asan is None or ubsan is None:
        missing("gcc's ASan/UBSan runtimes (libasan.so, libubsan.so) are not installed (Debian: libgcc-12-dev)")
    OUT.mkdir(parents=True, exist_ok=True)
    runner = OUT / "batch_runner.so"
    build = subprocess.run(["gcc", *FLAGS, f"-I{ROOT / 'fmu_src' / 'include'}", str(ROOT / "native" / "batch_runner.c"),
                            "-o", str(runner), "-ldl", "-lm"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    env = {**os.environ, "LD_PRELOAD": f"{asan}:{ubsan}", "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1", "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, "-c", DRIVER.format(runner=str(runner))], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-4000:]
    assert "sanitized runner ok" in run.stdout
    assert "ERROR: AddressSanitizer" not in run.stderr and "runtime error" not in run.stderr
