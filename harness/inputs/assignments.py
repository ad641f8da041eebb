"""Parsing --set NAME=VALUE options into start values for the plant or the controller FMU."""
from __future__ import annotations

import math
from pathlib import Path

from harness.errors import InputError
from harness.simulation.fmu import read_fmu_description
from harness.paths import DIST

TARGETS = {"plant": "hydraulic_axis.fmu", "controller": "fsmc.fmu"}


def parameters_of(dist: Path = DIST) -> dict[str, dict[str, str]]:
    """For each target ('plant', 'controller'), the parameter names of its FMU in `dist` and their types."""
    out = {}
    for target, file_name in TARGETS.items():
        md = read_fmu_description(dist / file_name)
        out[target] = {v.name: v.type for v in md.modelVariables if v.causality == "parameter"}
    return out


def finite_number(text: str, where: str) -> float:
    """`text` as a finite number; otherwise one InputError line "<where>: '<text>' is not a number" (or "is not
    finite")."""
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{where}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{where}: {text.strip()!r} is not finite")
    return value


def assignment(item: str, option: str = "--set") -> tuple[str, float]:
    """One NAME=VALUE of `option` as (NAME, a finite number); one InputError line naming the item otherwise."""
    name, eq, text = item.partition("=")
    if not eq or not name.strip():
        raise InputError(f"{option} {item!r}: expected NAME=VALUE")
    return name.strip(), finite_number(text, f"{option} {item!r}")


def parse_assignments(items: list[str], dist: Path = DIST) -> tuple[dict[str, float], dict[str, float]]:
    """Turn ["NAME=VALUE", "plant.NAME=VALUE", ...] into (plant start values, controller start values).
    A bare NAME must be a parameter of exactly one of the two FMUs."""
    params = parameters_of(dist)
    chosen: dict[str, dict[str, float]] = {"plant": {}, "controller": {}}
    for item in items:
        name, value = assignment(item)
        target, _, bare = name.rpartition(".")
        if target and target not in TARGETS:
            raise InputError(f"--set {item!r}: prefix '{target}' must be 'plant' or 'controller'")
        candidates = [target] if target else [t for t in TARGETS if bare in params[t]]
        if not candidates or bare not in params[candidates[0]]:
            known = ", ".join(f"{t}: {' '.join(sorted(params[t]))}" for t in TARGETS)
            raise InputError(f"--set {item!r}: unknown parameter '{bare}'. Parameters are {known}")
        kind = params[candidates[0]][bare]
        if kind == "Integer":
            if value != int(value):
                raise InputError(f"--set {item!r}: {bare} is an Integer")
            value = int(value)
        chosen[candidates[0]][bare] = value
    return chosen["plant"], chosen["controller"]
