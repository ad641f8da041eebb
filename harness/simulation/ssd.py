"""A System (harness.simulation.system) as an SSP 1.0 SystemStructureDescription, and back.

write: `render_ssd` turns a System into SSD XML (validated against the SSP 1.0 schema shipped with fmpy):
  * one ssd:Component per component, in the system's evaluation order, source `resources/<fmu>`; its connectors are
    the variables the system uses (connected, exogenous, recorded), in the FMU's model-variable order when a model
    description is given; a communication period of r > 1 master steps is an annotation (MASTER_ANNOTATION,
    element `Rate ratio="r"`), since SSP 1.0 has no per-component rates;
  * component -> component connections in the wiring's order;
  * with system_io: every exogenous signal as a system input connector connected to its component input(s), and
    every system output (the wiring's `outputs`) as a system output connector named like its recorded column;
  * the units of the FMUs, and a DefaultExperiment with the OSP fixed-step annotation baseStepSize = system step.

read: `read_ssd` turns an SSD (a .ssd file or an .ssp archive) into a System: components from ssd:Component (fmu =
the file name of `source`), connections, system inputs as exogenous signals, system outputs as recorded columns
(with the connector's unit), the step from the OSP annotation (or given), rates from MASTER_ANNOTATION, and the
time column first. The evaluation order is the elements' order; harness.simulation.master.feedthrough_order
derives one from the FMUs' ModelStructure for an SSD whose elements are listed otherwise.
"""
from __future__ import annotations

import zipfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path, PurePosixPath

from lxml import etree

from harness.errors import InputError
from harness.simulation.system import TIME, Column, Component, Connection, Input, Port, System

__all__ = ["NS", "MASTER_ANNOTATION", "render_ssd", "read_ssd", "parse_ssd", "validate_xml", "xml_bytes",
           "unit_elements", "merged_units", "SsdError"]

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
MASTER_ANNOTATION = "fsmc-excavator.master"
"""ssc:Annotation type carrying what SSP 1.0 cannot say: a component's communication period in master steps."""
MASTER_NS = "urn:fsmc-excavator:master"
FMU_TYPE = "application/x-fmu-sharedlibrary"


class SsdError(ValueError):
    """A generated SSD does not validate, or the FMUs do not fit the system."""


def q(prefix: str, tag: str) -> str:
    """The qualified tag name `{namespace}tag`."""
    return f"{{{NS[prefix]}}}{tag}"


# ------------------------------------------------------------------------------------------------ shared XML helpers


