"""FMI 2.0 element names for the array variables of an FMI 3.0 Co-Simulation FMU.

The harness addresses every variable by its FMI 2.0 name: a scalar by its name, an element of an array by the
structured name FMI 2.0 gives it (`x[2]`, `A[1,3]`: 1-based indices, row-major, as fmu_src/codegen.py flattens an
array). FMI 3.0 has one variable per array: one value reference, nValues = its element count, the values row-major.
This module derives from an FMI 3.0 model description alone

* the element table: FMI 2.0 name -> Element(the FMI 3.0 variable, row-major offset, key), where the key an element
  is addressed by is the variable's value reference + the offset (for the FMUs of codegen.py exactly the FMI 2.0
  value reference of the element; a model description whose arrays overlap other value references that way is
  refused with one InputError);
* the outputs and their direct dependencies in FMI 2.0 names (an element of an array output depends on every element
  of each array it depends on: the FMUs say providesPerElementDependencies="false");

and ArrayAccess turns calls addressed by element keys into whole-array FMI 3.0 calls: a get reads every array
touched and picks the elements; a set writes every array touched whole, the elements it does not give taken from a
shadow of the values the harness last wrote (read-modify-write; the shadow holds the start values after
instantiation and reset -- an FMI 3.0 get is not allowed before initialization -- and is updated only by sets the FMU
accepted; an FMU changes no input or parameter by itself).
"""
from __future__ import annotations

import ctypes
import itertools
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from harness.errors import InputError

__all__ = ["Element", "ArrayAccess", "element_table", "has_arrays", "scalar_outputs", "scalar_variables"]

#: FMI 3.0 status codes at or above this value are failures (fmi3Discard, fmi3Error, fmi3Fatal).
FIRST_FAILING_STATUS = 2
#: ctypes type of one value per FMI 3.0 variable type the harness sets and gets.
CTYPES = {"Float64": ctypes.c_double, "Int32": ctypes.c_int32}
DOUBLE = ctypes.sizeof(ctypes.c_double)


@dataclass(frozen=True)
class Element:
    """One scalar of an FMI 3.0 model description: a scalar variable (offset 0, size 1) or one element of an
    array variable of `size` elements at row-major `offset`; `key` = valueReference + offset."""

    name: str
    variable: Any
    offset: int
    size: int

    @property
    def key(self) -> int:
        """The integer the harness addresses this element by: the array's value reference + the offset."""
        return self.variable.valueReference + self.offset


def _fmi_major(description: Any) -> int:
    """3 for an FMI 3.0 description; 2 otherwise (also for a description-like object without fmiVersion)."""
    return 3 if str(getattr(description, "fmiVersion", "2.0")).startswith("3") else 2


def _shape(variable: Any, by_vr: Mapping[int, Any], label: str) -> tuple[int, ...]:
    """The sizes of an FMI 3.0 variable's <Dimension> elements: each a start, or the start of the structural
    parameter its valueReference names. () for a scalar."""
    sizes = []
    for dimension in getattr(variable, "dimensions", None) or []:
        text = dimension.start
        if text is None:
            parameter = by_vr.get(dimension.valueReference)
            text = getattr(parameter, "start", None)
        try:
            size = int(text)
        except (TypeError, ValueError):
            raise InputError(f"{label}: array {variable.name} has a <Dimension> without a usable size "
                             f"({text!r})") from None
        if size < 1:
            raise InputError(f"{label}: array {variable.name} has a <Dimension> of size {size}")
        sizes.append(size)
    return tuple(sizes)


