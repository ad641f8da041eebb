"""Loading a user's TOML file against a declared schema (pydantic models with unknown keys forbidden).

Every input file a user writes (scenario, design, parameter set) is declared as a pydantic model deriving from
`Strict`; `load_toml` parses the file and turns the first schema violation into one InputError line that names the
file, the table and the key, and for an unknown key the nearest valid name:

    designs/x.toml: [plant] unknown key 'AA' (did you mean 'A'?)
"""
from __future__ import annotations

import difflib
import inspect
import json
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from harness.errors import InputError

__all__ = ["Strict", "load_toml", "parse_data", "format_error", "describe_schema"]


class Strict(BaseModel):
    """Base of every schema table: unknown keys are errors, values are not coerced across types, models are frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


M = TypeVar("M", bound=BaseModel)


def _fields_at(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """The valid key names of the table at `loc` (a pydantic error location without its last element)."""
    current: Any = model
    by_name = False  # the previous key was a table of tables by name (dict[str, Model]): this part is a name
    for part in loc:
        if isinstance(part, int):
            continue
        if by_name:
            by_name = False
            continue
        fields = getattr(current, "model_fields", None)
        if not fields or part not in fields:
            return []
        current, by_name = _model_of(fields[part].annotation)
        if current is None:
            return []
    fields = getattr(current, "model_fields", None)
    return sorted(fields) if fields else []


def _table_name(loc: tuple[Any, ...]) -> str:
    parts = [str(p) if not isinstance(p, int) else str(p + 1) for p in loc]
    return "[" + ".".join(parts) + "]" if parts else "(top level)"


def _split(model: type[BaseModel], loc: tuple[Any, ...]) -> tuple[tuple[Any, ...], Any, tuple[int, ...]]:
    """Split an error location into (the table's path, the key in it, the element indices within the key's value)."""
    for i in range(len(loc) - 1, -1, -1):
        if isinstance(loc[i], str) and loc[i] not in _fields_at(model, loc[:i]) or isinstance(loc[i], str) and \
                not _fields_at(model, loc[:i + 1]):
            return loc[:i], loc[i], tuple(int(p) + 1 for p in loc[i + 1:] if isinstance(p, int))
    return (), "", ()


def format_error(source: str, model: type[BaseModel], error: ValidationError) -> str:
    """One line for the most telling error of a validation (an unknown key first, since a misspelt key usually also
    leaves a required one missing): `<source>: [table] key: what is wrong`."""
    errors = error.errors(include_url=False)
    first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    table, key, elements = _split(model, tuple(first["loc"]))
    if first["type"] == "extra_forbidden":
        valid = _fields_at(model, table)
        near = difflib.get_close_matches(str(key), valid, n=1, cutoff=0.5)
        hint = f" (did you mean '{near[0]}'?)" if near else (f" (valid: {', '.join(valid)})" if valid else "")
        return f"{source}: {_table_name(table)} unknown key '{key}'{hint}"
    if first["type"] == "missing":
        return f"{source}: {_table_name(table)} missing key '{key}'"
    message = first["msg"]
    if message.startswith("Value error, "):
        message = message[len("Value error, "):]
    loc = tuple(first["loc"])
    if not loc or _fields_at(model, loc):  # a check of a whole table (a model validator): name the table only
        return f"{source}: {message}" if not loc else f"{source}: {_table_name(loc)} {message}"
    shown = repr(first.get("input"))
    if len(shown) > 60:
        shown = shown[:57] + "..."
    where = f"{_table_name(table)} key '{key}'" if key else _table_name(table)
    if elements:
        where += " element " + "".join(f"[{i}]" for i in elements)
    return f"{source}: {where} = {shown}: {message}"


def parse_data(source: str, data: dict[str, Any], model: type[M]) -> M:
    """Validate already-parsed data against `model`; raise InputError (one line) naming source, table and key."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_error(source, model, exc)) from None


