"""Generate an FMU's modelDescription.xml and its C variable tables (model_vars.h) from one model.toml.

model.toml is the single source of truth for a model's variables: name, value reference, type, causality,
variability, unit, start, bounds, description and output dependencies. Nothing here is edited by hand.

A variable may be an array: `dims = [n]` or `[n, m]`, each size an integer or the name of a size given at load
time (`load_model(path, sizes={"n": 3, "m": 1})`, as for a design's controller). An array occupies prod(dims)
consecutive value references from its `vr` (or, with `vr` omitted, from the next free one) and consecutive slots
of the C arrays; FMI 2.0 sees it flattened into scalars `name[i]` / `name[i,k]` (structured naming, 1-based,
row-major). Its start (and min, max) is a scalar for every element or a nested list of the array's shape;
`overrides["starts"]` replaces the start of any variable (how a design's matrices become defaults).

Model Exchange (`interfaces = ["cs", "me"]` in [model]; default ["cs"]): a Real variable with
`derivative_of = "x"` is the time derivative of the continuous state x (an output or a local, with a `nominal`);
the states are the variables so named, in the order of their derivatives. A local (`causality = "local"`) with
`event_indicator = true` is an event indicator (FMI 2.0 counts them, FMI 3.0 lists their value references). An
output's or a derivative's `depends_on` may name states as well as inputs (the knowns of Continuous-Time Mode);
the harness reads only the inputs among them for direct feedthrough.

`overrides["elements"]` gives an array variable a unit and a description per element (how a design's state and
input names and units reach its FMUs): `{"x": {"units": [...], "descriptions": [...], "description": "..."}}`,
each list one entry per element row-major ("" = unit-less), `description` the whole array's. FMI 2.0 declares
each element's own unit and description; an FMI 3.0 array variable has one unit and one description, so it gets
the elements' unit only when they all share it (none otherwise) and the whole array's description, which names
every element. A unit that [units] does not define is declared by name alone (no BaseUnit: a free-text unit of a
design file has no stated SI exponents).
"""
from __future__ import annotations

import hashlib
import math
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local")
INTERFACES = ("cs", "me")
TYPES = ("Real", "Integer")
VARIABILITIES = ("fixed", "tunable", "continuous", "discrete")
GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"
GLUE_SOURCES = {2: ("fmu_core.c", "fmu_glue.c"), 3: ("fmu_core.c", "fmu3_glue.c")}
"""The C files of the shared FMI layer per FMI version, compiled with a model's own sources (model.toml 'sources')."""
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32"}
LOG_CATEGORIES = (
    ("logStatusWarning", "Discarded requests"),
    ("logStatusError", "Errors, each naming the FMI function"),
    ("logAll", "Informational messages"),
)


class ModelDefinitionError(ValueError):
    """A model.toml that is not a valid model definition; the message names the file and the field."""


@dataclass
class Variable:
    """One scalar variable of the model, as declared in model.toml."""

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    description: str
    unit: str | None = None
    start: float | int | None = None
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False
    depends_on: list[str] = field(default_factory=list)
    dims: tuple[int, ...] = ()
    starts: list[float] | None = None  # an array's start per element (row-major), when start is not one scalar
    derivative_of: str | None = None  # Model Exchange: the state this variable is the time derivative of
    nominal: float | None = None
    event_indicator: bool = False
    element_units: list[str | None] | None = None  # an array's unit per element (overrides["elements"])
    element_descriptions: list[str] | None = None  # an array's description per element (overrides["elements"])

    @property
    def size(self) -> int:
        """Number of scalar elements (1 for a scalar)."""
        return math.prod(self.dims) if self.dims else 1

    def element_names(self) -> list[str]:
        """The FMI 2.0 structured names of the elements, row-major, 1-based: x[1], A[1,2]; [name] for a scalar."""
        if not self.dims:
            return [self.name]
        return [f"{self.name}[{','.join(str(i + 1) for i in idx)}]" for idx in _indices(self.dims)]

    def elements(self) -> list["Variable"]:
        """The variable as FMI 2.0 scalars: itself, or one Variable per element with consecutive vrs."""
        if not self.dims:
            return [self]
        out = []
        for k, name in enumerate(self.element_names()):
            start = self.starts[k] if self.starts is not None else self.start
            unit = self.element_units[k] if self.element_units is not None else self.unit
            description = self.element_descriptions[k] if self.element_descriptions is not None else self.description
            out.append(Variable(name=name, vr=self.vr + k, type=self.type, causality=self.causality,
                                variability=self.variability, description=description, unit=unit,
                                start=start, min=self.min, max=self.max, min_exclusive=self.min_exclusive,
                                max_exclusive=self.max_exclusive, depends_on=self.depends_on,
                                derivative_of=self.derivative_of, nominal=self.nominal,
                                event_indicator=self.event_indicator))
        return out


