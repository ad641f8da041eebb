"""System descriptions (harness.simulation.system, .ssd): the wiring file's schema and checks, its TOML and SSD
forms, and the excavator run from the SSD that build_fmu.py writes."""
from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from harness.errors import InputError
from harness.simulation.excavator import SYSTEM, SYSTEM_FILE, ClosedLoop, scenario_signals, scenario_start_values
from harness.inputs.scenarios import load_scenario
from harness.simulation.master import Master, feedthrough_order
from harness.simulation.ssd import MASTER_ANNOTATION, NS, parse_ssd, read_ssd, render_ssd
from harness.simulation.system import (Column, Component, Connection, Input, Port, System, available_systems,
                                       load_system, named_system, to_toml)

ROOT = Path(__file__).resolve().parents[1]
SSP = ROOT / "dist" / "excavator_axis.ssp"


def test_excavator_wiring() -> None:
    assert SYSTEM.names == ("plant", "controller")
    assert [str(c) for c in SYSTEM.connections] == ["plant.x -> controller.x", "plant.v -> controller.v",
                                                    "plant.a -> controller.a", "controller.u -> plant.u"]
    assert SYSTEM.signals == ("x_ref", "v_ref", "a_ref", "F_ext")
    assert SYSTEM.step == 0.001 and [c.ratio for c in SYSTEM.components] == [1, 1]
    assert SYSTEM.units["p_L"] == "Pa" and SYSTEM.column("s").port == Port("controller", "s")
    assert dict(SYSTEM.parameter_sets) == {"fsmc": {"controller": {"fuzzy_mode": 1}},
                                           "smc": {"controller": {"fuzzy_mode": 0}}}
    assert "excavator_axis" in available_systems() and named_system("excavator_axis") == SYSTEM


def test_toml_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "again.toml"
    path.write_text(to_toml(SYSTEM, header="copy"))
    assert load_system(path) == SYSTEM


GOOD = SYSTEM_FILE.read_text()


@pytest.mark.parametrize("old, new, message", [
    ('ratio = 1            ', 'ratioo = 1 ', "[component.2] unknown key 'ratioo' (did you mean 'ratio'?)"),
    ('"plant.x -> controller.x"', '"plant.x => controller.x"', "must be written 'source -> target'"),
    ('"plant.x -> controller.x"', '"plant.x -> ctrl.x"', "unknown component 'ctrl'"),
    ('"plant.x -> controller.x"', '"plant.x -> plant.u"', "connects a component to itself"),
    ('"plant.v -> controller.v"', '"plant.v -> controller.x"', "input controller.x has two sources"),
    ('"F_ext -> plant.F_ext"', '"F_ext -> plant.u"', "input plant.u has two sources"),
    ('order = ["plant", "controller"]', 'order = ["plant"]', "must list every component exactly once"),
    ('outputs = ["x", ', 'outputs = ["x_ref", "x", ', "output 'x_ref' is not a recorded component variable"),
    ('step = 0.001 ', 'step = -1.0 ', "[system] key 'step' = -1.0: Input should be greater than 0"),
    ('ratio = 1                         # a', 'period = 0.0015 # a', "period = 0.0015 is not an integer multiple"),
    ('source = "plant.p_L"', 'source = "p_L"', "source 'p_L' is neither 'time', an exogenous signal"),
    ('name = "controller"', 'name = "con.troller"', "must list every component exactly once"),
])
def test_bad_wiring_is_one_clear_error(tmp_path: Path, old: str, new: str, message: str) -> None:
    assert old in GOOD, old
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(InputError) as info:
        load_system(path)
    text = str(info.value)
    assert text.startswith(str(path)) and "\n" not in text and message in text, text


def test_period_sets_the_ratio(tmp_path: Path) -> None:
    path = tmp_path / "ten.toml"
    path.write_text(GOOD.replace("ratio = 1                         # a", "period = 0.010 # a", 1))
    assert load_system(path).component("controller").ratio == 10


def test_ssd_of_the_build_describes_the_wiring() -> None:
    """dist/excavator_axis.ssp's default SSD, read back: the wiring's components (in its order), FMU files,
    connections, exogenous inputs, outputs with their units, and step."""
    system = read_ssd(SSP)
    assert system.name == SYSTEM.name and system.step == SYSTEM.step
    assert [(c.name, c.fmu, c.ratio) for c in system.components] == [(c.name, c.fmu, c.ratio)
                                                                      for c in SYSTEM.components]
    assert system.connections == SYSTEM.connections and system.inputs == SYSTEM.inputs
    assert system.outputs == SYSTEM.outputs
    for column in system.columns:
        assert SYSTEM.column(column.name) == column  # same source and unit as the wiring's
    free = read_ssd(SSP, "free_motion_SMC.ssd")
    assert free.connections == SYSTEM.connections and free.inputs == () and free.outputs == ()


