"""Which design scenarios `accept --design FILE` runs in its closed-loop check (harness.design.accept.
design_scenarios_of): the shipped ones that name the design, and those beside the design file that name that file;
not those that run a plant FMU of their own, which are not even loaded (their FMU may not be built yet)."""
from __future__ import annotations

from pathlib import Path

from harness.design.accept import design_scenarios_of
from harness.design.synthesis import load_design

ROOT = Path(__file__).resolve().parents[1]


def _folder(tmp_path: Path) -> Path:
    folder = tmp_path / "mine"
    folder.mkdir()
    design = (ROOT / "designs" / "two_mass_drive.toml").read_text(encoding="utf-8")
    (folder / "drive.toml").write_text(design.replace('name = "two_mass_drive"', 'name = "drive"'), encoding="utf-8")
    (folder / "other.toml").write_text(design.replace('name = "two_mass_drive"', 'name = "other"'), encoding="utf-8")
    step = (ROOT / "designs" / "scenarios" / "two_mass_drive_step.toml").read_text(encoding="utf-8")
    (folder / "step.toml").write_text(step.replace('design = "two_mass_drive"', 'design = "drive.toml"'),
                                      encoding="utf-8")
    (folder / "step_other.toml").write_text(step.replace('design = "two_mass_drive"', 'design = "other.toml"'),
                                            encoding="utf-8")
    (folder / "step_fmu.toml").write_text(
        step.replace('design = "two_mass_drive"', 'design = "drive.toml"')
        + '\n[plant]\nfmu = "fmus/NotBuiltYet.fmu"\nstates = ["a", "b", "c", "d"]\ninputs = ["u"]\n', encoding="utf-8")
    (folder / "notes.toml").write_text("this is not TOML = [", encoding="utf-8")
    return folder


def test_scenarios_beside_the_design_are_found(tmp_path: Path) -> None:
    folder = _folder(tmp_path)
    assert 'design = "drive.toml"' in (folder / "step.toml").read_text()
    kept, own_plant = design_scenarios_of(load_design(folder / "drive.toml"))
    assert [Path(sc.path).name for sc in kept] == ["step.toml"] and own_plant == ["step_fmu.toml"]
    kept, own_plant = design_scenarios_of(load_design(folder / "other.toml"))
    assert [Path(sc.path).name for sc in kept] == ["step_other.toml"] and own_plant == []


def test_shipped_design_keeps_its_shipped_scenarios() -> None:
    kept, own_plant = design_scenarios_of(load_design(ROOT / "designs" / "two_mass_drive.toml"))
    assert [sc.name for sc in kept] == ["two_mass_drive_step"] and own_plant == []