@dataclass
class Internal:
    """One internal state value, or an array of them with dims (serialized with the FMU state, not exposed in
    modelDescription.xml)."""

    name: str
    start: float
    description: str
    dims: tuple[int, ...] = ()

    @property
    def size(self) -> int:
        """Number of values (1 for a scalar)."""
        return math.prod(self.dims) if self.dims else 1


def _indices(dims: tuple[int, ...]) -> list[tuple[int, ...]]:
    """Every index tuple of an array of the given shape, row-major."""
    out: list[tuple[int, ...]] = [()]
    for d in dims:
        out = [idx + (i,) for idx in out for i in range(d)]
    return out


@dataclass
class Model:
    """A parsed model.toml."""

    path: Path
    identifier: str
    description: str
    version: str
    author: str
    sources: list[str]
    default_experiment: dict[str, float]
    units: dict[str, dict[str, int]]
    variables: list[Variable]
    internals: list[Internal]
    sizes: dict[str, int] = field(default_factory=dict)
    interfaces: tuple[str, ...] = ("cs",)

    @property
    def model_exchange(self) -> bool:
        """True if the FMU provides Model Exchange beside Co-Simulation."""
        return "me" in self.interfaces

    def derivatives(self) -> list[Variable]:
        """The state derivatives (scalars with derivative_of), in declaration order: the order of the states."""
        return [v for v in self.scalars() if v.derivative_of is not None]

    def states(self) -> list[Variable]:
        """The continuous states, in the order of their derivatives."""
        by_name = {v.name: v for v in self.scalars()}
        return [by_name[d.derivative_of] for d in self.derivatives()]

    def event_indicators(self) -> list[Variable]:
        """The event indicators (locals with event_indicator = true), in declaration order."""
        return [v for v in self.scalars() if v.event_indicator]

    def scalars(self) -> list[Variable]:
        """Every variable as FMI 2.0 scalars (arrays flattened), in declaration order."""
        return [e for v in self.variables for e in v.elements()]

    def by_type(self, type_name: str) -> list[Variable]:
        """Scalar variables of one type, in declaration order (their index in the C arrays)."""
        return [v for v in self.scalars() if v.type == type_name]


def _require(condition: bool, path: Path, where: str, message: str) -> None:
    if not condition:
        raise ModelDefinitionError(f"{path}: {where}: {message}")


def _resolve_dims(raw: object, sizes: dict[str, int], path: Path, where: str) -> tuple[int, ...]:
    _require(isinstance(raw, list) and 1 <= len(raw) <= 2, path, where, "dims must be a list of one or two sizes")
    dims = []
    for d in raw:
        if isinstance(d, str):
            _require(d in sizes, path, where, f"size '{d}' is not given (sizes: {sorted(sizes) or 'none'})")
            d = sizes[d]
        _require(isinstance(d, int) and not isinstance(d, bool) and d >= 1, path, where, f"size {d!r} must be >= 1")
        dims.append(d)
    return tuple(dims)


def _flatten_start(value: object, dims: tuple[int, ...], path: Path, where: str) -> list[float] | None:
    """An array's start as a row-major list, or None when it is one scalar for every element."""
    if not isinstance(value, list):
        return None
    rows = value if len(dims) == 2 else [value]
    shape_ok = len(rows) == (dims[0] if len(dims) == 2 else 1) and all(
        isinstance(r, list) and len(r) == dims[-1] for r in rows)
    _require(shape_ok, path, where, f"start must be a scalar or a nested list of shape {list(dims)}")
    flat = [x for r in rows for x in r]
    _require(all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in flat),
             path, where, "start elements must be finite numbers")
    return [float(x) for x in flat]


