"""The FMI cross-check export: layout, fmpy's vendor-repo validation, and replay against _ref.csv."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.reproduction.crosscheck import crosscheck, replay


def test_crosscheck_export_validates_and_replays(tmp_path: Path) -> None:
    assert crosscheck(tmp_path) == []
    for model in ("fsmc", "hydraulic_axis"):
        folder = tmp_path / "fmus" / "2.0" / "cs" / "linux64" / "fsmc-excavator" / "1.0.0" / model
        for suffix in (".fmu", "_in.csv", "_ref.csv", "_ref.opt"):
            path = folder / f"{model}{suffix}"
            assert path.is_file() and path.stat().st_size < (10e6 if suffix == ".fmu" else 1e6)
        opt = dict(line.split(",") for line in (folder / f"{model}_ref.opt").read_text().split())
        assert set(opt) == {"StartTime", "StopTime", "StepSize", "RelTol"}
    # a tampered reference must be caught by the replay
    folder = tmp_path / "fmus" / "2.0" / "cs" / "linux64" / "fsmc-excavator" / "1.0.0" / "hydraulic_axis"
    ref = folder / "hydraulic_axis_ref.csv"
    lines = ref.read_text().splitlines()
    header, rows = lines[0], [list(map(float, line.split(","))) for line in lines[1:]]
    column = header.split(",").index("x")
    for row in rows[len(rows) // 2:]:
        row[column] += 0.05
    ref.write_text(header + "\n" + "\n".join(",".join(repr(v) for v in row) for row in rows) + "\n")
    assert replay(folder) is not None
    assert np.isfinite(np.genfromtxt(folder / "hydraulic_axis_in.csv", delimiter=",", skip_header=1)).all()
