"""`fsmc-harness accept`: the acceptance suite on someone else's FMUs, for their CI.

A controller FMU that claims an interface (default: fsmc) is checked against that interface's contract
(harness/contracts/interfaces.toml: the variables with causality, type and unit), then by the checks the contract
names, all from harness/reproduction/oracle_checks.py:

* controller_vs_oracle  -- its outputs against the independent oracle's law for identical inputs;
* closed_loop_vs_oracle -- the closed loop with the plant FMU against the oracle's closed loop;
* ideal_sliding         -- plain SMC at 10 us against the ideal sliding trajectory.

The plant FMU (default: our hydraulic_axis.fmu) is checked against the plant contract. The verdicts are printed
as a table (check, verdict, numbers) and optionally written as JUnit XML. Exit code 0 if every check passed,
1 if one failed, 2 for bad input (an unreadable FMU, a bad option). With `--design FILE` a design FMU is checked
against its design file instead (harness/design/accept.py: contract, law and closed loop against the
independent Section II oracle).
"""
from __future__ import annotations

import shutil
import tempfile
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Literal

from pydantic import Field

from harness.reproduction import oracle_checks as acceptance
from harness.reproduction.oracle_checks import CheckResult
from harness.errors import InputError
from harness.paths import CONTRACTS_DIR
from harness.simulation.fmu import read_fmu_description
from harness.output.results import atomic_write
from harness.inputs.schema import Strict, load_toml

CONTRACTS_FILE = CONTRACTS_DIR / "interfaces.toml"


class ContractVariable(Strict):
    """One variable an FMU of the interface must declare."""

    name: str
    causality: Literal["input", "output", "parameter"]
    type: Literal["Real", "Integer", "Boolean", "String"]
    unit: str | None = Field(None, description="declared unit (checked when given)")


class Interface(Strict):
    """One interface: its role in the closed loop, its variables and the checks that apply to it."""

    role: Literal["controller", "plant"]
    description: str
    checks: list[str] = Field(default_factory=list)
    variables: list[ContractVariable] = Field(min_length=1)


class InterfacesFile(Strict):
    """The interface contracts file."""

    schema_version: Literal[1]
    interfaces: dict[str, Interface] = Field(min_length=1)


def load_contracts(path: Path = CONTRACTS_FILE) -> dict[str, Interface]:
    """The interface contracts by name; every check named must be one of CHECKS."""
    contracts = load_toml(path, InterfacesFile).interfaces
    for name, interface in contracts.items():
        unknown = [c for c in interface.checks if c not in CHECKS]
        if unknown:
            raise InputError(f"{path}: [interfaces.{name}] unknown check '{unknown[0]}' (known: {', '.join(CHECKS)})")
    return contracts


def check_contract(fmu: Path, name: str, interface: Interface) -> CheckResult:
    """Does the FMU declare every variable of the contract with its causality, type and unit (and is it an FMI 2.0
    Co-Simulation FMU that can handle variable communication steps)? One line listing what is wrong."""
    description = read_fmu_description(fmu)
    declared = {v.name: v for v in description.modelVariables}
    problems = []
    if not description.coSimulation.canHandleVariableCommunicationStepSize:
        problems.append("canHandleVariableCommunicationStepSize is not true")
    for var in interface.variables:
        got = declared.get(var.name)
        if got is None:
            problems.append(f"no {var.causality} '{var.name}'")
            continue
        if got.causality != var.causality:
            problems.append(f"'{var.name}' is {got.causality}, not {var.causality}")
        if got.type != var.type:
            problems.append(f"'{var.name}' is {got.type}, not {var.type}")
        if var.unit is not None and (got.unit or "") != var.unit:
            problems.append(f"'{var.name}' has unit {got.unit or '(none)'}, not {var.unit}")
    summary = (f"{fmu.name} declares all {len(interface.variables)} variables of the {name} {interface.role} "
               "interface" if not problems else f"{fmu.name}: " + "; ".join(problems))
    return CheckResult(f"interface contract ({interface.role}: {name})", not problems, summary)


def _controller_vs_oracle(controller: Path, dist: Path) -> CheckResult:
    return acceptance.check_controller_vs_oracle(acceptance.load_oracle_module(), fmu_path=controller)


def _closed_loop_vs_oracle(controller: Path, dist: Path) -> CheckResult:
    from harness.simulation.excavator import ClosedLoop

    with ClosedLoop(dist) as loop:
        return acceptance.check_closed_loop_vs_oracle(loop)


def _ideal_sliding(controller: Path, dist: Path) -> CheckResult:
    from harness.simulation.excavator import ClosedLoop
    from harness.inputs.scenarios import load_scenario

    with ClosedLoop(dist) as loop:
        frame = loop.run(load_scenario("free_motion_fine"), "smc").frame
    return acceptance.check_ideal_sliding(frame)