def load_model(path: Path, sizes: dict[str, int] | None = None, overrides: dict | None = None) -> Model:
    """Parse and check a model.toml; raise ModelDefinitionError naming the file and field on any problem.

    sizes gives the symbolic array sizes used by dims; overrides may replace "identifier", "description", in
    "starts", the start of any variable by name (a scalar or a nested list of its shape) and, in "elements", the
    units and descriptions of an array's elements (see the module docstring)."""
    sizes = dict(sizes or {})
    overrides = dict(overrides or {})
    start_overrides = dict(overrides.get("starts", {}))
    element_overrides = dict(overrides.get("elements", {}))
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ModelDefinitionError(f"{path}: cannot read: {exc}") from exc
    meta = raw.get("model", {})
    for key in ("identifier", "description", "version", "sources", "default_experiment"):
        _require(key in meta, path, "[model]", f"missing '{key}'")
    glue = sorted(set(meta["sources"]) & {f for files in GLUE_SOURCES.values() for f in files})
    _require(not glue, path, "[model] sources", f"lists {glue}: name the model's own C files (and shared helpers "
             "such as linalg.c); the FMI glue of each FMI version is added by the build")
    units = dict(raw.get("units", {}))
    variables: list[Variable] = []
    names: set[str] = set()
    vrs: set[int] = set()
    next_vr = 0
    for i, entry in enumerate(raw.get("variable", [])):
        where = f"variable #{i + 1} ({entry.get('name', '?')})"
        for key in ("name", "type", "causality", "description"):
            _require(key in entry, path, where, f"missing '{key}'")
        causality = entry["causality"]
        _require(causality in CAUSALITIES, path, where, f"causality '{causality}' not one of {CAUSALITIES}")
        _require(entry["type"] in TYPES, path, where, f"type '{entry['type']}' not one of {TYPES}")
        default_variability = ("fixed" if causality == "calculatedParameter" else
                               "continuous" if entry["type"] == "Real" else "discrete")
        variability = entry.get("variability", default_variability)
        _require(variability in VARIABILITIES, path, where, f"variability '{variability}' not one of {VARIABILITIES}")
        _require(entry["name"] not in names, path, where, "duplicate name")
        dims = _resolve_dims(entry["dims"], sizes, path, where) if "dims" in entry else ()
        size = math.prod(dims) if dims else 1
        vr = int(entry.get("vr", next_vr))
        _require(vr >= 0 and not vrs & set(range(vr, vr + size)), path, where, f"duplicate or negative vr {vr}")
        if causality in ("output", "calculatedParameter", "local"):
            _require("start" not in entry, path, where, "outputs, locals and calculated parameters take no start value")
        else:
            _require("start" in entry, path, where, "parameters and inputs need a start value")
        if causality == "output":
            _require("depends_on" in entry, path, where, "outputs must list depends_on (the inputs they feed through)")
        unit = entry.get("unit")
        _require(unit is None or unit in units, path, where, f"unit '{unit}' is not defined in [units]")
        start = start_overrides.pop(entry["name"], entry.get("start"))
        starts = _flatten_start(start, dims, path, where) if dims else None
        _require(starts is not None or not isinstance(start, list), path, where, "a scalar takes a scalar start")
        if starts is not None:
            start = starts[0]
        var = Variable(
            name=entry["name"], vr=vr, type=entry["type"], causality=causality,
            variability=variability, description=entry["description"], unit=unit, start=start,
            min=entry.get("min"), max=entry.get("max"), min_exclusive=bool(entry.get("min_exclusive", False)),
            max_exclusive=bool(entry.get("max_exclusive", False)), depends_on=list(entry.get("depends_on", [])),
            dims=dims, starts=starts, derivative_of=entry.get("derivative_of"), nominal=entry.get("nominal"),
            event_indicator=bool(entry.get("event_indicator", False)),
        )
        _require(not (dims and (var.derivative_of or var.nominal is not None or var.event_indicator)), path, where,
                 "an array variable cannot be a state derivative, have a nominal or be an event indicator")
        _require(not var.event_indicator or causality == "local", path, where, "an event indicator must be a local")
        _require(var.nominal is None or (isinstance(var.nominal, (int, float)) and var.nominal > 0), path, where,
                 "nominal must be a number > 0")
        if var.name in element_overrides:
            _elements(var, element_overrides.pop(var.name), units, path, where)
        for element in var.elements():
            if element.start is not None:
                what = f"{where} {element.name}"
                _require(math.isfinite(element.start), path, what, "start must be finite")
                _require(var.min is None or element.start >= var.min, path, what, "start below min")
                _require(var.max is None or element.start <= var.max, path, what, "start above max")
                _require(not var.min_exclusive or element.start != var.min, path, what, "start at the exclusive min")
                _require(not var.max_exclusive or element.start != var.max, path, what, "start at the exclusive max")
        names.add(var.name)
        vrs.update(range(vr, vr + size))
        next_vr = max(next_vr, vr + size)
        variables.append(var)
    _require(not start_overrides, path, "overrides", f"no variables named {sorted(start_overrides)}")
    interfaces = tuple(meta.get("interfaces", ["cs"]))
    _require("cs" in interfaces and set(interfaces) <= set(INTERFACES), path, "[model] interfaces",
             f"{list(interfaces)} must contain 'cs' and only {INTERFACES}")
    by_name = {v.name: v for v in variables}
    states = set()
    for var in variables:
        if var.derivative_of is None:
            continue
        where = f"variable {var.name}"
        state = by_name.get(var.derivative_of)
        _require("me" in interfaces, path, where, "derivative_of needs interfaces = [\"cs\", \"me\"]")
        _require(var.type == "Real" and var.causality in ("output", "local"), path, where,
                 "a state derivative must be a Real output or local")
        _require(state is not None and state.type == "Real" and state.causality in ("output", "local")
                 and not state.dims, path, where, f"derivative_of '{var.derivative_of}' is not a scalar Real output"
                 " or local")
        _require(state.name not in states, path, where, f"'{state.name}' has two derivatives")
        _require(state.nominal is not None, path, f"variable {state.name}", "a continuous state needs a nominal")
        states.add(state.name)
    _require("me" not in interfaces or states, path, "[model] interfaces", "Model Exchange needs a state "
             "(a variable with derivative_of)")
    _require(not any(v.event_indicator for v in variables) or "me" in interfaces, path, "[model] interfaces",
             "event indicators need interfaces = [\"cs\", \"me\"]")
    _require(not element_overrides, path, "overrides", f"no variables named {sorted(element_overrides)}")
    inputs = {v.name for v in variables if v.causality == "input"}
    for var in variables:
        for dep in var.depends_on:
            _require(dep in inputs or dep in states, path, f"variable {var.name}",
                     f"depends_on '{dep}' is not an input or a continuous state")
    internals = []
    for e in raw.get("internal", []):
        where = f"internal {e.get('name', '?')}"
        dims = _resolve_dims(e["dims"], sizes, path, where) if "dims" in e else ()
        internals.append(Internal(name=e["name"], start=float(e["start"]), description=e.get("description", ""),
                                  dims=dims))
    return Model(
        path=path, identifier=overrides.get("identifier", meta["identifier"]),
        description=overrides.get("description", meta["description"]), version=meta["version"],
        author=meta.get("author", ""), sources=list(meta["sources"]),
        default_experiment=dict(meta["default_experiment"]), units=units, variables=variables, internals=internals,
        sizes=sizes, interfaces=interfaces,
    )


