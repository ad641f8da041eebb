"""The format documents generated from the schemas are up to date, and the schemas accept what is shipped and
reject the rest in one line."""
from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from harness.errors import InputError
from harness.inputs.parameter_sets import PARAMETER_SETS_FILE, load_parameter_sets
from harness.inputs.format_docs import DOCUMENTS

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", list(DOCUMENTS))
def test_generated_format_document_is_current(name: str) -> None:
    path, generate = DOCUMENTS[name]
    assert path.read_text(encoding="utf-8") == generate(), f"run `python -m harness schema --write` ({path})"


def test_documents_name_every_table_and_key() -> None:
    scenario = DOCUMENTS["scenario"][1]()
    for table in ("[scenario]", "[reference]", "[load]", "[sweep]"):
        assert f"## `{table}`" in scenario
    for key in ("duration", "plant_step", "controller_period", "start_high", "force", "variation"):
        assert f"| `{key}` |" in scenario
    assert "## `[sets.NAME]`" in DOCUMENTS["parameter-sets"][1]()


def test_boundary_layer_set_is_phi_bl_times_b_hat() -> None:
    """sigma_phi of the boundary_layer set is written out as a number: it must equal phi_bl * b_hat, b_hat being
    the controller FMU's default (from Table I by (30))."""
    model = tomllib.loads((ROOT / "fmu_src" / "fsmc" / "model.toml").read_text())
    b_hat = next(v["start"] for v in model["variable"] if v["name"] == "b_hat")
    sets = load_parameter_sets()
    assert sets["literal"].controller == {}
    bl = sets["boundary_layer"].controller
    assert bl["phi_bl"] == 50.0 and bl["sigma_phi"] == pytest.approx(bl["phi_bl"] * b_hat, rel=1e-15)


@pytest.mark.parametrize("mutation, message", [
    (lambda s: s.replace("schema_version = 1", "schema_version = 2"), "schema_version"),
    (lambda s: s.replace("controller = {}", "controler = {}"),
     "[sets.literal] unknown key 'controler' (did you mean 'controller'?)"),
    (lambda s: s.replace("phi_bl = 50.0", "phi_bl = 50.0, fuzzy_mode = 1"), "fuzzy_mode is chosen by --controller"),
    (lambda s: s.replace("phi_bl = 50.0", 'phi_bl = "50"'), "phi_bl"),
    (lambda s: s.replace("[sets.literal]", '[sets."lit-eral"]'), "lit-eral"),
])
def test_bad_parameter_set_file_is_one_line(tmp_path: Path, mutation, message: str) -> None:
    path = tmp_path / "sets.toml"
    path.write_text(mutation(PARAMETER_SETS_FILE.read_text()))
    with pytest.raises(InputError) as info:
        load_parameter_sets(path)
    assert message in str(info.value) and str(path) in str(info.value) and "\n" not in str(info.value)
