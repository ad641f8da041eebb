"""harness/output/results.py: strict JSON with a documented null for infinite metrics, and read back; the CSV sidecars
that give every column's unit; harness/analysis/endstops.py."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.analysis.endstops import end_stop_contact
from harness.simulation.excavator import UNITS, RunResult
from harness.output.results import (UNBOUNDED_METRICS, csv_metadata_path, read_csv_units, read_metrics, read_run_json,
                             write_json, write_run)


def _strict(text: str) -> dict:
    """json.loads that fails on NaN / Infinity tokens (Python's json accepts them by default)."""
    def reject(token: str) -> None:
        raise ValueError(f"non-standard JSON token {token}")
    return json.loads(text, parse_constant=reject)


def _run(complete: bool = True) -> RunResult:
    frame = pd.DataFrame({"time": [0.0, 0.001, 0.002], "x": [0.1, 0.1, 0.1], "u": [0.0, 1.0, -1.0]})
    frame.attrs["units"] = {k: UNITS[k] for k in frame.columns}
    return RunResult(frame=frame, scenario="s", controller="smc", complete=complete)


def test_infinite_metrics_are_null_listed_and_read_back(tmp_path: Path) -> None:
    metrics = {"settling_time": math.inf, "reaching_time": 0.25, "iae": 0.5, "overshoot": math.nan}
    write_run(tmp_path, _run(), metrics)
    text = (tmp_path / "s_smc.json").read_text()
    document = _strict(text)
    assert "\"inf\"" not in text and "Infinity" not in text
    assert document["metrics"]["settling_time"] is None and document["metrics"]["overshoot"] is None
    assert document["metrics"]["reaching_time"] == 0.25
    assert document["never_reached"] == ["settling_time"]
    back = read_run_json(tmp_path / "s_smc.json")["metrics"]
    assert back["settling_time"] == math.inf and back["reaching_time"] == 0.25 and back["iae"] == 0.5
    assert math.isnan(back["overshoot"])  # a null not listed in never_reached is NaN, not infinity


def test_no_json_file_holds_a_number_as_a_string(tmp_path: Path) -> None:
    write_json(tmp_path / "a.json", {"x": [math.inf, -math.inf, 1.5], "y": {"z": np.float64("inf")}})
    assert _strict((tmp_path / "a.json").read_text()) == {"x": [None, None, 1.5], "y": {"z": None}}


def test_read_metrics_meaning_is_documented() -> None:
    assert set(UNBOUNDED_METRICS) == {"settling_time", "reaching_time"}
    assert read_metrics({"metrics": {"reaching_time": None}, "never_reached": ["reaching_time"]}) == {
        "reaching_time": math.inf}


@pytest.mark.parametrize("complete", [True, False])
def test_every_run_csv_has_a_sidecar_with_the_unit_of_every_column(tmp_path: Path, complete: bool) -> None:
    path = write_run(tmp_path, _run(complete), {})
    with path.open() as fh:
        header = next(csv.reader(fh))
    assert csv_metadata_path(path).name == path.name + "-metadata.json"
    sidecar = _strict(csv_metadata_path(path).read_text())
    assert sidecar["@context"] == "http://www.w3.org/ns/csvw" and sidecar["url"] == path.name
    assert [c["name"] for c in sidecar["tableSchema"]["columns"]] == header
    assert read_csv_units(path) == {"time": "s", "x": "m", "u": "V"}


def test_end_stop_contact() -> None:
    t = np.arange(10) * 0.01
    free = end_stop_contact(t, np.full(10, 0.1), stroke=0.442)
    assert not free.touched and free.lower_time == 0 and free.describe() == ""
    x = np.array([0.05, 0.02, 0.0, 0.0, 0.001, 0.0, 0.003, 0.002, 0.442, 0.3])
    hit = end_stop_contact(t, x, stroke=0.442)
    assert hit.touched and hit.first_contact == pytest.approx(0.02)
    assert hit.lower_time == pytest.approx(0.03) and hit.upper_time == pytest.approx(0.01)
    assert hit.distance_after == pytest.approx(0.442)  # from the lower stop, it later reaches the upper one
    assert "lower end stop (x = 0) for 0.03 s" in hit.describe() and "upper end stop" in hit.describe()
    pinned = end_stop_contact(t, np.array([0.1, 0.0, 0.002, 0.0, 0.001, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.442)
    assert pinned.distance_after == pytest.approx(0.002)
