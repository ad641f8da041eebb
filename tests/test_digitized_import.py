"""`digitized import` on synthetic WebPlotDigitizer exports written by the test (never paper data): the CSV of
one dataset, the CSV of all datasets, the JSON project (plain and as .tar), and the errors (exit 2, one line,
nothing written)."""
from __future__ import annotations

import io
import json
import tarfile
from pathlib import Path

import numpy as np
import pytest

from harness.reproduction.oracle_checks import _reference_module
from harness.cli.main import main

loader = _reference_module("digitized_loader.py")
T = [0.0, 0.25, 0.5, 1.0, 1.5]
Y = [144.0, 110.5, 90.25, 72.0, 70.125]  # synthetic, not read off any figure


def project(datasets: dict[str, list[tuple[float, float]]], version: list[int] = [4, 6]) -> dict:
    """A WebPlotDigitizer 4 project (the keys it writes): axes, and per dataset pixel and calibrated values."""
    return {"version": version,
            "axesColl": [{"name": "XY", "type": "XYAxes", "isLogX": False, "isLogY": False,
                          "calibrationPoints": []}],
            "datasetColl": [{"name": name, "axesName": "XY", "colorRGB": [200, 0, 0], "metadataKeys": [],
                             "data": [{"x": 100 + 10 * i, "y": 300 - i, "value": [x, y]}
                                      for i, (x, y) in enumerate(points)]}
                            for name, points in datasets.items()],
            "measurementColl": []}


def run_import(tmp_path: Path, source: Path, *extra: str, out: str = "trace.csv") -> int:
    return main(["digitized", "import", str(source), "--figure", "Fig. 4", "--panel", "position", "--signal", "x",
                 "--unit", "mm", "--out", str(tmp_path / out), *extra])


def check_written(path: Path, tool: str) -> None:
    traces = loader.load_digitized(path)
    trace = traces[("Fig. 4", "position", "x")]
    assert np.allclose(trace.time, T) and np.allclose(trace.value, np.array(Y) * 1e-3)
    assert trace.digitizing_tool == tool and path.read_text().startswith("# imported by fsmc-harness")


def test_one_dataset_csv(tmp_path: Path) -> None:
    source = tmp_path / "wpd.csv"
    source.write_text("".join(f"{t},{y}\n" for t, y in zip(T, Y)))
    assert run_import(tmp_path, source) == 0
    check_written(tmp_path / "trace.csv", "WebPlotDigitizer")


def test_all_datasets_csv_picks_the_named_one(tmp_path: Path) -> None:
    other = [(0.0, 1.0), (2.0, 3.0)]
    rows = ["FSMC,,SMC,", "X,Y,X,Y"]
    for i, (t, y) in enumerate(zip(T, Y)):
        rest = f"{other[i][0]},{other[i][1]}" if i < len(other) else ","
        rows.append(f"{t},{y},{rest}")
    source = tmp_path / "all.csv"
    source.write_text("\n".join(rows) + "\n")
    assert run_import(tmp_path, source, "--dataset", "FSMC", "--tool", "WebPlotDigitizer 4.6") == 0
    check_written(tmp_path / "trace.csv", "WebPlotDigitizer 4.6")
    assert run_import(tmp_path, source, out="other.csv") == 2  # two datasets: --dataset is required


def test_json_project_plain_and_tar(tmp_path: Path) -> None:
    data = project({"position": list(zip(T, Y)), "voltage": [(0.0, 0.1), (1.0, 0.2)]})
    source = tmp_path / "wpd.json"
    source.write_text(json.dumps(data))
    assert run_import(tmp_path, source, "--dataset", "position") == 0
    check_written(tmp_path / "trace.csv", "WebPlotDigitizer 4.6")
    tar = tmp_path / "project.tar"
    with tarfile.open(tar, "w") as archive:
        payload = json.dumps(data).encode()
        info = tarfile.TarInfo("project/wpd.json")
        info.size = len(payload)
        archive.addfile(info, io.BytesIO(payload))
    assert run_import(tmp_path, tar, "--dataset", "position", out="tar/trace.csv") == 0  # own folder: one
    check_written(tmp_path / "tar" / "trace.csv", "WebPlotDigitizer 4.6")                 # file per trace


def test_time_in_milliseconds(tmp_path: Path) -> None:
    source = tmp_path / "ms.csv"
    source.write_text("".join(f"{1000 * t},{y}\n" for t, y in zip(T, Y)))
    assert run_import(tmp_path, source, "--time-unit", "ms") == 0
    check_written(tmp_path / "trace.csv", "WebPlotDigitizer")


@pytest.mark.parametrize("content, extra, message", [
    ("0.0,144\n", (), "1 point(s)"),
    ("0.0,144\n0.5,abc\n", (), "is not a pair of finite numbers"),
    ("-0.01,144\n0.5,75\n", (), "negative time"),
    ("0,1,2\n1,2,3\n", (), "expected x,y pairs"),
    ("0.0,144\n0.5,75\n", ("--unit", "V"), "--unit 'V': not a unit of x"),
    ("0.0,144\n0.5,75\n", ("--figure", "Fig. 12"), "--figure 'Fig. 12'"),
    ("0.0,144\n0.5,75\n", ("--signal", "pos"), "--signal 'pos'"),
    ('{"datasetColl": []}', (), "no datasetColl"),
    (json.dumps(project({"a": [(0, 1), (1, 2)], "b": [(0, 1), (1, 2)]})), (), "choose one with --dataset"),
    (json.dumps(project({"a": [(0, 1), (1, 2)]})), ("--dataset", "c"), "no dataset 'c'"),
    ("{not json", (), "not valid JSON"),
])
def test_bad_exports_are_one_line_exit_2_and_write_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                           content: str, extra: tuple[str, ...], message: str) -> None:
    source = tmp_path / "in.txt"
    source.write_text(content)
    args = ["digitized", "import", str(source), "--figure", "Fig. 4", "--panel", "position", "--signal", "x",
            "--unit", "mm", "--out", str(tmp_path / "out" / "trace.csv")]
    for flag, value in zip(extra[::2], extra[1::2]):
        if flag in args:
            args[args.index(flag) + 1] = value
        else:
            args += [flag, value]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_existing_file_is_kept_and_a_trace_is_defined_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = tmp_path / "wpd.csv"
    source.write_text("".join(f"{t},{y}\n" for t, y in zip(T, Y)))
    assert run_import(tmp_path, source) == 0
    before = (tmp_path / "trace.csv").read_text()
    source.write_text("0,1\n1,2\n")
    assert run_import(tmp_path, source) == 2 and "exists" in capsys.readouterr().err
    assert (tmp_path / "trace.csv").read_text() == before
    assert run_import(tmp_path, source, out="second.csv") == 2  # same (figure, panel, signal) in the same folder
    assert "already defined" in capsys.readouterr().err and not (tmp_path / "second.csv").exists()
    assert run_import(tmp_path, source, "--force") == 0
    assert loader.load_digitized(tmp_path / "trace.csv")[("Fig. 4", "position", "x")].value[-1] == 2e-3
