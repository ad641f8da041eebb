"""`python -m harness crosscheck --out DIR`: both FMUs in the FMI cross-check layout.

For each FMU: fmus/2.0/cs/linux64/<Tool>/<Version>/<Model>/ holding <Model>.fmu, <Model>_in.csv (the inputs a
closed-loop run fed it), <Model>_ref.csv (its outputs when fmpy.simulate_fmu replays those inputs),
<Model>_ref.opt (StartTime, StopTime, StepSize, RelTol). The inputs come from the well-posed free-motion run
(SMC, boundary layer phi_bl = 50 m/s2, 1 ms). A chattering run would not do: the cross-check band test
(fmpy.util.validate_signal) resamples the reference onto 1000 points, which aliases a signal that alternates
every 1 ms sample, so even an identical replay fails it.
"""
from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.cross_check import validate_result
from fmpy.cross_check.validate_vendor_repo import validate_repo

from harness.simulation.excavator import DIST, ClosedLoop
from harness.output.results import atomic_write
from harness.inputs.scenarios import load_scenario

TOOL = "fsmc-excavator"
INPUTS = {"fsmc": ("x_ref", "v_ref", "a_ref", "x", "v", "a"), "hydraulic_axis": ("u", "F_ext")}
OUTPUTS = {"fsmc": ("u", "u_eq", "u_sw", "u_fuzzy", "s"), "hydraulic_axis": ("x", "v", "a", "p_L")}
STOP_TIME = 2.0


def _write_csv(path: Path, table: np.ndarray) -> None:
    names = table.dtype.names
    def write(stream) -> None:
        stream.write(",".join(names) + "\n")
        for row in table:
            stream.write(",".join(repr(float(v)) for v in row) + "\n")
    atomic_write(path, write)


def export(out: Path) -> list[Path]:
    """Write the cross-check folders for both FMUs under out/; return the model folders."""
    scenario = dataclasses.replace(load_scenario("free_motion"), duration=STOP_TIME)
    with ClosedLoop() as loop:
        frame = loop.run(scenario, "smc", controller_params={"phi_bl": 50.0}).frame
    folders = []
    for model in ("fsmc", "hydraulic_axis"):
        fmu = DIST / f"{model}.fmu"
        version = read_model_description(str(fmu)).version
        folder = out / "fmus" / "2.0" / "cs" / "linux64" / TOOL / version / model
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(fmu, folder / f"{model}.fmu")
        dtype = [("time", np.float64)] + [(n, np.float64) for n in INPUTS[model]]
        inputs = np.zeros(len(frame), dtype=dtype)
        inputs["time"] = frame["time"].to_numpy()
        for name in INPUTS[model]:
            inputs[name] = frame[name].to_numpy()
        _write_csv(folder / f"{model}_in.csv", inputs)
        step = scenario.plant_step
        result = simulate_fmu(str(fmu), stop_time=STOP_TIME, step_size=step, output_interval=step, input=inputs,
                              output=list(OUTPUTS[model]), fmi_type="CoSimulation")
        _write_csv(folder / f"{model}_ref.csv", result)
        atomic_write(folder / f"{model}_ref.opt",
                     lambda f: f.write(f"StartTime,0.0\nStopTime,{STOP_TIME}\nStepSize,{step}\nRelTol,1e-06\n"))
        folders.append(folder)
    return folders


def replay(folder: Path) -> str | None:
    """Simulate the folder's FMU with its _in.csv as a cross-check importer would; None if it matches _ref.csv,
    else fmpy's validate_result problem."""
    model = folder.name
    inputs = np.genfromtxt(folder / f"{model}_in.csv", delimiter=",", names=True, deletechars="")
    reference = np.genfromtxt(folder / f"{model}_ref.csv", delimiter=",", names=True, deletechars="")
    result = simulate_fmu(str(folder / f"{model}.fmu"), stop_time=STOP_TIME, step_size=float(inputs["time"][1]),
                          output_interval=float(inputs["time"][1]), input=inputs, output=list(OUTPUTS[model]),
                          fmi_type="CoSimulation")
    return validate_result(result=result, reference=reference, t_start=0.0, t_stop=STOP_TIME)


def crosscheck(out: Path) -> list[str]:
    """Export, validate the folder with fmpy's cross-check rules, and replay each FMU; return the problems."""
    folders = export(out)
    _, _, problems = validate_repo(str(out))
    for folder in folders:
        problem = replay(folder)
        if problem:
            problems.append(f"{folder.name}: replay differs from _ref.csv: {problem}")
    return problems
