"""harness/analysis/sweep.py: the progress counts the drawn runs (not the nominal one) under the parameter set's label;
every column of the sweep's CSVs has a unit in its sidecar; end-stop contact per run."""
from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import pytest

from harness.analysis import sweep as sweep_module
from harness.output.results import read_csv_units
from harness.inputs.scenarios import load_scenario
from harness.analysis.sweep import write_sweep


class RecordingBar:
    """Stands in for progress_bar (tqdm): records its arguments and updates."""

    made: list["RecordingBar"] = []

    def __init__(self, *args: object, **kwargs: object) -> None:
        self.kwargs, self.n = kwargs, 0
        RecordingBar.made.append(self)

    def update(self, n: int = 1) -> None:
        self.n += n

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def short_digging():
    return dataclasses.replace(load_scenario("digging"), duration=0.3)


def test_progress_counts_the_drawn_runs_under_the_label(monkeypatch: pytest.MonkeyPatch, short_digging) -> None:
    RecordingBar.made = []
    monkeypatch.setattr(sweep_module, "progress_bar", RecordingBar)
    res = sweep_module.run_sweep(short_digging, "fsmc", runs=3, seed=1, jobs=1, label="literal")
    (bar,) = RecordingBar.made
    assert bar.kwargs["total"] == 3 and bar.n == 3  # 3/3, the nominal run is not counted
    assert bar.kwargs["desc"] == "sweep digging fsmc literal (+ nominal)"
    assert res.label == "literal" and res.seed == 1 and len(res.runs) == 3


def test_labels_differ_between_parameter_sets() -> None:
    assert sweep_module.parameter_label({}) == "defaults"
    assert sweep_module.parameter_label({"phi_bl": 50.0}) == "phi_bl=50"


def test_on_run_replaces_the_bar_and_sidecars_give_every_unit(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                                              short_digging) -> None:
    RecordingBar.made = []
    monkeypatch.setattr(sweep_module, "progress_bar", RecordingBar)
    calls = []
    res = sweep_module.run_sweep(short_digging, "smc", runs=2, seed=3, jobs=1, label="boundary_layer",
                                 controller_params={"phi_bl": 50.0}, on_run=lambda: calls.append(1))
    assert len(calls) == 2 and RecordingBar.made[0].kwargs["disable"] is True
    for column in sweep_module.END_STOP_COLUMNS:
        assert column in res.runs
    runs_csv, envelope_csv = write_sweep(tmp_path, res, "sweep_test")
    for path in (runs_csv, envelope_csv):
        with path.open() as fh:
            header = next(csv.reader(fh))
        units = read_csv_units(path)
        assert list(units) == header
        assert all(units[c] for c in header), units  # no column without a unit ("-" for dimensionless)
    units = read_csv_units(runs_csv)
    assert units["M"] == "kg" and units["settling_time"] == "s" and units["lower_stop_time"] == "s"
    assert read_csv_units(envelope_csv)["u_max"] == "V"
