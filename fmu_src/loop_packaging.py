"""Package the controller and plant FMUs as one closed loop, for drop-in use in FMI/SSP tools.

Two products, both built from dist/fsmc.fmu (controller) and dist/hydraulic_axis.fmu (plant). The loop's
structure -- components, connections, exogenous inputs, system outputs, parameter sets -- is read from the wiring
harness/systems/excavator_axis.toml, the same description the harness's master runs; the SSDs are generated from
it by harness/simulation/ssd.py, so the harness and external tools see one system.

* ``dist/excavator_axis.ssp`` -- an SSP 1.0 package (build_ssp). It holds both FMUs under resources/, the paper's
  controller parameter sets as SSV files (resources/FSMC.ssv: fuzzy_mode = 1, resources/SMC.ssv: fuzzy_mode = 0,
  every other controller parameter at the Section III-C value shipped as the FMU's start value), and three system
  structure descriptions:

  - ``SystemStructure.ssd`` (the default variant): the closed loop plant x, v, a -> controller x, v, a and
    controller u -> plant u, with the reference x_ref, v_ref, a_ref and the load F_ext as *system inputs* and
    x, v, a, p_L, u, s as system outputs; the controller is bound to FSMC.ssv. fmpy.ssp.simulate_ssp drives the
    system inputs from its ``input`` argument (a dict of callables of time).
  - ``free_motion_FSMC.ssd`` and ``free_motion_SMC.ssd``: the same loop without system connectors, for masters
    that only connect component to component (libcosim/OSP rejects a connection without a startElement). The
    reference and load stay at the FMUs' start values, which are the paper's free-motion step (x0 = 0.144 m ->
    x_ref = 0.070 m, v_ref = a_ref = 0, F_ext = 0); each variant binds one SSV to the controller.

  Parameter names in the SSV files are the controller's own variable names (a component-level binding). fmpy's
  simulate_ssp does not apply the SSD's ParameterBindings itself; pass ``fmpy_parameter_set(ssp, "FSMC")``, which
  reads the SSV and prefixes ``controller.`` (the SSP 'prefix' rule for applying a component set at system level).

* ``dist/fsmc_axis_loop.fmu`` -- one FMI 2.0 co-simulation FMU made with fmpy.container_fmu (build_container).
  Inputs x_ref, v_ref, a_ref, F_ext; outputs x, v, a, p_L, u, u_eq, u_sw, u_fuzzy, s; every parameter of both
  FMUs under its own name. Its runtime steps both FMUs with the fixed internal step (default 1 ms: the controller
  sample period), then copies the connections in their listed order: plant x, v, a first, then controller u,
  which the controller's direct feedthrough computes from the x just copied. For this loop that is the sequential
  master (u(x_k) drives the plant over [t_k, t_k+1]) with the reference input one sample late; the connections
  are first copied in fmi2ExitInitializationMode, so the controller starts from the plant's real initial state.

Workarounds for fmpy 0.3.32 applied here: connections are described with variableType "Float64" (fmpy writes
the FMI 2 type "Real", which its own container runtime rejects: "unknown variant `Real`"); the container's
ModelStructure (Outputs with their dependencies, InitialUnknowns) is filled in, without which ``fmpy validate``
fails; and the archive is written here, because fmpy zips the folder into itself (see _container_entries).
"""
from __future__ import annotations

import os
import shutil
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Mapping

from lxml import etree

from fmpy import read_model_description
from fmpy.model_description import (CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown)

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # loaded by path (build_fmu.py, tests): the wiring reader lives in harness/
    sys.path.insert(0, str(ROOT))

from harness.paths import SYSTEMS_DIR  # noqa: E402
from harness.simulation import ssd  # noqa: E402
from harness.simulation.ssd import NS, SsdError, merged_units, q, unit_elements, validate_xml, xml_bytes  # noqa: E402
from harness.simulation.system import load_system  # noqa: E402

if TYPE_CHECKING:
    from fmpy.ssp.ssd import ParameterSet

WIRING = SYSTEMS_DIR / "excavator_axis.toml"  # the package's own wiring files (a checkout's or the installed one's)
"""The closed loop's description (components, connections, exogenous inputs, recorded signals, parameter sets)."""
SYSTEM = load_system(WIRING)
CONTROLLER = "controller"
"""Element name of the controller FMU in the SSP and in the container (a component of the wiring)."""
PLANT = "plant"
"""Element name of the plant FMU in the SSP and in the container (a component of the wiring)."""
CONTROLLER_FMU = SYSTEM.component(CONTROLLER).fmu
PLANT_FMU = SYSTEM.component(PLANT).fmu
SSP_FILE = f"{SYSTEM.name}.ssp"
CONTAINER_FILE = "fsmc_axis_loop.fmu"