def _elements(var: Variable, given: dict, units: dict[str, dict[str, int]], path: Path, where: str) -> None:
    """Apply overrides["elements"][var.name] to an array variable: per-element units and descriptions (a unit new
    to [units] is declared by name alone), the array's unit when all elements share one, its description."""
    _require(bool(var.dims), path, where, "per-element units and descriptions need an array variable")
    _require(set(given) <= {"units", "descriptions", "description"}, path, where,
             f"element overrides take units, descriptions, description, not {sorted(set(given))}")
    element_units = given.get("units")
    if element_units is not None:
        _require(len(element_units) == var.size, path, where, f"{len(element_units)} units for {var.size} elements")
        var.element_units = [u or None for u in element_units]
        for unit in var.element_units:
            if unit is not None:
                units.setdefault(unit, {})
        var.unit = var.element_units[0] if len(set(var.element_units)) == 1 else None
    descriptions = given.get("descriptions")
    if descriptions is not None:
        _require(len(descriptions) == var.size, path, where, f"{len(descriptions)} descriptions for {var.size} "
                 "elements")
        var.element_descriptions = list(descriptions)
    var.description = given.get("description", var.description)


def _fmt(value: float | int) -> str:
    return repr(int(value)) if isinstance(value, int) else repr(float(value))