def element_table(description: Any, label: str = "FMU") -> dict[str, Element]:
    """FMI 2.0 name -> Element for every scalar of the model description (for FMI 2.0: every variable, as it is).
    Array elements are named `name[i]` / `name[i,k]` (1-based, row-major). InputError (naming `label`) if an array's
    size is unusable or two elements would share a key."""
    variables = list(description.modelVariables)
    if _fmi_major(description) == 2:
        return {v.name: Element(v.name, v, 0, 1) for v in variables}
    by_vr = {v.valueReference: v for v in variables}
    table: dict[str, Element] = {}
    owner: dict[int, str] = {}
    for variable in variables:
        shape = _shape(variable, by_vr, label)
        size = 1
        for n in shape:
            size *= n
        names = [variable.name] if not shape else [
            f"{variable.name}[{','.join(map(str, index))}]"
            for index in itertools.product(*(range(1, n + 1) for n in shape))]
        for offset, name in enumerate(names):
            element = Element(name, variable, offset, size)
            if element.key in owner:
                raise InputError(f"{label}: element {name} (value reference {variable.valueReference} + {offset}) "
                                 f"would share the key {element.key} with {owner[element.key]}; the harness "
                                 "addresses array elements as value reference + offset")
            owner[element.key] = name
            table[name] = element
    return table


def has_arrays(table: Mapping[str, Element]) -> bool:
    """True if an element of the table belongs to an array variable."""
    return any(e.size > 1 or getattr(e.variable, "dimensions", None) for e in table.values())


def scalar_variables(description: Any, label: str = "FMU") -> dict[str, Any]:
    """FMI 2.0 name -> the variable (for an array element: its array variable, whose type, causality, variability
    and unit the element shares)."""
    return {name: e.variable for name, e in element_table(description, label).items()}


def scalar_outputs(description: Any) -> list[tuple[str, set[str] | None]]:
    """Every output of ModelStructure in FMI 2.0 names, with the FMI 2.0 names of the variables it depends on
    directly (None: no dependencies attribute, i.e. on every input)."""
    table = element_table(description) if _fmi_major(description) == 3 else None
    out: list[tuple[str, set[str] | None]] = []
    for unknown in description.outputs:
        deps = unknown.dependencies
        if table is None:
            out.append((unknown.variable.name, None if deps is None else {d.name for d in deps}))
            continue
        names = _names_of(table, [unknown.variable])
        depends = None if deps is None else set(_names_of(table, deps))
        out += [(name, depends) for name in names]
    return out


def _names_of(table: Mapping[str, Element], variables: Iterable[Any]) -> list[str]:
    """The FMI 2.0 names of the elements of the given variables, in table order."""
    wanted = {id(v) for v in variables}
    return [name for name, e in table.items() if id(e.variable) in wanted]


def start_values(element: Element) -> list[float]:
    """Every element's start value of the variable `element` belongs to (row-major); InputError if it has none."""
    variable = element.variable
    text = variable.start
    if text is None:
        raise InputError(f"{variable.name} has no start value")
    values = [float(v) for v in str(text).split()]
    if len(values) == 1 and element.size > 1:  # one start for every element
        values *= element.size
    if len(values) != element.size:
        raise InputError(f"{variable.name}: {len(values)} start values for {element.size} elements")
    return values


@dataclass
class _Array:
    """One FMI 3.0 variable touched through element keys, with its shadow (None if it has no start values)."""

    variable: Any
    size: int
    shadow: ctypes.Array | None