FEEDBACK = tuple(c.target.variable for c in SYSTEM.connections
                 if c.source.component == PLANT and c.target.component == CONTROLLER)
"""Controller inputs fed by the plant (x, v, a; each by the plant output of the same name)."""
ACTUATION = tuple((c.source.variable, c.target.variable) for c in SYSTEM.connections
                  if c.source.component == CONTROLLER and c.target.component == PLANT)
"""(controller output, plant input) connections."""
REFERENCE = tuple(i.target.variable for i in SYSTEM.inputs if i.target.component == CONTROLLER)
"""Controller inputs that carry the reference signal (exogenous inputs of the controller)."""
(LOAD,) = (i.target.variable for i in SYSTEM.inputs if i.target.component == PLANT)
"""Plant input that carries the external load (the plant's one exogenous input)."""
CONTROLLER_OUTPUTS = tuple(c.port.variable for c in SYSTEM.columns if c.port and c.port.component == CONTROLLER)
PLANT_OUTPUTS = tuple(c.port.variable for c in SYSTEM.columns if c.port and c.port.component == PLANT)
SYSTEM_OUTPUTS = tuple((SYSTEM.column(o).port.component, SYSTEM.column(o).port.variable) for o in SYSTEM.outputs)
"""(element, connector) pairs exposed as outputs of the default SSP variant."""

PARAMETER_SETS: dict[str, dict[str, int]] = {name.upper(): dict(values[CONTROLLER])
                                             for name, values in SYSTEM.parameter_sets.items()}
"""The paper's two controllers (Section III-C, Figs. 3 and 4), the wiring's parameter sets: fuzzy_mode overrides on
the FMU's start values."""
DEFAULT_PARAMETER_SET = "FSMC"
VARIANTS: dict[str, tuple[bool, str]] = {
    "SystemStructure.ssd": (True, DEFAULT_PARAMETER_SET),
    "free_motion_FSMC.ssd": (False, "FSMC"),
    "free_motion_SMC.ssd": (False, "SMC"),
}
"""SSD file -> (has system inputs/outputs, bound parameter set)."""

STEP_SIZE = SYSTEM.step
"""Communication step of the paper's simulation (Section III-C: 'A time step of 0.001 s')."""
STOP_TIME = 2.0

# A fixed timestamp for every zip entry, so that the same inputs give the same archive bytes.
_ZIP_DATE = (2001, 1, 1, 0, 0, 0)


class PackagingError(RuntimeError):
    """The FMUs do not fit the closed loop this module describes, or a generated file failed validation."""


# ------------------------------------------------------------------------------------------------ helpers


def _variables(model_description: ModelDescription) -> dict[str, ModelVariable]:
    return {v.name: v for v in model_description.modelVariables}


def _require_variables(model_description: ModelDescription, names: Iterable[str], causality: str) -> None:
    variables = _variables(model_description)
    for name in names:
        variable = variables.get(name)
        if variable is None or variable.causality != causality:
            raise PackagingError(f"{model_description.modelName}: expected an {causality} named {name!r}")


def _load(dist: Path) -> tuple[Path, ModelDescription, Path, ModelDescription]:
    """Read both FMUs' model descriptions and check that they have the variables the loop connects."""
    controller_path, plant_path = dist / CONTROLLER_FMU, dist / PLANT_FMU
    for path in (controller_path, plant_path):
        if not path.is_file():
            raise PackagingError(f"{path} not found: build the FMUs first (python build_fmu.py)")
    controller = read_model_description(str(controller_path))
    plant = read_model_description(str(plant_path))
    _require_variables(controller, (*REFERENCE, *FEEDBACK), "input")
    _require_variables(controller, CONTROLLER_OUTPUTS, "output")
    _require_variables(plant, (*(i for _, i in ACTUATION), LOAD), "input")
    _require_variables(plant, PLANT_OUTPUTS, "output")
    return controller_path, controller, plant_path, plant


def _units(*descriptions: ModelDescription) -> list:
    """The union of the FMUs' unit definitions; a name defined twice must mean the same unit."""
    try:
        return merged_units(descriptions)
    except SsdError as exc:
        raise PackagingError(str(exc)) from None