def _value_attributes(var: Variable, starts: list[float | int | None]) -> list[str]:
    """unit, start (one value, or an FMI 3.0 array's values row-major), min and max, where the variable has them."""
    attrs = [f"unit={quoteattr(var.unit)}"] if var.unit else []
    if var.start is not None:
        attrs.append(f'start="{" ".join(_fmt(v) for v in starts)}"')
    attrs += [f'{key}="{_fmt(value)}"' for key, value in (("min", var.min), ("max", var.max)) if value is not None]
    if var.nominal is not None:
        attrs.append(f'nominal="{_fmt(float(var.nominal))}"')
    return attrs


def render_model_description(model: Model, guid: str) -> str:
    """The FMI 2.0 modelDescription.xml of a model, with the given GUID."""
    lines = [
        *_xml_head(),
        f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model.identifier)} guid="{guid}"',
        f"  description={quoteattr(model.description)}",
        f'  author={quoteattr(model.author)} version={quoteattr(model.version)} generationTool="build_fmu.py"',
        f'  variableNamingConvention="{"structured" if any(v.dims for v in model.variables) else "flat"}"'
        f' numberOfEventIndicators="{len(model.event_indicators())}">',
        *_model_exchange_fmi2(model),
        f'  <CoSimulation modelIdentifier="{model.identifier}" canHandleVariableCommunicationStepSize="true"',
        '    canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"',
        '    canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false">',
        "    <SourceFiles>",
        *[f'      <File name="{src}"/>' for src in source_files(model, 2)],
        "    </SourceFiles>",
        "  </CoSimulation>",
        *_unit_definitions(model),
        *_log_categories(),
        _default_experiment(model),
        "  <ModelVariables>",
    ]
    index: dict[str, list[int]] = {}
    scalars = model.scalars()
    position = 0
    for var in model.variables:
        index[var.name] = list(range(position + 1, position + var.size + 1))
        position += var.size
    for i, var in enumerate(scalars, start=1):
        attrs = (f"name={quoteattr(var.name)} valueReference=\"{var.vr}\" "
                 f"description={quoteattr(var.description)} causality=\"{var.causality}\" "
                 f"variability=\"{var.variability}\"")
        type_attrs = _value_attributes(var, [var.start])
        if var.derivative_of is not None:
            type_attrs.append(f'derivative="{index[var.derivative_of][0]}"')
        lines.append(f"    <!-- {i} --><ScalarVariable {attrs}>")
        lines.append(f"      <{var.type} {' '.join(type_attrs)}/>".replace(" />", "/>"))
        lines.append("    </ScalarVariable>")
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    outputs = [v for v in model.variables if v.causality == "output"]
    for var in outputs:
        deps = " ".join(str(i) for d in var.depends_on for i in index[d])
        lines += [f'      <Unknown index="{i}" dependencies="{deps}"/>' for i in index[var.name]]
    lines.append("    </Outputs>")
    if model.model_exchange:
        lines.append("    <Derivatives>")
        for var in model.derivatives():
            deps = " ".join(str(i) for d in var.depends_on for i in index[d])
            lines.append(f'      <Unknown index="{index[var.name][0]}" dependencies="{deps}"/>')
        lines.append("    </Derivatives>")
    lines.append("    <InitialUnknowns>")
    initial = sorted(i for v in model.variables
                     if v.causality in ("output", "calculatedParameter") or v.derivative_of is not None
                     for i in index[v.name])
    lines += [f'      <Unknown index="{i}"/>' for i in initial]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _model_exchange_fmi2(model: Model) -> list[str]:
    """The FMI 2.0 <ModelExchange> element of a model that provides it (none otherwise)."""
    if not model.model_exchange:
        return []
    return [
        f'  <ModelExchange modelIdentifier="{model.identifier}" completedIntegratorStepNotNeeded="true"',
        '    canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false">',
        "    <SourceFiles>",
        *[f'      <File name="{src}"/>' for src in source_files(model, 2)],
        "    </SourceFiles>",
        "  </ModelExchange>",
    ]


def source_files(model: Model, fmi_version: int) -> list[str]:
    """The C files an FMU of the given FMI version is compiled from: the shared FMI layer, then the model's own."""
    return [*GLUE_SOURCES[fmi_version], *model.sources]


def _xml_head() -> list[str]:
    return ['<?xml version="1.0" encoding="UTF-8"?>', "<!-- Generated by build_fmu.py from model.toml: do not edit. -->"]


