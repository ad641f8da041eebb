"""harness/reproduction/figures.py: the sliding-line projection is exact on recorded runs; the zoom window; the figures are
written."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from harness.reproduction.figures import ZOOM_SHARE, paper_layout, zoom_window
from harness.simulation.excavator import ClosedLoop
from harness.inputs.scenarios import load_scenario


@pytest.fixture(scope="module")
def frames():
    scenario = dataclasses.replace(load_scenario("digging"), duration=2.5)
    with ClosedLoop() as loop:
        return {c.upper(): loop.run(scenario, c).frame for c in ("smc", "fsmc")}


def test_sliding_line_axis_is_c1_e1_plus_c2_e2(frames) -> None:
    """The portrait's horizontal axis s - e3 equals c1 e1 + c2 e2 (c1 = 100, c2 = 20, the FMU's defaults), so the
    line e3 = -(s - e3) is exactly s = 0 of (32)."""
    for frame in frames.values():
        e1, e2 = frame["x"] - frame["x_ref"], frame["v"] - frame["v_ref"]
        w = frame["s"] - (frame["a"] - frame["a_ref"])
        assert np.max(np.abs(w - (100.0 * e1 + 20.0 * e2))) < 1e-9 * max(1.0, float(np.max(np.abs(w))))


def test_zoom_window_ends_with_the_last_full_segment() -> None:
    x_ref = np.r_[np.full(1000, 0.17), np.full(1000, 0.07), np.full(1, 0.17)]  # a step on the very last sample
    window = zoom_window(x_ref)
    assert window.stop == 2000 and window.stop - window.start == round(ZOOM_SHARE * len(x_ref))
    assert zoom_window(np.full(100, 0.07)) == slice(90, 100)  # at least 10 samples


@pytest.mark.parametrize("zoom", [True, False])
def test_run_figure_is_written(frames, tmp_path: Path, zoom: bool) -> None:
    path = tmp_path / "figure.png"
    paper_layout(frames, "digging (literal)", path, zoom=zoom)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 50_000


def test_sweep_figure_keeps_its_title(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The figure's title is the one passed in, not a subplot's heading."""
    import pandas as pd

    from harness.reproduction import figures
    from harness.analysis.sweep import SweepResult

    env = pd.DataFrame({"time": [0.0, 1.0], **{k: [0.1, 0.1] for k in ("x_ref", "x_nominal", "x_min", "x_max",
                                                                         "x_p05", "x_p95", "u_min", "u_max")}})
    runs = pd.DataFrame({"run": [0], "lower_stop_time": [0.5], "upper_stop_time": [0.0], "complete": [True]})
    seen = {}
    monkeypatch.setattr(figures, "_save", lambda fig, path: seen.update(
        title=fig._suptitle.get_text(), headings=[ax.get_title() for ax in fig.axes]))
    figures.sweep_envelope([SweepResult("digging", "fsmc", runs, env, {})], "the sweep title", tmp_path / "s.png")
    assert seen["title"] == "the sweep title"
    assert seen["headings"][0] == "FSMC: 1 of 1 plants touch an end stop"
