"""The command line's error paths and its happy path for `run`, `list` and `sweep`."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from harness.cli.main import main
from harness.errors import InputError
from harness.inputs.parameter_sets import overrides_tag
from harness.inputs.scenarios import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parent.parent
GOOD = (ROOT / "harness" / "scenarios" / "free_motion.toml").read_text()


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("mutation, message", [
    (lambda s: s.replace("duration = 2.0", "duration = -1"), "[scenario] key 'duration' = -1: Input should be greater than 0"),
    (lambda s: s.replace("duration = 2.0", 'duration = "long"'), "[scenario] key 'duration' = 'long': Input should be a valid number"),
    (lambda s: s.replace("controller_period = 0.001", "controller_period = 0.0015"), "not an integer multiple"),
    (lambda s: s.replace('kind = "step"', 'kind = "ramp"'), "[reference] key 'kind' = 'ramp': Input should be 'step' or 'square'"),
    (lambda s: s.replace("x0 = 0.144", 'x0 = "a"'), "[plant] key 'x0' = 'a': Input should be a valid number"),
    (lambda s: s.replace("[scenario]", "[scenari]"), "(top level) unknown key 'scenari' (did you mean 'scenario'?)"),
    (lambda s: s.replace("duration = 2.0", "durration = 3.0"), "[scenario] unknown key 'durration' (did you mean 'duration'?)"),
    (lambda s: s.replace('kind = "none"', 'kind = "none"\nforce = 3400'), "[load] key 'force' does not apply to kind 'none'"),
    (lambda s: s.replace("[load]", "[lod]"), "(top level) unknown key 'lod' (did you mean 'load'?)"),
    (lambda s: s.replace("final = 0.070", "fnal = 0.070"), "[reference] unknown key 'fnal' (did you mean 'final'?)"),
    (lambda s: s.replace('kind = "none"', 'kind = "cutting_stroke"\nforce = 1.0'), "[load] kind 'cutting_stroke' needs a square reference"),
    (lambda s: s.replace('kind = "step"', 'kind = "square"'), "[reference] kind 'square' needs key 'high'"),
    (lambda s: s.replace("final = 0.070", "final = nan"), "[reference] key 'final' = nan: Input should be a finite number"),
    (lambda s: s + "\nfuzzy_mode = 1\n", "[controller] fuzzy_mode is set by the controller choice"),
    (lambda s: s + "\n[sweep]\nruns = 3\nseed = 1\nvariation = 1.5\nparameters = ['M']\n", "[sweep] key 'variation' = 1.5"),
    (lambda s: s + "\n[[[", "not valid TOML"),
])
def test_bad_scenario_file_names_file_and_field(tmp_path: Path, mutation, message: str) -> None:
    path = write(tmp_path, mutation(GOOD))
    with pytest.raises(InputError) as info:
        parse_scenario(path)
    assert message in str(info.value) and str(path) in str(info.value)


def test_cli_exit_code_2_and_nothing_written(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    bad = write(tmp_path, GOOD.replace("duration = 2.0", "duration = 0"))
    assert main(["run", str(bad), "--out", str(out)]) == 2
    assert "duration" in capsys.readouterr().err
    for args in (["run", "free_motion", "--set", "nope=1"], ["run", "free_motion", "--set", "M=abc"],
                 ["run", "free_motion", "--set", "M=-3"], ["run", "free_motion", "--set", "fuzzy_mode=1.5"],
                 ["run", "free_motion", "--set", "M"], ["run", "no_such_scenario"]):
        assert main([*args, "--out", str(out)]) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1, err
    assert not out.exists()


def test_unknown_parameter_lists_the_known_ones(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    main(["run", "free_motion", "--set", "plant.c1=3", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert "unknown parameter 'c1'" in err and "A_p" in err


def test_run_writes_csv_and_metadata_and_keeps_good_result(tmp_path: Path) -> None:
    assert main(["run", "free_motion", "--controller", "smc", "--set", "phi_bl=50", "--out", str(tmp_path)]) == 0
    stem = "free_motion_literal-" + overrides_tag({}, {"phi_bl": 50.0}) + "_smc"
    csv = tmp_path / f"{stem}.csv"
    meta = json.loads((tmp_path / f"{stem}.json").read_text())
    assert csv.read_text().splitlines()[0].startswith("time,x_ref,v_ref,a_ref,F_ext,x,v,a,p_L,u")
    assert meta["complete"] and meta["controller_params"] == {"phi_bl": 50.0} and meta["units"]["u"] == "V"
    assert meta["metrics"]["settling_time"] < 1.0
    assert meta["parameter_set"] == "literal" and meta["overrides"] == {"plant": {}, "controller": {"phi_bl": 50.0}}
    before = csv.read_bytes()
    assert main(["run", "free_motion", "--controller", "smc", "--set", "M=0", "--out", str(tmp_path)]) == 2
    assert csv.read_bytes() == before
    assert not list(tmp_path.glob(".*tmp"))


def test_list_names_every_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    listed = capsys.readouterr().out
    for name in ("free_motion", "free_motion_10ms", "free_motion_fine", "digging", "digging_10ms"):
        assert name in listed


def test_sweep_small(tmp_path: Path) -> None:
    assert main(["sweep", "digging", "--runs", "3", "--seed", "5", "--controller", "smc", "--jobs", "1",
                 "--draws-only", "--out", str(tmp_path)]) == 0
    import pandas as pd
    runs = pd.read_csv(tmp_path / "sweep_digging_literal_smc_runs.csv")
    assert len(runs) == 3 and set(runs["M"]) and runs["M"].between(21.0, 39.0).all()
    assert (tmp_path / "sweep_digging_literal.png").stat().st_size > 10_000


def test_module_entry_point_runs() -> None:
    proc = subprocess.run([sys.executable, "-m", "harness", "list"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0 and "digging" in proc.stdout


def test_shipped_scenarios_parse() -> None:
    for name in ("free_motion", "free_motion_10ms", "free_motion_fine", "digging", "digging_10ms"):
        scenario = load_scenario(name)
        assert scenario.n_steps * scenario.plant_step == pytest.approx(scenario.duration)
    digging = load_scenario("digging")
    t = digging.times()
    x_ref, _, _ = digging.reference_signals(t)
    f = digging.load_signal(t, x_ref)
    assert x_ref[0] == 0.17 and x_ref[2000] == 0.07 and x_ref[4000] == 0.17 and f[0] == 3400 and f[2500] == 0


def test_run_with_params_reproduces_the_validate_run(tmp_path: Path) -> None:
    """`run SCENARIO --controller C --params NAME` gives the run validate makes for that set, bit for bit, in the
    file validate names <scenario>_<set>_<controller>; other --set overrides go to other files."""
    import numpy as np
    import pandas as pd

    from harness.simulation.excavator import ClosedLoop
    from harness.reproduction.validate import VARIANTS

    assert main(["run", "free_motion_10ms", "--controller", "fsmc", "--params", "boundary_layer",
                 "--out", str(tmp_path)]) == 0
    mine = pd.read_csv(tmp_path / "free_motion_10ms_boundary_layer_fsmc.csv")
    with ClosedLoop() as loop:
        theirs = loop.run(load_scenario("free_motion_10ms"), "fsmc", {}, VARIANTS["boundary_layer"]).frame
    assert np.array_equal(mine["x"].to_numpy(), np.array([float(f"{v:.10g}") for v in theirs["x"]]))
    meta = json.loads((tmp_path / "free_motion_10ms_boundary_layer_fsmc.json").read_text())
    assert meta["parameter_set"] == "boundary_layer" and meta["overrides"] == {"plant": {}, "controller": {}}
    assert meta["controller_params"] == VARIANTS["boundary_layer"]
    for value in ("20", "30"):
        assert main(["run", "free_motion_10ms", "--controller", "fsmc", "--params", "boundary_layer", "--set",
                     f"phi_bl={value}", "--out", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("free_motion_10ms_boundary_layer*_fsmc.csv"))) == 3


def test_sweep_with_params_names_its_files_by_the_set(tmp_path: Path) -> None:
    import pandas as pd

    assert main(["sweep", "digging", "--controller", "fsmc", "--params", "boundary_layer", "--runs", "1", "--seed",
                 "7", "--jobs", "1", "--draws-only", "--out", str(tmp_path)]) == 0
    runs = pd.read_csv(tmp_path / "sweep_digging_boundary_layer_fsmc_runs.csv")
    meta = json.loads((tmp_path / "sweep_digging_boundary_layer_fsmc.json").read_text())
    assert len(runs) == 1 and meta["seed"] == 7 and meta["parameter_set"] == "boundary_layer"


def test_a_closed_pipe_stops_the_command_quietly() -> None:
    """`fsmc-harness list | head -1`: once the reader has gone, the command stops without a word on stderr and
    exits 141 (128 + SIGPIPE), as a Unix tool killed by the signal would. (The pipe's read end is closed before the
    command writes, so that every write meets the closed pipe, whatever the timing.)"""
    import os

    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = subprocess.run([sys.executable, "-m", "harness", "list"], cwd=ROOT, stdout=write_end,
                              stderr=subprocess.PIPE, timeout=60)
    finally:
        os.close(write_end)
    assert proc.returncode == 141 and proc.stderr == b"", proc.stderr