def _base_unit_key(unit) -> tuple[float, ...]:
    base = unit.baseUnit
    if base is None:
        return ()
    return tuple(float(getattr(base, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset"))


def merged_units(descriptions: Iterable) -> list:
    """The union of the FMUs' unit definitions; a name defined twice must mean the same unit (SsdError)."""
    units: dict[str, object] = {}
    for description in descriptions:
        for unit in description.unitDefinitions:
            if unit.name in units and _base_unit_key(units[unit.name]) != _base_unit_key(unit):
                raise SsdError(f"unit {unit.name!r} is defined differently by two FMUs")
            units.setdefault(unit.name, unit)
    return list(units.values())


def unit_elements(parent: etree._Element, units: Iterable) -> None:
    """ssc:Unit elements (with their ssc:BaseUnit) for fmpy Unit objects."""
    for unit in units:
        element = etree.SubElement(parent, q("ssc", "Unit"), name=unit.name)
        base = etree.SubElement(element, q("ssc", "BaseUnit"))
        if unit.baseUnit is not None:
            for exponent in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                value = getattr(unit.baseUnit, exponent)
                if value:
                    base.set(exponent, str(value))
            if unit.baseUnit.factor != 1.0:
                base.set("factor", repr(float(unit.baseUnit.factor)))
            if unit.baseUnit.offset != 0.0:
                base.set("offset", repr(float(unit.baseUnit.offset)))


def validate_xml(root: etree._Element, schema_file: str, what: str) -> None:
    """Validate against the SSP 1.0 schema `schema_file` shipped with fmpy (SsdError otherwise)."""
    import fmpy.ssp

    schema = etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / schema_file))
    if not schema.validate(root):
        raise SsdError(f"{what} does not validate against {schema_file}: {schema.error_log}")


def xml_bytes(root: etree._Element) -> bytes:
    """The document as UTF-8 bytes with an XML declaration."""
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


# ------------------------------------------------------------------------------------------------ writer


def _connector(parent: etree._Element, name: str, kind: str, variable: object | None, unit: str = "") -> None:
    connector = etree.SubElement(parent, q("ssd", "Connector"), name=name, kind=kind)
    kind_of_value = getattr(variable, "type", "Real") if variable is not None else "Real"
    if kind_of_value == "Real":
        typed = etree.SubElement(connector, q("ssc", "Real"))
        unit = (getattr(variable, "unit", None) or "") if variable is not None else unit
        if unit:
            typed.set("unit", unit)
    elif kind_of_value == "Integer":
        etree.SubElement(connector, q("ssc", "Integer"))
    else:
        raise SsdError(f"connector {name}: type {kind_of_value} is not supported")


def _component_ports(system: System, name: str, system_io: bool) -> tuple[list[str], list[str]]:
    """(input variables, output variables) of component `name` that the SSD shows, in wiring order."""
    inputs = [i.target.variable for i in system.inputs if i.target.component == name] if system_io else []
    inputs += [c.target.variable for c in system.connections if c.target.component == name]
    outputs = [c.source.variable for c in system.connections if c.source.component == name]
    outputs += [c.port.variable for c in system.columns if c.port and c.port.component == name]
    return list(dict.fromkeys(inputs)), list(dict.fromkeys(outputs))


def _in_model_order(names: list[str], description: object | None) -> list[str]:
    if description is None:
        return names
    order = {v.name: i for i, v in enumerate(description.modelVariables)}
    missing = [n for n in names if n not in order]
    if missing:
        raise SsdError(f"{description.modelName}: no variable {', '.join(missing)}")
    return sorted(names, key=order.__getitem__)


def render_ssd(system: System, descriptions: Mapping[str, object] | None = None, *, system_io: bool = True,
               bindings: Mapping[str, str] | None = None, description: str | None = None, stop_time: float = 1.0,
               resource: Callable[[Component], str] = lambda c: f"resources/{c.fmu}",
               generation_tool: str = "harness/simulation/ssd.py") -> bytes:
    """The SSD of `system` (see the module docstring).

    descriptions: component -> fmpy ModelDescription, for connector types and units and the FMUs' unit
    definitions (without one, connectors are Real with the recorded column's unit, if any).
    bindings: component -> the source of its ssd:ParameterBinding (an SSV file in the archive).
    """
    descriptions = dict(descriptions or {})
    bindings = dict(bindings or {})
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in descriptions.items()}
    column_units = {c.source: c.unit for c in system.columns}

    def variable(port: Port) -> object | None:
        table = variables.get(port.component)
        if table is None:
            return None
        if port.variable not in table:
            raise SsdError(f"{port.component} ({descriptions[port.component].modelName}) has no variable "
                           f"{port.variable!r}")
        return table[port.variable]

    # every namespace is declared on the root: libcosim reads the SSD with boost::property_tree, for which an
    # xmlns attribute on osp:Algorithm would be one more child ("Unknown algorithm: <xmlattr>")
    root = etree.Element(q("ssd", "SystemStructureDescription"), nsmap=dict(NS), version="1.0", name=system.name,
                         generationTool=generation_tool)
    xml_system = etree.SubElement(root, q("ssd", "System"), name=system.name,
                                  description=system.description if description is None else description)
    if system_io and (system.inputs or system.outputs):
        connectors = etree.SubElement(xml_system, q("ssd", "Connectors"))
        for signal in system.signals:
            target = next(i.target for i in system.inputs if i.signal == signal)
            _connector(connectors, signal, "input", variable(target), column_units.get(signal, ""))
        for output in system.outputs:
            port = system.column(output).port
            _connector(connectors, output, "output", variable(port), system.column(output).unit)

    elements = etree.SubElement(xml_system, q("ssd", "Elements"))
    for component in system.components:
        element = etree.SubElement(elements, q("ssd", "Component"), name=component.name, type=FMU_TYPE,
                                   source=resource(component))
        connectors = etree.SubElement(element, q("ssd", "Connectors"))
        inputs, outputs = _component_ports(system, component.name, system_io)
        md = descriptions.get(component.name)
        for name in _in_model_order(inputs, md):
            _connector(connectors, name, "input", variable(Port(component.name, name)))
        for name in _in_model_order(outputs, md):
            _connector(connectors, name, "output", variable(Port(component.name, name)),
                       column_units.get(f"{component.name}.{name}", ""))
        if component.name in bindings:
            xml_bindings = etree.SubElement(element, q("ssd", "ParameterBindings"))
            etree.SubElement(xml_bindings, q("ssd", "ParameterBinding"), type="application/x-ssp-parameter-set",
                             source=bindings[component.name])
        if component.ratio != 1:
            annotations = etree.SubElement(element, q("ssd", "Annotations"))
            annotation = etree.SubElement(annotations, q("ssc", "Annotation"), type=MASTER_ANNOTATION)
            etree.SubElement(annotation, f"{{{MASTER_NS}}}Rate", nsmap={"master": MASTER_NS},
                             ratio=str(component.ratio))

    connections = etree.SubElement(xml_system, q("ssd", "Connections"))

    def connect(start_element: str | None, start: str, end_element: str | None, end: str) -> None:
        connection = etree.SubElement(connections, q("ssd", "Connection"))
        if start_element is not None:
            connection.set("startElement", start_element)
        connection.set("startConnector", start)
        if end_element is not None:
            connection.set("endElement", end_element)
        connection.set("endConnector", end)

    for link in system.connections:
        connect(link.source.component, link.source.variable, link.target.component, link.target.variable)
    if system_io:
        for link in system.inputs:
            connect(None, link.signal, link.target.component, link.target.variable)
        for output in system.outputs:
            port = system.column(output).port
            connect(port.component, port.variable, None, output)

    if descriptions:
        unit_elements(etree.SubElement(root, q("ssd", "Units")), merged_units(descriptions.values()))
    experiment = etree.SubElement(root, q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(stop_time))
    annotations = etree.SubElement(experiment, q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, q("ssc", "Annotation"), type="com.opensimulationplatform")
    algorithm = etree.SubElement(annotation, q("osp", "Algorithm"))
    etree.SubElement(algorithm, q("osp", "FixedStepAlgorithm"), baseStepSize=repr(system.step))
    validate_xml(root, "SystemStructureDescription.xsd", f"SSD of {system.name}")
    return xml_bytes(root)