def _unit_definitions(model: Model) -> list[str]:
    if not model.units:  # the schema requires at least one Unit inside UnitDefinitions
        return []
    lines = ["  <UnitDefinitions>"]
    for name, exponents in model.units.items():
        if not exponents:  # a unit known by name only (a design file's free-text unit)
            lines.append(f"    <Unit name={quoteattr(name)}/>")
            continue
        attrs = " ".join(f'{k}="{v}"' for k, v in exponents.items())
        lines.append(f"    <Unit name={quoteattr(name)}><BaseUnit {attrs}/></Unit>")
    return [*lines, "  </UnitDefinitions>"]


def _log_categories() -> list[str]:
    return ["  <LogCategories>", *[f"    <Category name=\"{n}\" description=\"{d}\"/>" for n, d in LOG_CATEGORIES],
            "  </LogCategories>"]


def _default_experiment(model: Model) -> str:
    de = model.default_experiment
    return f'  <DefaultExperiment startTime="{de["start"]!r}" stopTime="{de["stop"]!r}" stepSize="{de["step"]!r}"/>'


def fmi3_time_vr(model: Model) -> int:
    """The value reference of the FMI 3.0 independent variable 'time': 0 when free, else one above the largest."""
    vrs = {v.vr for v in model.scalars()}
    return 0 if 0 not in vrs else max(vrs) + 1


def render_model_description_fmi3(model: Model, guid: str) -> str:
    """The FMI 3.0 Co-Simulation modelDescription.xml of a model: the same variables, names, value references,
    units, bounds and start values as the FMI 2.0 one (Real -> Float64, Integer -> Int32; an array variable of
    model.toml, which FMI 2.0 sees as the scalars name[i] / name[i,k], is one FMI 3.0 array variable with
    <Dimension> elements and its start values row-major, addressed by the value reference of its first element),
    plus the independent variable 'time'. instantiationToken is the FMI 2.0 GUID: both versions share
    one C variable table and one FMU-state format. No event mode, no early return, no intermediate update, no
    output derivatives (maxOutputDerivativeOrder = 0), variable communication step size."""
    time_unit = ' unit="s"' if "s" in model.units else ""
    lines = [
        *_xml_head(),
        f'<fmiModelDescription fmiVersion="3.0" modelName={quoteattr(model.identifier)} instantiationToken="{guid}"',
        f"  description={quoteattr(model.description)}",
        f'  author={quoteattr(model.author)} version={quoteattr(model.version)} generationTool="build_fmu.py"',
        '  variableNamingConvention="flat">',
        *([f'  <ModelExchange modelIdentifier="{model.identifier}" canGetAndSetFMUState="true"'
           ' canSerializeFMUState="true"',
           '    providesDirectionalDerivatives="false" providesAdjointDerivatives="false"'
           ' needsCompletedIntegratorStep="false"/>'] if model.model_exchange else []),
        f'  <CoSimulation modelIdentifier="{model.identifier}" canHandleVariableCommunicationStepSize="true"',
        '    canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false"',
        '    providesAdjointDerivatives="false" providesPerElementDependencies="false" maxOutputDerivativeOrder="0"',
        '    providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false"',
        '    canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"',
        '    recommendedIntermediateInputSmoothness="0"/>',
        *_unit_definitions(model),
        *_log_categories(),
        _default_experiment(model),
        "  <ModelVariables>",
        f'    <Float64 name="time" valueReference="{fmi3_time_vr(model)}" causality="independent"'
        f' variability="continuous" description="Simulation time"{time_unit}/>',
    ]
    vr_of = {v.name: v.vr for v in model.variables}
    for var in model.variables:
        attrs = [f"name={quoteattr(var.name)}", f'valueReference="{var.vr}"',
                 f"description={quoteattr(var.description)}", f'causality="{var.causality}"',
                 f'variability="{var.variability}"', *_value_attributes(var, [e.start for e in var.elements()])]
        if var.derivative_of is not None:
            attrs.append(f'derivative="{vr_of[var.derivative_of]}"')
        tag = FMI3_TYPES[var.type]
        if var.dims:
            lines.append(f"    <{tag} {' '.join(attrs)}>")
            lines += [f'      <Dimension start="{n}"/>' for n in var.dims]
            lines.append(f"    </{tag}>")
        else:
            lines.append(f"    <{tag} {' '.join(attrs)}/>")
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    for var in (v for v in model.variables if v.causality == "output"):
        deps = " ".join(str(vr_of[d]) for d in var.depends_on)
        lines.append(f'    <Output valueReference="{var.vr}" dependencies="{deps}"/>')
    for var in model.derivatives():
        deps = " ".join(str(vr_of[d]) for d in var.depends_on)
        lines.append(f'    <ContinuousStateDerivative valueReference="{var.vr}" dependencies="{deps}"/>')
    for var in (v for v in model.variables
                if v.causality in ("output", "calculatedParameter") or v.derivative_of is not None):
        lines.append(f'    <InitialUnknown valueReference="{var.vr}"/>')
    for var in model.event_indicators():
        lines.append(f'    <EventIndicator valueReference="{var.vr}"/>')
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def render_build_description(model: Model, fmi_version: int) -> str:
    """sources/buildDescription.xml (the FMI 3.0 format, also shipped in the FMI 2.0 source FMU): one C99 build
    configuration of the FMU's sources, all in sources/ next to their headers."""
    lines = [
        *_xml_head(),
        '<fmiBuildDescription fmiVersion="3.0">',
        f'  <BuildConfiguration modelIdentifier="{model.identifier}"'
        f' description="FMI {fmi_version}.0 {"Co-Simulation and Model Exchange" if model.model_exchange else "Co-Simulation"} library: compile the C99 sources into one shared library'
        ' and link the C math library (libm) where it is separate">',
        '    <SourceFileSet language="C99">',
        *[f'      <SourceFile name="{src}"/>' for src in source_files(model, fmi_version)],
        "    </SourceFileSet>",
        "  </BuildConfiguration>",
        "</fmiBuildDescription>",
        "",
    ]
    return "\n".join(lines)