def _validate(root: etree._Element, schema_file: str, what: str) -> None:
    """Validate against the SSP 1.0 schema shipped with fmpy."""
    try:
        validate_xml(root, schema_file, what)
    except SsdError as exc:
        raise PackagingError(str(exc)) from None


def _write_zip_atomically(path: Path, entries: Mapping[str, bytes]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp", dir=path.parent)
    os.close(handle)
    try:
        with zipfile.ZipFile(tmp_name, "w", zipfile.ZIP_DEFLATED) as archive:
            for name, data in entries.items():
                info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                archive.writestr(info, data)
        os.chmod(tmp_name, 0o644)  # mkstemp makes it private; the products are for everyone, like the FMUs
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


# ------------------------------------------------------------------------------------------------ SSP


def parameter_set_values(controller: ModelDescription, name: str) -> list[tuple[ModelVariable, str]]:
    """(variable, value literal) of every controller parameter in parameter set `name` (a key of PARAMETER_SETS).

    Values are the FMU's start values (the Section III-C constants) with the set's overrides applied.
    """
    overrides = PARAMETER_SETS[name]
    parameters = [v for v in controller.modelVariables if v.causality == "parameter"]
    known = {v.name for v in parameters}
    for key in overrides:
        if key not in known:
            raise PackagingError(f"parameter set {name}: the controller has no parameter {key!r}")
    return [(v, str(overrides[v.name]) if v.name in overrides else str(v.start)) for v in parameters]


def render_ssv(controller: ModelDescription, name: str) -> bytes:
    """The SSV file of parameter set `name`, with component-relative (bare) parameter names."""
    root = etree.Element(q("ssv", "ParameterSet"), nsmap={k: NS[k] for k in ("ssv", "ssc")}, version="1.0",
                         name=name)
    root.set("description", f"Controller parameters of the paper's {name} (Ha et al. 2001, Section III-C); "
                            "fuzzy_mode 0 = SMC (13)+(35), 1 = FSMC tanh law (36)")
    parameters = etree.SubElement(root, q("ssv", "Parameters"))
    used_units: set[str] = set()
    for variable, value in parameter_set_values(controller, name):
        parameter = etree.SubElement(parameters, q("ssv", "Parameter"), name=variable.name)
        if variable.type == "Real":
            element = etree.SubElement(parameter, q("ssv", "Real"), value=value)
            if variable.unit:
                element.set("unit", variable.unit)
                used_units.add(variable.unit)
        elif variable.type == "Integer":
            etree.SubElement(parameter, q("ssv", "Integer"), value=value)
        else:
            raise PackagingError(f"parameter {variable.name}: type {variable.type} is not written to SSV")
    units = [u for u in controller.unitDefinitions if u.name in used_units]
    if units:
        unit_elements(etree.SubElement(root, q("ssv", "Units")), units)
    _validate(root, "SystemStructureParameterValues.xsd", f"resources/{name}.ssv")
    return xml_bytes(root)


def render_ssd(controller: ModelDescription, plant: ModelDescription, system_io: bool, parameter_set: str) -> bytes:
    """One SystemStructure description of the closed loop, generated from the wiring (harness.simulation.ssd).

    system_io: expose the wiring's exogenous inputs (reference and load) as system inputs and its outputs
    (SYSTEM_OUTPUTS) as system outputs; otherwise only component-to-component connections (reference and load at
    the FMUs' start values). The controller is bound to resources/<parameter_set>.ssv.
    """
    if system_io:
        suffix = f"; {', '.join(SYSTEM.signals)} are system inputs"
    else:
        suffix = "; reference and load at the FMUs' start values (free-motion step 0.144 -> 0.070 m)"
    try:
        return ssd.render_ssd(SYSTEM, {CONTROLLER: controller, PLANT: plant}, system_io=system_io,
                              bindings={CONTROLLER: f"resources/{parameter_set}.ssv"},
                              description=SYSTEM.description + suffix, stop_time=STOP_TIME,
                              generation_tool="fmu_src/loop_packaging.py")
    except SsdError as exc:
        raise PackagingError(str(exc)) from None


def build_ssp(dist: Path) -> Path:
    """Write dist/excavator_axis.ssp from dist/fsmc.fmu and dist/hydraulic_axis.fmu; return its path.

    Every SSD and SSV is validated against the SSP 1.0 schemas before the archive is (atomically) written.
    """
    dist = Path(dist)
    controller_path, controller, plant_path, plant = _load(dist)
    entries: dict[str, bytes] = {}
    for file_name, (system_io, parameter_set) in VARIANTS.items():
        entries[file_name] = render_ssd(controller, plant, system_io, parameter_set)
    entries[f"resources/{CONTROLLER_FMU}"] = controller_path.read_bytes()
    entries[f"resources/{PLANT_FMU}"] = plant_path.read_bytes()
    for name in PARAMETER_SETS:
        entries[f"resources/{name}.ssv"] = render_ssv(controller, name)
    ssp = dist / SSP_FILE
    _write_zip_atomically(ssp, entries)
    return ssp


def fmpy_parameter_set(ssp: Path, name: str = DEFAULT_PARAMETER_SET,
                       overrides: Mapping[str, float | int] | None = None) -> "ParameterSet":
    """Parameter set `name` of the SSP as an fmpy ParameterSet for fmpy.ssp.simulate_ssp(parameter_set=...).

    fmpy applies only the set passed to simulate_ssp (not the SSD's bindings) and matches names against
    '<component>.<variable>', so the SSV's bare names get the prefix 'controller.'. `overrides` maps bare
    controller parameter names to values that replace or extend the set (e.g. {"phi_bl": 0.5}).
    """
    from fmpy.ssp.ssd import Parameter, read_ssv

    parameter_set = read_ssv(str(ssp), resource=f"resources/{name}.ssv")
    for parameter in parameter_set.parameters:
        parameter.name = f"{CONTROLLER}.{parameter.name}"
    for key, value in (overrides or {}).items():
        full = f"{CONTROLLER}.{key}"
        parameter_set.parameters = [p for p in parameter_set.parameters if p.name != full]
        parameter_set.parameters.append(Parameter(name=full, type="Integer" if isinstance(value, int) else "Real",
                                                  value=str(value)))
    return parameter_set


# ------------------------------------------------------------------------------------------------ container


def _as_float64(variable: ModelVariable) -> ModelVariable:
    """A copy of an FMI 2 Real variable typed Float64, the only spelling fmpy's container runtime accepts in
    container.json connections."""
    if variable.type != "Real":
        raise PackagingError(f"connection of {variable.name}: only Real variables are connected")
    return ModelVariable(name=variable.name, valueReference=variable.valueReference, type="Float64",
                         causality=variable.causality, variability=variable.variability)


def _container_variable(source: ModelVariable) -> ModelVariable:
    """The container's own variable exposing `source` of a component, with the same name, type and attributes."""
    return ModelVariable(name=source.name, type=source.type, description=source.description,
                         causality=source.causality, variability=source.variability, unit=source.unit,
                         min=source.min, max=source.max, nominal=source.nominal,
                         start=None if source.causality == "output" else source.start)


def build_container(dist: Path, step_size: float = STEP_SIZE) -> Path:
    """Write dist/fsmc_axis_loop.fmu, the closed loop as one FMI 2.0 co-simulation FMU; return its path.

    step_size is the container's fixed internal step, i.e. the controller's sample period and the plant's
    communication step inside the container; each fmi2DoStep of the container must span whole internal steps.
    """
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection

    dist = Path(dist)
    controller_path, controller_md, plant_path, plant_md = _load(dist)
    controller = Component(name=CONTROLLER, filename=controller_path, modelDescription=controller_md)
    plant = Component(name=PLANT, filename=plant_path, modelDescription=plant_md)
    cv, pv = _variables(controller_md), _variables(plant_md)

    connections = [Connection(plant, [_as_float64(pv[fb])], controller, [_as_float64(cv[fb])]) for fb in FEEDBACK]
    connections += [Connection(controller, [_as_float64(cv[out])], plant, [_as_float64(pv[inp])])
                    for out, inp in ACTUATION]

    # exposed variables, in value-reference order 1..n (0 is time): the runtime maps vr k to mapping k-1
    exposed: list[tuple[Component, ModelVariable]] = []
    exposed += [(controller, cv[ref]) for ref in REFERENCE]
    exposed += [(plant, pv[LOAD])]
    exposed += [(plant, pv[out]) for out in PLANT_OUTPUTS]
    exposed += [(controller, cv[out]) for out in CONTROLLER_OUTPUTS]
    exposed += [(controller, v) for v in controller_md.modelVariables if v.causality == "parameter"]
    exposed += [(plant, v) for v in plant_md.modelVariables if v.causality == "parameter"]
    names = [v.name for _, v in exposed]
    if len(set(names)) != len(names):
        raise PackagingError(f"container variable names clash: {sorted(n for n in names if names.count(n) > 1)}")

    time = ModelVariable(name="time", type="Real", causality="independent", variability="continuous",
                         description="Simulation time")
    mappings: dict[ModelVariable, list[tuple[Component, ModelVariable]]] = {}
    model_variables = [time]
    by_name: dict[str, ModelVariable] = {}
    for component, source in exposed:
        variable = _container_variable(source)
        model_variables.append(variable)
        mappings[variable] = [(component, source)]
        by_name[source.name] = variable

    # ModelStructure: direct feedthrough inside the container is only component-internal, because connections
    # are copied after each internal step: an exposed output depends on the exposed inputs its FMU's
    # ModelStructure lists (the controller outputs on the reference inputs, the plant's a on F_ext, x, v and p_L
    # on no input).
    exposed_inputs = {(component.name, v.name) for component, v in exposed if v.causality == "input"}
    feedthrough = {}
    for component, description in ((plant, plant_md), (controller, controller_md)):
        for unknown in description.outputs:
            dependencies = unknown.dependencies if unknown.dependencies is not None else [
                v for v in description.modelVariables if v.causality == "input"]
            feedthrough[unknown.variable.name] = [by_name[d.name] for d in dependencies
                                                  if (component.name, d.name) in exposed_inputs]
    outputs = [Unknown(variable=by_name[out], dependencies=feedthrough[out])
               for out in (*PLANT_OUTPUTS, *CONTROLLER_OUTPUTS)]
    initial_unknowns = [Unknown(variable=by_name[out]) for out in (*PLANT_OUTPUTS, *CONTROLLER_OUTPUTS)]

    model_description = ModelDescription(
        fmiVersion="2.0",
        modelName="fsmc_axis_loop",
        instantiationToken="{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "fsmc-excavator/fsmc_axis_loop/"
                                                + controller_md.guid + plant_md.guid + repr(step_size))) + "}",
        description=("Closed loop of one excavator axis (Ha et al. 2001): FSMC controller (fsmc.fmu) and "
                     f"hydraulic axis (hydraulic_axis.fmu) at a fixed internal step of {step_size:g} s (the "
                     "controller's sample period); reference and load are inputs"),
        author="fsmc-excavator project",
        version="1.0.0",
        generationTool="fmu_src/loop_packaging.py (fmpy.container_fmu)",
        unitDefinitions=_units(controller_md, plant_md),
        defaultExperiment=DefaultExperiment(startTime="0.0", stopTime=repr(STOP_TIME), stepSize=repr(step_size)),
        coSimulation=CoSimulation(modelIdentifier="container_fmu", canHandleVariableCommunicationStepSize=True,
                                  fixedInternalStepSize=step_size),
        modelVariables=model_variables,
        outputs=outputs,
        initialUnknowns=initial_unknowns,
    )
    configuration = Configuration(parallelDoStep=False, modelDescription=model_description,
                                  components=[controller, plant], connections=connections,
                                  variableMappings=mappings)

    target = dist / CONTAINER_FILE
    work = Path(tempfile.mkdtemp(prefix=".fsmc_axis_loop.", dir=dist))
    try:
        unzipdir = work / "container"
        unzipdir.mkdir()
        create_container_fmu(configuration, unzipdir, work / "fmpy_archive.fmu")
        _write_zip_atomically(target, _container_entries(unzipdir))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target


def _container_entries(unzipdir: Path) -> dict[str, bytes]:
    """The files of the container laid out by fmpy, re-zipped deterministically.

    fmpy 0.3.32 zips the folder into an archive inside that same folder, so its FMU holds a truncated copy of
    itself (Container.zip); it also copies the container runtime for every platform although the nested FMUs
    carry binaries for one. Here the archive is written from the folder's files, and binaries/<platform> is
    kept only where every nested FMU has a binary for that platform.
    """
    nested = [p for p in (unzipdir / "resources").iterdir() if p.is_dir()]
    platforms = {p.name for p in (unzipdir / "binaries").iterdir() if p.is_dir()}
    usable = {pf for pf in platforms if all((n / "binaries" / pf).is_dir() for n in nested)}
    if not usable:
        raise PackagingError(f"no platform has binaries for all nested FMUs (container runtime: {sorted(platforms)})")
    entries: dict[str, bytes] = {}
    for path in sorted(unzipdir.rglob("*")):
        if not path.is_file():
            continue
        relative = path.relative_to(unzipdir)
        if relative.parts[0] == "binaries" and relative.parts[1] not in usable:
            continue
        if relative.parts == ("Container.zip",):
            continue
        entries[relative.as_posix()] = path.read_bytes()
    return entries
