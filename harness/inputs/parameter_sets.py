"""Named controller parameter sets (reference_data/parameter_sets.toml): the settings `validate` runs and the
report cites, selectable with `run|sweep --params NAME`.

A set is a description and start values for fsmc.fmu applied on top of its defaults. The file is checked
against the schema below (unknown keys are errors); names of FMU variables are checked by the FMU when a run
starts. fuzzy_mode is never part of a set: the controller choice (smc or fsmc) sets it.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from harness.errors import InputError
from harness.paths import ROOT
from harness.inputs.schema import Strict, describe_schema, load_toml

PARAMETER_SETS_FILE = ROOT / "reference_data" / "parameter_sets.toml"
#: The set used when none is named.
DEFAULT_SET = "literal"

Finite = Annotated[float, Field(allow_inf_nan=False)]


class ParameterSetTable(Strict):
    """One named set."""

    description: str = Field(min_length=1, description="what the set is and where its values come from")
    controller: dict[str, Finite] = Field(default_factory=dict, description="start values of fsmc.fmu by "
                                          "variable name (e.g. phi_bl = 50.0); fuzzy_mode is not allowed")

    @model_validator(mode="after")
    def _no_law_choice(self) -> "ParameterSetTable":
        if "fuzzy_mode" in self.controller:
            raise ValueError("fuzzy_mode is chosen by --controller smc|fsmc, not by a parameter set")
        return self


class ParameterSetsFile(Strict):
    """The parameter-set file: a schema version and one `[sets.NAME]` table per set. Names are letters, digits
    and underscores (they appear in output file names)."""

    schema_version: Literal[1] = Field(description="format version, 1")
    sets: dict[Annotated[str, Field(pattern=r"^[A-Za-z0-9_]+$")], ParameterSetTable] = Field(
        min_length=1, description="the sets by name")


@dataclass(frozen=True)
class ParameterSet:
    """A named set: its description and the controller start values it sets."""

    name: str
    description: str
    controller: dict


def load_parameter_sets(path: Path = PARAMETER_SETS_FILE) -> dict[str, ParameterSet]:
    """Every set of the file, in file order; InputError (one line) if the file breaks the schema."""
    data = load_toml(path, ParameterSetsFile)
    return {name: ParameterSet(name, table.description, dict(table.controller)) for name, table in data.sets.items()}


def get_parameter_set(name: str, path: Path = PARAMETER_SETS_FILE) -> ParameterSet:
    """The set of that name, or InputError listing the names there are."""
    sets = load_parameter_sets(path)
    if name not in sets:
        raise InputError(f"unknown parameter set '{name}'; {path.name} defines: {', '.join(sets)}")
    return sets[name]


def overrides_tag(plant: dict, controller: dict) -> str:
    """A short stable hash (8 hex digits) of --set overrides, for output file names; '' when there are none."""
    if not plant and not controller:
        return ""
    text = json.dumps({"plant": plant, "controller": controller}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def format_documentation() -> str:
    """The parameter-set file format as Markdown, generated from the schema (docs/parameter-sets-format.md)."""
    return describe_schema(ParameterSetsFile, "Parameter-set file format") + (
        "\nGenerated from `harness/inputs/parameter_sets.py` by `python -m harness schema parameter-sets`; "
        "`tests/test_schema_docs.py` checks that this file is up to date.\n")