#: check name -> function(controller FMU, folder holding it as fsmc.fmu and the plant as hydraulic_axis.fmu)
CHECKS: dict[str, Callable[[Path, Path], CheckResult]] = {
    "controller_vs_oracle": _controller_vs_oracle,
    "closed_loop_vs_oracle": _closed_loop_vs_oracle,
    "ideal_sliding": _ideal_sliding,
}


def run_acceptance(controller: Path, plant: Path, interface: str = "fsmc",
                   plant_interface: str = "hydraulic_axis") -> list[tuple[CheckResult, float]]:
    """Every check of the controller's interface, each with its duration [s]. The contract checks come first; if
    either fails, the other checks are reported as failed without running (their FMUs lack what they use)."""
    contracts = load_contracts()
    for name in (interface, plant_interface):
        if name not in contracts:
            raise InputError(f"unknown interface '{name}'; {CONTRACTS_FILE.name} defines: {', '.join(contracts)}")
    controller, plant = Path(controller), Path(plant)
    results = []
    for fmu, name in ((controller, interface), (plant, plant_interface)):
        start = time.perf_counter()
        results.append((check_contract(fmu, name, contracts[name]), time.perf_counter() - start))
    contract_ok = all(r.passed for r, _ in results)
    stage = Path(tempfile.mkdtemp(prefix="fsmc-accept-"))
    try:
        shutil.copyfile(controller, stage / "fsmc.fmu")  # the master's file names (harness/simulation/excavator.py)
        shutil.copyfile(plant, stage / "hydraulic_axis.fmu")
        for check in contracts[interface].checks:
            if not contract_ok:
                results.append((CheckResult(check, False, "not run: an interface contract check failed"), 0.0))
                continue
            start = time.perf_counter()
            results.append((CHECKS[check](stage / "fsmc.fmu", stage), time.perf_counter() - start))
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return results


def verdict_table(results: list[tuple[CheckResult, float]]) -> str:
    """The verdicts as a text table: check, PASS/FAIL, the numbers."""
    width = max(len(r.name) for r, _ in results)
    lines = [f"{'check':{width}s}  verdict  numbers", f"{'-' * width}  -------  -------"]
    lines += [f"{r.name:{width}s}  {'PASS' if r.passed else 'FAIL':7s}  {r.summary}" for r, _ in results]
    return "\n".join(lines)


def junit_xml(results: list[tuple[CheckResult, float]], controller: Path, plant: Path) -> str:
    """The verdicts as JUnit XML: one testsuite, one testcase per check, a <failure> with the numbers if failed."""
    failures = sum(not r.passed for r, _ in results)
    suite = ET.Element("testsuite", name="fsmc-harness accept", tests=str(len(results)), failures=str(failures),
                       errors="0", skipped="0", time=f"{sum(t for _, t in results):.3f}")
    props = ET.SubElement(suite, "properties")
    ET.SubElement(props, "property", name="controller", value=str(controller))
    ET.SubElement(props, "property", name="plant", value=str(plant))
    for result, seconds in results:
        case = ET.SubElement(suite, "testcase", classname="fsmc_harness.accept", name=result.name,
                             time=f"{seconds:.3f}")
        if not result.passed:
            failure = ET.SubElement(case, "failure", message=result.summary, type="AcceptanceCheckFailed")
            failure.text = "\n".join([result.summary, *result.notes])
        elif result.notes:
            ET.SubElement(case, "system-out").text = "\n".join(result.notes)
    root = ET.Element("testsuites", tests=str(len(results)), failures=str(failures))
    root.append(suite)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def accept(controller: Path, plant: Path, junit: Path | None = None, interface: str = "fsmc",
           design: Path | None = None) -> int:
    """The `accept` command: run, print the table, write JUnit XML if asked; 0 if all passed, else 1. With a
    design file, the design FMU's checks (harness/design/accept.py) instead of the fsmc interface's."""
    for path in (controller, plant):
        read_fmu_description(Path(path))  # unreadable FMU: bad input, before anything runs
    if design is not None:
        from harness.design.accept import run_design_acceptance

        start = time.perf_counter()
        checks = run_design_acceptance(Path(controller), Path(plant), Path(design))
        results = [(r, (time.perf_counter() - start) / len(checks)) for r in checks]
    else:
        results = run_acceptance(Path(controller), Path(plant), interface)
    print(verdict_table(results))
    failed = sum(not r.passed for r, _ in results)
    if junit is not None:
        text = junit_xml(results, Path(controller), Path(plant))
        atomic_write(Path(junit), lambda f: f.write(text))
    print(f"accept: {len(results) - failed} of {len(results)} checks passed"
          + (f" (JUnit XML: {junit})" if junit is not None else ""))
    return 1 if failed else 0
