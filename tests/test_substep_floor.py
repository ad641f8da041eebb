"""bench/substep_floor.py: its fixed-step integrators converge at their orders and its table is printed."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

STUDY = Path(__file__).resolve().parents[1] / "bench" / "substep_floor.py"
SPEC = importlib.util.spec_from_file_location("substep_floor", STUDY)
floor = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(floor)


@pytest.mark.parametrize("name, order, substeps", [("RK4", 4, (2, 4)), ("Dormand-Prince 5", 5, (2, 4)),
                                                   ("DOP853", 8, (1, 2))])
def test_fixed_step_methods_converge_at_their_order(name: str, order: int, substeps: tuple[int, int]) -> None:
    # a wide friction knee (v_s = 1 m/s) makes the solution smooth, so halving the substeps must divide the
    # error by about 2^order; a mistyped tableau would not (DOP853 reaches rounding after two substeps)
    p, us = floor.table_i(), [0.4] * 4
    p["v_s"] = 1.0
    x_ref = floor.reference_positions(p, us)
    a, b, _ = floor.METHODS[name]
    errors = []
    for n in substeps:
        xs, evaluations = floor.fixed_step_positions(p, us, a, b, n)
        assert evaluations == len(b) * n * len(us)
        errors.append(float(np.max(np.abs(xs - x_ref))))
    observed = math.log2(errors[0] / errors[1])
    assert observed > order - 0.5, (errors, observed)


def test_table_and_verdict_are_printed(capsys) -> None:
    assert floor.main(["--steps", "6"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith(("RK4", "Dormand-Prince 5", "DOP853"))]
    assert len(rows) == sum(len(counts) for _, _, counts in floor.METHODS.values())
    assert "fewest evaluations per step within the target" in out


def test_bad_step_count_is_one_clear_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        floor.main(["--steps", "0"])
    assert exc.value.code == 2
    assert "--steps must be at least 1, got 0" in capsys.readouterr().err
