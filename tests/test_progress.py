"""harness/output/progress.py: one line per phase with its time off a terminal, a bar per phase on one."""
from __future__ import annotations

import io
import re

import pytest

from harness.output.progress import Phases


def test_one_line_per_phase_with_its_time_off_a_terminal() -> None:
    stream = io.StringIO()
    phases = Phases("validate", stream=stream)
    assert not phases.terminal
    with phases.phase("scenario runs", total=3, unit="runs") as advance:
        for _ in range(3):
            advance()
    with phases.phase("report", detail="and summary"):
        pass
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2
    assert re.fullmatch(r"validate: scenario runs: 3/3 runs in \d+\.\d s", lines[0])
    assert re.fullmatch(r"validate: report \(and summary\) in \d+\.\d s", lines[1])
    assert set(phases.timings) == {"scenario runs", "report"}


def test_a_failed_phase_says_so() -> None:
    stream = io.StringIO()
    phases = Phases("validate", stream=stream)
    with pytest.raises(RuntimeError):
        with phases.phase("sweeps", total=4, unit="runs") as advance:
            advance()
            raise RuntimeError("boom")
    assert re.fullmatch(r"validate: sweeps: 1/4 runs failed after \d+\.\d s\n", stream.getvalue())


def test_a_bar_per_phase_on_a_terminal() -> None:
    stream = io.StringIO()
    phases = Phases("validate", stream=stream, terminal=True)
    with phases.phase("figures", total=2, unit="figures") as advance:
        advance(2)
    text = stream.getvalue()
    assert "validate: figures" in text and "2/2" in text