def test_excavator_runs_from_its_ssd_bit_for_bit(tmp_path: Path) -> None:
    """The master runs the system read from the SSD on the FMUs inside the SSP; every column it records equals
    ClosedLoop's (the wiring file's system) bit for bit."""
    with zipfile.ZipFile(SSP) as archive:
        archive.extractall(tmp_path)
    system = read_ssd(SSP)
    scenario = dataclasses.replace(load_scenario("digging"), duration=2.5)
    start = scenario_start_values(scenario)
    start["controller"] = {"fuzzy_mode": 0, **start["controller"], "phi_bl": 50.0}
    with Master.load(system, tmp_path / "resources") as master:
        recording = master.run(scenario.times(), scenario_signals(scenario), start)
    with ClosedLoop() as loop:
        frame = loop.run(scenario, "smc", controller_params={"phi_bl": 50.0}).frame
    assert recording.complete and recording.rows == len(frame) == 2501
    assert set(recording.columns) == {"time", "x_ref", "v_ref", "a_ref", "F_ext", "x", "v", "a", "p_L", "u", "s"}
    for name, column in recording.columns.items():
        assert np.array_equal(column, frame[name].to_numpy()), name
    assert np.ptp(recording.columns["F_ext"]) == 3400.0  # the load switches off at 2 s


def small_system(ratio: int = 3) -> System:
    return System(name="pair", step=0.5, components=(Component("a", "a.fmu"), Component("b", "b.fmu", ratio)),
                  connections=(Connection(Port("a", "y"), Port("b", "y")), Connection(Port("b", "u"), Port("a", "u"))),
                  inputs=(Input("r", Port("b", "r")),),
                  columns=(Column("time", "time", "s"), Column("r", "r", "m"), Column("y", "a.y", "m"),
                           Column("u", "b.u", "V")), outputs=("y", "u"))


def test_ssd_without_model_descriptions_round_trips() -> None:
    """Without the FMUs, connectors are Real with the recorded unit; a ratio != 1 is kept in an annotation."""
    data = render_ssd(small_system())
    root = etree.fromstring(data)
    annotation = root.find(f".//ssd:Component[@name='b']/ssd:Annotations/ssc:Annotation", NS)
    assert annotation.get("type") == MASTER_ANNOTATION
    outputs = {c.get("name"): c.find("ssc:Real", NS).get("unit") for c in root.findall(
        "ssd:System/ssd:Connectors/ssd:Connector[@kind='output']", NS)}
    assert outputs == {"y": "m", "u": "V"}
    back = parse_ssd(data)
    system = small_system()
    assert back.components == tuple(dataclasses.replace(c, start_values=None) for c in system.components)
    assert (back.connections, back.inputs, back.outputs, back.step) == (system.connections, system.inputs,
                                                                        system.outputs, system.step)
    assert back.columns == system.columns


@pytest.mark.parametrize("data, message", [
    (b"<x/>", "not an SSP 1.0 SystemStructureDescription"),
    (b"<<", "not valid XML"),
    (render_ssd(small_system()).replace(b'baseStepSize="0.5"', b''), "no fixed step"),
    (render_ssd(small_system()).replace(b'endElement="a" endConnector="u"', b'endElement="q" endConnector="u"'),
     "unknown component 'q'"),
])
def test_bad_ssd_is_one_clear_error(data: bytes, message: str) -> None:
    with pytest.raises(InputError, match=message):
        parse_ssd(data, "x.ssd")


@pytest.mark.parametrize("change, message", [
    ({"columns": SYSTEM.columns + (Column("mode", "controller.fuzzy_mode"),)}, "controller.fuzzy_mode is Integer"),
    ({"columns": tuple(dataclasses.replace(c, unit="mm") if c.name == "x" else c for c in SYSTEM.columns)},
     "column 'x' has unit 'mm' but plant.x is declared in 'm'"),
    ({"inputs": SYSTEM.inputs + (Input("x_meas", Port("plant", "x")),)}, "plant.x is not an input"),
    ({"components": SYSTEM.components[::-1]}, "put plant before controller"),
])
def test_wiring_checked_against_the_real_fmus(change: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        Master.load(dataclasses.replace(SYSTEM, **change), ROOT / "dist")


def test_feedthrough_order_puts_the_plant_first() -> None:
    """An SSD from another tool may list the controller first: the order is derived from ModelStructure (the
    controller's outputs depend on x, v, a; the plant's on F_ext only), and an algebraic loop is refused."""
    from fmpy import read_model_description

    descriptions = {c.name: read_model_description(str(ROOT / "dist" / c.fmu)) for c in SYSTEM.components}
    reversed_system = dataclasses.replace(SYSTEM, components=SYSTEM.components[::-1])
    assert feedthrough_order(reversed_system, descriptions).names == ("plant", "controller")
    assert feedthrough_order(SYSTEM, descriptions) == SYSTEM
    with pytest.raises(InputError, match="algebraic loop through plant, controller"):
        feedthrough_order(SYSTEM, {})  # without descriptions every input feeds through: u and x close a loop


def test_empty_unit_takes_the_fmus() -> None:
    system = dataclasses.replace(SYSTEM, columns=tuple(dataclasses.replace(c, unit="") if c.name in ("x", "u")
                                                       else c for c in SYSTEM.columns))
    with Master.load(system, ROOT / "dist") as master:
        assert master.units == SYSTEM.units  # m and V from the FMUs' declarations
