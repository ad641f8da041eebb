"""The names and units of a design's signals ([plant] states, state_units, inputs, input_units of the design file),
for its FMUs' variables, the columns of a run's CSV and the labels of its figures.

Every signal of a design's loop is an array indexed by the states (i = 1..n) or by the inputs (j = 1..m):

- by state: x, x_ref, x0 in the state's unit; dx_ref, dx and w (x' = A x + B u + w, (1)) in the state's unit per
  second (RATE rule below);
- by input: u, u_eq, u_sw, u_fuzzy in the input's unit; s = C e (4) and phi = (CB)^T s (15) unit-less: s_j sums
  the errors of states of different units weighted by C, whose entries' units the design file does not state.

Units per second: "" stays unit-less, a unit without '/' gets "/s" ("rad" -> "rad/s"), any other is bracketed
("rad/s" -> "(rad/s)/s").

CSV columns: the element `base[k]` of the loop is written as `base[name]`, with the name of state or input k, when
the design file names them ([plant] states for the state-indexed signals, [plant] inputs for the input-indexed
ones), e.g. `x[theta]`, `x_ref[theta]`, `u[voltage]`, `s[voltage]`; a design that gives no names keeps `base[k]`
(`x[1]`). Names are letters, digits and _ and differ from one another, so no two columns can be equal.
"""
from __future__ import annotations

from harness.design.synthesis import Design

STATE_SIGNALS = ("x", "x_ref", "dx_ref", "w", "x0", "dx")
"""The loop's signals indexed by the states i = 1..n."""
INPUT_SIGNALS = ("u", "u_eq", "u_sw", "u_fuzzy", "s", "phi")
"""The loop's signals indexed by the inputs j = 1..m."""
RATES = frozenset({"dx_ref", "dx", "w"})
"""State-indexed signals in the state's unit per second."""
UNITLESS = frozenset({"s", "phi"})
"""Input-indexed signals declared unit-less (see the module docstring)."""


def per_second(unit: str) -> str:
    """The unit of the time derivative of a quantity in `unit` (the module docstring's rule)."""
    if not unit:
        return ""
    return f"{unit}/s" if "/" not in unit else f"({unit})/s"


def units(design: Design, base: str) -> list[str]:
    """The unit of each element of the loop signal `base` ("" = unit-less)."""
    if base in STATE_SIGNALS:
        return [per_second(u) if base in RATES else u for u in design.state_units]
    if base in INPUT_SIGNALS:
        return [""] * design.m if base in UNITLESS else list(design.input_units)
    raise KeyError(base)


def element_units(design: Design) -> dict[str, str]:
    """The unit of every element of the loop's signals by its FMI 2.0 name: {"x[1]": "rad", "u_eq[1]": "V", ...}."""
    return {f"{base}[{k}]": unit for base in STATE_SIGNALS + INPUT_SIGNALS
            for k, unit in enumerate(units(design, base), start=1)}


def names(design: Design, base: str) -> list[str]:
    """The name (state or input) each element of the loop signal `base` stands for."""
    if base in STATE_SIGNALS:
        return list(design.state_names)
    if base in INPUT_SIGNALS:
        return list(design.input_names)
    raise KeyError(base)


def _named(design: Design, base: str) -> bool:
    """Whether the design file names the elements of `base` (else the defaults x1.., u1.. stand in)."""
    plant = design.raw.plant
    return (plant.states if base in STATE_SIGNALS else plant.inputs) is not None


def label(name: str, unit: str) -> str:
    """`name [unit]`, or the name alone when unit-less."""
    return f"{name} [{unit}]" if unit else name


def element_overrides(design: Design, descriptions: dict[str, str]) -> dict[str, dict]:
    """The codegen overrides["elements"] of the design's FMU variables `descriptions` (base name -> the
    model.toml description): per element its unit and its description ending in `base[k]: name [unit]` (for s
    and phi: `s[k]: for input name`); the whole array's description listing every element."""
    out = {}
    for base, text in descriptions.items():
        element_units, element_names = units(design, base), names(design, base)
        parts = [label(n, u) if base not in UNITLESS else f"for input {n}"
                 for n, u in zip(element_names, element_units)]
        out[base] = {"units": element_units,
                     "descriptions": [f"{text}; {base}[{k}]: {p}" for k, p in enumerate(parts, start=1)],
                     "description": f"{text}; elements: {', '.join(parts)}"}
    return out


def column_names(design: Design, columns: list[str]) -> dict[str, str]:
    """CSV column name of each recorded column (`time`, `x[1]`, `u_eq[2]`, ...) by the module docstring's rule;
    columns that are not elements of a loop signal keep their name."""
    out = {}
    for column in columns:
        base, bracket, rest = column.partition("[")
        if bracket and rest.endswith("]") and rest[:-1].isdigit() and (base in STATE_SIGNALS or
                                                                        base in INPUT_SIGNALS):
            k = int(rest[:-1])
            out[column] = f"{base}[{names(design, base)[k - 1]}]" if _named(design, base) else column
        else:
            out[column] = column
    return out


def column_units(design: Design, columns: list[str]) -> dict[str, str]:
    """Unit of each recorded column (`time` in s; an element of a loop signal in its unit; others "")."""
    out = {}
    for column in columns:
        base, bracket, rest = column.partition("[")
        if column == "time":
            out[column] = "s"
        elif bracket and rest[:-1].isdigit() and (base in STATE_SIGNALS or base in INPUT_SIGNALS):
            out[column] = units(design, base)[int(rest[:-1]) - 1]
        else:
            out[column] = ""
    return out