class ArrayAccess:
    """Whole-array FMI 3.0 gets and sets for calls addressed by element keys (see the module docstring), for one
    FMU instance."""

    def __init__(self, table: Mapping[str, Element]) -> None:
        self.table = dict(table)
        self._by_key = {e.key: e for e in self.table.values()}
        self._arrays: dict[int, _Array] = {}
        for element in self.table.values():
            variable = element.variable
            if variable.valueReference in self._arrays:
                continue
            ctype = CTYPES.get(variable.type)
            shadow = None
            if ctype is not None and variable.start is not None:
                shadow = (ctype * element.size)()
            self._arrays[variable.valueReference] = _Array(variable, element.size, shadow)
        self.reset()

    def reset(self) -> None:
        """Shadows back to the start values (the FMU's values after instantiation and fmi3Reset)."""
        for vr, array in self._arrays.items():
            if array.shadow is not None:
                first = self._by_key[vr]
                values = start_values(first)
                array.shadow[:] = [int(v) for v in values] if array.variable.type == "Int32" else values

    def start_value(self, name: str) -> float:
        """The declared start value of one element."""
        element = self.table[name]
        return start_values(element)[element.offset]

    def whole(self, name: str, value: float | int) -> tuple[int, list]:
        """(value reference, values) that set element `name` to `value` and every other element of its array to
        its shadow value. An array without start values (an output, a calculated parameter: not settable) is
        completed with NaN, which the FMU refuses, so that nothing unknown is ever written."""
        element = self.table[name]
        array = self._arrays[element.variable.valueReference]
        values = list(array.shadow) if array.shadow is not None else [float("nan")] * array.size
        values[element.offset] = value
        return element.variable.valueReference, values

    def written(self, vr: int, values: list) -> None:
        """Record values the FMU accepted for the array of value reference vr."""
        shadow = self._arrays[vr].shadow
        if shadow is not None:
            shadow[:] = values

    def _plan(self, keys: list[int]) -> tuple:
        """For element keys: (array value references, their count, a value buffer of all their elements, its
        length, [(buffer start, array shadow, byte count)], [(index in the call, position in the buffer)])."""
        arrays: dict[int, int] = {}  # array vr -> start in the buffer
        picks, total = [], 0
        for index, key in enumerate(keys):
            element = self._by_key.get(key)
            vr, offset, size = (element.variable.valueReference, element.offset, element.size) if element else (
                key, 0, 1)  # unknown: passed on for the FMU to name
            if vr not in arrays:
                arrays[vr], total = total, total + size
            picks.append((index, arrays[vr] + offset))
        vrs = (ctypes.c_uint * len(arrays))(*arrays)
        buffer = (ctypes.c_double * max(total, 1))()
        shadows = []
        for vr, start in arrays.items():
            array = self._arrays.get(vr)
            if array is not None and array.shadow is not None and array.variable.type == "Float64":
                shadows.append((start, array.shadow, array.size * DOUBLE))
        return vrs, ctypes.c_size_t(len(arrays)), buffer, ctypes.c_size_t(total), shadows, picks

    def _cached(self, plans: dict[tuple[bytes, int], tuple], keys: ctypes.Array, n: ctypes.c_size_t) -> tuple:
        """The plan of a call with these keys, made on the first call with them (the master passes the same key
        arrays at every communication point)."""
        token = (bytes(keys), n.value)
        plan = plans.get(token)
        if plan is None:
            plan = plans[token] = self._plan(list(keys[:n.value]))
        return plan

    def fast_get(self, entry: Callable[..., int]) -> Callable[..., int]:
        """fmi2GetReal(c, keys, n, values) through fmi3GetFloat64 of the arrays the keys touch."""
        plans: dict[tuple[bytes, int], tuple] = {}

        def get(c: Any, keys: ctypes.Array, n: ctypes.c_size_t, values: ctypes.Array) -> int:
            vrs, nvr, buffer, total, _, picks = self._cached(plans, keys, n)
            status = entry(c, vrs, nvr, buffer, total)
            if status < FIRST_FAILING_STATUS:
                for index, position in picks:
                    values[index] = buffer[position]
            return status

        return get

    def fast_set(self, entry: Callable[..., int]) -> Callable[..., int]:
        """fmi2SetReal(c, keys, n, values) through fmi3SetFloat64 of the arrays the keys touch, each written whole
        (the other elements from its shadow, which takes the written values when the FMU accepts them)."""
        plans: dict[tuple[bytes, int], tuple] = {}
        base = ctypes.addressof

        def set_(c: Any, keys: ctypes.Array, n: ctypes.c_size_t, values: ctypes.Array) -> int:
            vrs, nvr, buffer, total, shadows, picks = self._cached(plans, keys, n)
            at = base(buffer)
            for start, shadow, size in shadows:
                ctypes.memmove(at + DOUBLE * start, shadow, size)
            for index, position in picks:
                buffer[position] = values[index]
            status = entry(c, vrs, nvr, buffer, total)
            if status < FIRST_FAILING_STATUS:
                for start, shadow, size in shadows:
                    ctypes.memmove(shadow, at + DOUBLE * start, size)
            return status

        return set_