# ------------------------------------------------------------------------------------------------ reader


def read_ssd(path: Path, variant: str = "SystemStructure.ssd", step: float | None = None) -> System:
    """The System described by an .ssd file, or by SSD `variant` inside an .ssp archive (InputError naming the
    file and what is wrong)."""
    path = Path(path)
    where = f"{path}" if path.suffix != ".ssp" else f"{path}!{variant}"
    try:
        if path.suffix == ".ssp":
            with zipfile.ZipFile(path) as archive:
                data = archive.read(variant)
        else:
            data = path.read_bytes()
    except (OSError, KeyError, zipfile.BadZipFile) as exc:
        raise InputError(f"{where}: cannot read: {exc}") from None
    return parse_ssd(data, where, step)


def parse_ssd(data: bytes, where: str = "SSD", step: float | None = None) -> System:
    """The System of SSD bytes (see read_ssd)."""
    try:
        root = etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        raise InputError(f"{where}: not valid XML: {exc}") from None
    if root.tag != q("ssd", "SystemStructureDescription"):
        raise InputError(f"{where}: not an SSP 1.0 SystemStructureDescription (root {root.tag})")
    xml_system = root.find("ssd:System", NS)
    if xml_system is None:
        raise InputError(f"{where}: no ssd:System")
    if step is None:
        base = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/"
                         "osp:FixedStepAlgorithm", NS)
        if base is None or base.get("baseStepSize") is None:
            raise InputError(f"{where}: no fixed step (osp:FixedStepAlgorithm baseStepSize); pass the step")
        step = float(base.get("baseStepSize"))
    components = []
    for element in xml_system.findall("ssd:Elements/*", NS):
        if element.tag != q("ssd", "Component"):
            raise InputError(f"{where}: element {etree.QName(element).localname} '{element.get('name')}' is not "
                             "supported (only ssd:Component FMUs)")
        rate = element.find(f"ssd:Annotations/ssc:Annotation[@type='{MASTER_ANNOTATION}']/{{{MASTER_NS}}}Rate", NS)
        components.append(Component(name=element.get("name", ""), fmu=PurePosixPath(element.get("source", "")).name,
                                    ratio=int(rate.get("ratio")) if rate is not None else 1))
    units = {c.get("name"): (c.find("ssc:Real", NS).get("unit", "") if c.find("ssc:Real", NS) is not None else "")
             for c in xml_system.findall("ssd:Connectors/ssd:Connector", NS)}
    connections, inputs, columns, outputs = [], [], [Column(TIME, TIME, "s")], []
    for link in xml_system.findall("ssd:Connections/ssd:Connection", NS):
        start, end = link.get("startElement"), link.get("endElement")
        start_connector, end_connector = link.get("startConnector"), link.get("endConnector")
        if start and end:
            connections.append(Connection(Port(start, start_connector), Port(end, end_connector)))
        elif end:
            inputs.append(Input(start_connector, Port(end, end_connector)))
        elif start:
            outputs.append(end_connector)
            columns.append(Column(end_connector, f"{start}.{start_connector}", units.get(end_connector, "")))
        else:
            raise InputError(f"{where}: a connection {start_connector} -> {end_connector} joins two system "
                             "connectors")
    signals = list(dict.fromkeys(i.signal for i in inputs))
    columns[1:1] = [Column(s, s, units.get(s, "")) for s in signals]
    try:
        return System(name=xml_system.get("name", ""), description=xml_system.get("description", ""), step=step,
                      components=tuple(components), connections=tuple(connections), inputs=tuple(inputs),
                      columns=tuple(columns), outputs=tuple(outputs))
    except ValueError as exc:
        raise InputError(f"{where}: {exc}") from None
