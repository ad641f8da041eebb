"""The acceptance checks (numerics against the oracle, physics against ideal sliding) as CI tests, and the
validate pipeline's bookkeeping: staging, never destroying an earlier result. The claims' verdicts per setting are
pinned by tests/test_claim_verdicts.py."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd
import pytest

from harness.reproduction import oracle_checks as acceptance
from harness.reproduction import validate as validate_module
from harness.simulation.excavator import ClosedLoop, RunResult
from harness.output.results import write_run
from harness.inputs.scenarios import load_scenario


@pytest.fixture(scope="module")
def oracle_module():
    return acceptance.load_oracle_module()


def test_closed_loop_matches_oracle() -> None:
    with ClosedLoop() as loop:
        result = acceptance.check_closed_loop_vs_oracle(loop)
    assert result.passed, result.summary
    assert len(result.notes) == len(acceptance.WELL_POSED) + len(acceptance.INFORMATIONAL)


def test_controller_matches_oracle_law(oracle_module) -> None:
    result = acceptance.check_controller_vs_oracle(oracle_module, samples=100)
    assert result.passed, result.summary


def test_fine_smc_follows_ideal_sliding(claims_validation: validate_module.Validation) -> None:
    """validate's free_motion_fine literal SMC run (the session's claims runs, tests/claim_runs.py)."""
    result = acceptance.check_ideal_sliding(claims_validation.frames[("free_motion_fine", "literal", "smc")])
    assert result.passed, result.summary


def test_ideal_sliding_check_fails_for_the_1ms_limit_cycle() -> None:
    """The physics check can fail: the literal 1 ms run (period-2 limit cycle) is far from ideal sliding."""
    with ClosedLoop() as loop:
        frame = loop.run(dataclasses.replace(load_scenario("free_motion"), duration=1.5), "smc").frame
    assert not acceptance.check_ideal_sliding(frame).passed


def test_failed_validation_leaves_out_untouched(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.md").write_text("earlier good report")
    (out / "report.html").write_text("<p>earlier good page</p>")

    def broken(stage: Path, *args: object) -> None:
        (stage / "runs").mkdir()
        (stage / "runs" / "partial.csv").write_text("time\n0\n")
        raise RuntimeError("simulated failure mid-validation")

    monkeypatch.setattr(validate_module, "_run_all", broken)
    with pytest.raises(RuntimeError):
        validate_module.validate(out)
    assert (out / "report.md").read_text() == "earlier good report"
    assert (out / "report.html").read_text() == "<p>earlier good page</p>"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging folder left behind


def test_incomplete_run_is_marked_and_keeps_the_good_one(tmp_path: Path) -> None:
    good = RunResult(frame=pd.DataFrame({"time": [0.0, 1.0], "x": [1.0, 2.0]}), scenario="s", controller="smc")
    write_run(tmp_path, good)
    broken = RunResult(frame=pd.DataFrame({"time": [0.0], "x": [1.0]}), scenario="s", controller="smc",
                       complete=False, error="fmi2DoStep failed at t = 0.5")
    path = write_run(tmp_path, broken)
    assert path.name == "s_smc.incomplete.csv"
    assert (tmp_path / "s_smc.csv").read_text().splitlines() == ["time,x", "0,1", "1,2"]
    assert '"complete": false' in (tmp_path / "s_smc.incomplete.json").read_text()
    assert "fmi2DoStep failed" in (tmp_path / "s_smc.incomplete.json").read_text()


def test_digitized_traces_go_through_the_band_comparison(tmp_path: Path) -> None:
    """A synthetic digitized file (not from the paper) is compared with the run of its figure's scenario."""
    with ClosedLoop() as loop:
        frame = loop.run(dataclasses.replace(load_scenario("free_motion"), duration=0.5), "smc").frame
    frames = {("free_motion", "literal", "smc"): frame}
    assert "no digitized traces" in acceptance.compare_digitized(frames, tmp_path)[0]
    rows = [f"Fig. 3,position,x,mm,{t},{1000 * x},synthetic" for t, x in zip(frame["time"][::50], frame["x"][::50])]
    (tmp_path / "synthetic.csv").write_text("figure,panel,signal,unit,time,value,digitizing_tool\n"
                                            + "\n".join(rows) + "\n")
    notes = acceptance.compare_digitized(frames, tmp_path)
    assert len(notes) == 1 and "Fig. 3" in notes[0] and "PASS" in notes[0]
    shifted = [f"Fig. 3,position,x,mm,{t},{1000 * x + 30},synthetic" for t, x in zip(frame["time"][::50], frame["x"][::50])]
    (tmp_path / "synthetic.csv").write_text("figure,panel,signal,unit,time,value,digitizing_tool\n"
                                            + "\n".join(shifted) + "\n")
    assert "FAIL" in acceptance.compare_digitized(frames, tmp_path)[0]