def load_toml(path: Path, model: type[M]) -> M:
    """Read a TOML file and validate it against `model`; raise InputError (one line) on any problem."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    return parse_data(str(path), data, model)


def _unwrap(annotation: Any) -> tuple[Any, list[Any], bool]:
    """(the annotation without Optional/Annotated, the constraint metadata found on the way, whether None is
    allowed)."""
    metadata: list[Any] = []
    optional = False
    while True:
        origin = typing.get_origin(annotation)
        if origin is typing.Annotated:
            args = typing.get_args(annotation)
            annotation, metadata = args[0], metadata + [m for a in args[1:] for m in getattr(a, "metadata", [a])]
        elif origin in (typing.Union, types.UnionType) and type(None) in typing.get_args(annotation):
            rest = [a for a in typing.get_args(annotation) if a is not type(None)]
            optional, annotation = True, rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]
        else:
            return annotation, metadata, optional


def _constraints(metadata: list[Any]) -> str:
    words = {"gt": ">", "ge": ">=", "lt": "<", "le": "<=", "min_length": "length >=", "max_length": "length <="}
    parts = [f"{words[name]} {getattr(m, name)}" for m in metadata for name in words if getattr(m, name, None)
             is not None]
    return ", ".join(parts)


def _type_text(annotation: Any, metadata: list[Any]) -> str:
    """A reader's description of a field's type: number, integer, text, true/false, one of ..., list of ...,
    table of ... by name."""
    annotation, more, _ = _unwrap(annotation)
    metadata = metadata + more
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        text = "one of " + ", ".join(f"`{v!r}`" if not isinstance(v, str) else f"`{v}`"
                                     for v in typing.get_args(annotation))
    elif origin is list:
        text = "list of " + _type_text(typing.get_args(annotation)[0], [])
    elif origin is dict:
        text = "table of " + _type_text(typing.get_args(annotation)[1], []) + " by name"
    else:
        text = {float: "number", int: "integer", str: "text", bool: "true/false"}.get(annotation, str(annotation))
        if annotation is float and not any(getattr(m, "allow_inf_nan", True) is False for m in metadata):
            text = "number"
    limits = _constraints(metadata)
    return f"{text} ({limits})" if limits else text


def _model_of(annotation: Any) -> tuple[type[BaseModel] | None, bool]:
    """(the schema table a field holds, whether it is a table of such tables by name)."""
    annotation, _, _ = _unwrap(annotation)
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation, False
    if typing.get_origin(annotation) is dict:
        value, _, _ = _unwrap(typing.get_args(annotation)[1])
        if isinstance(value, type) and issubclass(value, BaseModel):
            return value, True
    if typing.get_origin(annotation) is list:  # an array of tables ([[component]]): the index is skipped
        value, _, _ = _unwrap(typing.get_args(annotation)[0])
        if isinstance(value, type) and issubclass(value, BaseModel):
            return value, False
    return None, False


def _doc(cls: type) -> str:
    return inspect.cleandoc(cls.__doc__ or "").replace("\n", " ")


def describe_schema(model: type[BaseModel], title: str) -> str:
    """A Markdown description of a schema, generated from the models: one section per TOML table with its keys,
    their types and limits, whether required (else the default), and the field descriptions."""
    lines = [f"# {title}", "", _doc(model), ""]

    def table(name: str, cls: type[BaseModel]) -> None:
        rows, nested = [], []
        for key, info in cls.model_fields.items():
            sub, by_name = _model_of(info.annotation)
            if sub is not None:
                nested.append((f"{name}.{key}" + (".NAME" if by_name else ""), sub, info))
                continue
            required = "yes" if info.is_required() else (
                "no" if info.default is None else f"no (default `{json.dumps(info.default)}`)"
                if not callable(info.default_factory) else "no")
            meaning = (info.description or "").replace("|", "\\|")
            type_text = _type_text(info.annotation, list(info.metadata)).replace("|", "\\|")
            rows.append(f"| `{key}` | {type_text} | {required} | {meaning} |")
        if rows:
            header = f"## `[{name}]`" if name else "## Top-level keys"
            lines.extend([header, "", *([_doc(cls), ""] if name else []), "| key | type | required | meaning |",
                          "| --- | --- | --- | --- |", *rows, ""])
        for sub_name, sub, info in nested:
            lines.extend([f"## `[{sub_name.lstrip('.')}]`", "",
                          ("Required" if info.is_required() else "Optional")
                          + (f": {info.description}." if info.description else "."), ""])
            before = len(lines)
            table(sub_name.lstrip("."), sub)
            if len(lines) > before:
                del lines[before:before + 1]  # the sub-table's own heading: already written above
            else:
                lines.extend([_doc(sub), ""])

    table("", model)
    return "\n".join(line for line in lines).replace("\n\n\n", "\n\n").rstrip() + "\n"