def model_guid(model: Model) -> str:
    """A GUID derived from the content of the model description (rendered with a placeholder GUID)."""
    digest = hashlib.sha256(render_model_description(model, GUID_PLACEHOLDER).encode()).digest()
    return "{" + str(uuid.UUID(bytes=digest[:16], version=5)) + "}"


def _comment(text: str) -> str:
    """Text that is safe inside a C block comment."""
    return text.replace("*/", "* /")


def _c_double(value: float) -> str:
    text = repr(float(value))
    return text if any(c in text for c in ".en") else text + ".0"


def fmi3_counts(model: Model) -> list[int]:
    """For each scalar of model.scalars() (the C table order): how many consecutive scalars its value reference
    addresses in FMI 3.0 -- 1 for a scalar variable; an array variable's first element addresses all its elements
    (the FMI 3.0 array), the others are FMI 2.0 value references only (0)."""
    return [n for v in model.variables for n in [v.size] + [0] * (v.size - 1)]


def render_c_header(model: Model, guid: str) -> str:
    """model_vars.h: index enums, counts and the value-reference table used by fmu_glue.c."""
    reals, ints = model.by_type("Real"), model.by_type("Integer")
    scalars = model.scalars()
    max_vr = max(v.vr for v in scalars)
    causality = {"parameter": "CAUS_PARAMETER", "calculatedParameter": "CAUS_CALCULATED_PARAMETER",
                 "input": "CAUS_INPUT", "output": "CAUS_OUTPUT", "local": "CAUS_LOCAL"}
    real_base = {v.name: reals.index(v.elements()[0]) for v in model.variables if v.type == "Real"}
    int_base = {v.name: ints.index(v.elements()[0]) for v in model.variables if v.type == "Integer"}
    internal_base, offset = {}, 0
    for item in model.internals:
        internal_base[item.name] = offset
        offset += item.size
    variability = {"fixed": "VAR_FIXED", "tunable": "VAR_TUNABLE", "continuous": "VAR_CONTINUOUS",
                   "discrete": "VAR_DISCRETE"}
    out = [
        "/* Generated by build_fmu.py from model.toml: do not edit. */",
        "#ifndef MODEL_VARS_H",
        "#define MODEL_VARS_H",
        "",
        f'#define MODEL_IDENTIFIER "{model.identifier}"',
        f'#define MODEL_GUID "{guid}"',
        f"#define N_REAL {len(reals)}u",
        f"#define N_INTEGER {len(ints)}u",
        f"#define N_INTERNAL {offset}u",
        f"#define N_VARIABLES {len(scalars)}u",
        f"#define MODEL_MAX_VR {max_vr}u",
        f"#define MODEL_TIME_VR {fmi3_time_vr(model)}u /* FMI 3.0 only: the independent variable */",
        f"#define MODEL_HAS_ME {int(model.model_exchange)} /* Model Exchange beside Co-Simulation */",
        f"#define N_CONTINUOUS_STATES {len(model.states())}u /* continuous states (Model Exchange) */",
        f"#define N_EVENT_INDICATORS {len(model.event_indicators())}u",
        *[f"#define DIM_{name} {size} /* array size '{name}' */" for name, size in sorted(model.sizes.items())],
        "",
        "/* indices into ModelData.real (of the first element, for an array: element k is at R_<name> + k) */",
        "enum {",
        *[f"    R_{v.name} = {real_base[v.name]}, /* vr {v.vr}{' x' + str(v.size) if v.dims else ''}: "
          f"{_comment(v.description[:60])} */" for v in model.variables if v.type == "Real"],
        "    R_COUNT_",
        "};",
        "/* indices into ModelData.integer */",
        "enum {",
        *[f"    I_{v.name} = {int_base[v.name]}, /* vr {v.vr} */" for v in model.variables if v.type == "Integer"],
        "    I_COUNT_",
        "};",
        "/* indices into ModelData.internal */",
        "enum {",
        *[f"    S_{s.name} = {internal_base[s.name]}, /* {'[' + str(s.size) + '] ' if s.dims else ''}"
          f"{_comment(s.description[:70])} */"
          for s in model.internals],
        "    S_COUNT_",
        "};",
        "",
        "#ifdef MODEL_VARS_DEFINE_TABLES",
        "static const VarInfo MODEL_VARIABLES[N_VARIABLES] = {",
    ]
    position = {v.name: i for i, v in enumerate(scalars)}
    for v in scalars:
        array_index = (reals if v.type == "Real" else ints).index(v)
        start = 0.0 if v.start is None else v.start
        out.append(
            f'    {{"{v.name}", {v.vr}u, {"VT_REAL" if v.type == "Real" else "VT_INTEGER"}, {causality[v.causality]}, '
            f"{variability[v.variability]}, {array_index}u, {_c_double(start)}, {int(v.min is not None)}, "
            f"{int(v.max is not None)}, {_c_double(v.min or 0.0)}, {_c_double(v.max or 0.0)}, "
            f"{int(v.min_exclusive)}, {int(v.max_exclusive)}}},"
        )
    out.append("};")
    vr_map = [-1] * (max_vr + 1)
    for v in scalars:
        vr_map[v.vr] = position[v.name]
    out.append("static const int MODEL_VR_TO_VAR[MODEL_MAX_VR + 1] = {" + ", ".join(map(str, vr_map)) + "};")
    out.append("/* entries of MODEL_VARIABLES one FMI 3.0 value reference addresses (0: not an FMI 3.0 reference) */")
    out.append("static const size_t MODEL_FMI3_COUNT[N_VARIABLES] = {"
               + ", ".join(f"{n}u" for n in fmi3_counts(model)) + "};")
    outputs = [str(position[v.name]) for v in scalars if v.causality in ("output", "local") and v.type == "Real"]
    out.append(f"#define N_REAL_OUTPUTS {len(outputs)}u")
    out.append(f"static const int MODEL_REAL_OUTPUTS[{max(1, len(outputs))}] = {{{', '.join(outputs) or '0'}}};")
    starts = ", ".join(_c_double(s.start) for s in model.internals for _ in range(s.size)) or "0.0"
    derivatives, states, indicators = model.derivatives(), model.states(), model.event_indicators()

    def real_indices(variables: list[Variable]) -> str:
        return ", ".join(f"{reals.index(v)}u" for v in variables) or "0u"

    out += [
        f"static const double MODEL_INTERNAL_START[{max(1, offset)}] = {{{starts}}};",
        "/* Model Exchange: the continuous states, their derivatives and the event indicators (ModelData.real indices),"
        " the states' nominals */",
        f"static const size_t MODEL_STATE_INDEX[{max(1, len(states))}] = {{{real_indices(states)}}};",
        f"static const size_t MODEL_DERIVATIVE_INDEX[{max(1, len(states))}] = {{{real_indices(derivatives)}}};",
        f"static const size_t MODEL_EVENT_INDICATOR_INDEX[{max(1, len(indicators))}] = "
        f"{{{real_indices(indicators)}}};",
        f"static const double MODEL_STATE_NOMINAL[{max(1, len(states))}] = "
        f"{{{', '.join(_c_double(v.nominal) for v in states) or '1.0'}}};",
        "#endif",
        "",
        "#endif",
        "",
    ]
    return "\n".join(out)
