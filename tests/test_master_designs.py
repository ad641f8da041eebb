"""The closed-loop system of a design's two FMUs (harness.simulation.design_system), run by the generic master on fake
FMUs with the design FMUs' variable names (the real ones are built from designs/*.toml by build_fmu.py --design)."""
from __future__ import annotations

import numpy as np
import pytest

from harness.simulation.design_system import design_system, write_system
from harness.simulation.master import Master
from harness.simulation.ssd import read_ssd
from harness.simulation.system import load_system

from test_master import FakeFmu

N, M = 3, 2
A = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]]
B = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
K = [[4.0, 1.0, 0.0], [0.5, 2.0, 3.0]]


def law(x: list[float], x_ref: list[float], dx_ref: list[float]) -> list[float]:
    """u_j = -sum_i K_ji (x_i - x_ref_i) + sum_i dx_ref_i (a stand-in for the FSMC, same in fake and check)."""
    return [-sum(K[j][i] * (x[i] - x_ref[i]) for i in range(N)) + sum(dx_ref) for j in range(M)]


def derivative(x: list[float], u: list[float], w: list[float]) -> list[float]:
    """x' = A x + B u + w."""
    return [sum(A[i][k] * x[k] for k in range(N)) + sum(B[i][j] * u[j] for j in range(M)) + w[i] for i in range(N)]


def idx(name: str, count: int) -> list[str]:
    return [f"{name}[{i}]" for i in range(1, count + 1)]


def fake_controller() -> FakeFmu:
    names = tuple(idx("x", N) + idx("x_ref", N) + idx("dx_ref", N)
                  + [n for base in ("u", "u_eq", "u_sw", "u_fuzzy", "s", "phi") for n in idx(base, M)])

    def outputs(v):
        u = law([v[n] for n in idx("x", N)], [v[n] for n in idx("x_ref", N)], [v[n] for n in idx("dx_ref", N)])
        for j in range(M):
            v[f"u[{j + 1}]"] = v[f"u_eq[{j + 1}]"] = u[j]
            v[f"s[{j + 1}]"] = v[f"x[{j + 1}]"] - v[f"x_ref[{j + 1}]"]
    return FakeFmu(names, lambda v, t, h: None, outputs)


def fake_plant(x0: list[float]) -> FakeFmu:
    names = tuple(idx("u", M) + idx("w", N) + idx("x", N) + idx("dx", N))

    def state(v):
        return [v[n] for n in idx("x", N)], [v[n] for n in idx("u", M)], [v[n] for n in idx("w", N)]

    def step(v, t, h):  # explicit Euler over the step
        x, u, w = state(v)
        for i, d in enumerate(derivative(x, u, w)):
            v[f"x[{i + 1}]"] = x[i] + h * d

    def outputs(v):
        for i, d in enumerate(derivative(*state(v))):
            v[f"dx[{i + 1}]"] = d
    return FakeFmu(names, step, outputs, start=dict(zip(idx("x", N), x0)))


def test_design_system_structure() -> None:
    system = design_system("demo", N, M, plant_period=0.001, controller_period=0.004, units={"x": "m", "u": "V"})
    assert system.names == ("plant", "controller")
    assert [c.fmu for c in system.components] == ["demo_plant.fmu", "demo.fmu"]
    assert [c.ratio for c in system.components] == [1, 4] and system.step == 0.001
    assert [str(c) for c in system.connections] == ["plant.x[1] -> controller.x[1]", "plant.x[2] -> controller.x[2]",
                                                    "plant.x[3] -> controller.x[3]", "controller.u[1] -> plant.u[1]",
                                                    "controller.u[2] -> plant.u[2]"]
    assert system.signals == tuple(idx("x_ref", N) + idx("dx_ref", N) + idx("w", N))
    assert [str(i) for i in system.inputs][-1] == "w[3] -> plant.w[3]"
    names = [c.name for c in system.columns]
    assert names[0] == "time" and "x[3]" in names and "phi[2]" in names and "dx[1]" not in names
    assert system.units["x[2]"] == "m" and system.units["u_sw[1]"] == ""
    with pytest.raises(ValueError, match="1 <= m < n"):
        design_system("bad", 2, 2, 0.001)
    with pytest.raises(ValueError, match="not an integer multiple"):
        design_system("bad", 3, 1, 0.001, 0.0025)


@pytest.mark.parametrize("ratio", [1, 3])
def test_design_loop_on_fakes_matches_the_sampled_data_recurrence(ratio: int) -> None:
    """x_{k+1} = x_k + h (A x_k + B u_k + w_k), u_k = law(x, x_ref, dx_ref) at the controller's samples and held
    between them: the master's record equals this recurrence exactly."""
    h, steps, x0 = 0.01, 40, [1.0, -0.5, 0.25]
    system = design_system("demo", N, M, plant_period=h, controller_period=ratio * h)
    times = np.arange(steps + 1) * h
    rng = np.random.default_rng(7)
    signals = {name: rng.uniform(-1, 1, len(times)) for name in system.signals}
    master = Master(system, {"plant": fake_plant(x0), "controller": fake_controller()})
    rec = master.run(times, signals)
    assert rec.complete and rec.rows == steps + 1

    x, u, expected_x, expected_u = list(x0), [0.0] * M, [], []
    for k in range(steps + 1):
        if k % ratio == 0:
            u = law(x, [signals[n][k] for n in idx("x_ref", N)], [signals[n][k] for n in idx("dx_ref", N)])
        expected_x.append(list(x))
        expected_u.append(list(u))
        w = [signals[n][k] for n in idx("w", N)]
        x = [xi + h * d for xi, d in zip(x, derivative(x, u, w))]
    np.testing.assert_array_equal(np.column_stack([rec.columns[n] for n in idx("x", N)]), expected_x)
    np.testing.assert_array_equal(np.column_stack([rec.columns[n] for n in idx("u", M)]), expected_u)
    np.testing.assert_array_equal(rec.columns["w[2]"], signals["w[2]"])
    steps_taken = [e for e in master.fmus["controller"].log if e[0] == "step"]
    assert len(steps_taken) == len(range(0, steps, ratio)) and steps_taken[0] == ("step", 0.0, round(ratio * h, 12))


def test_design_system_written_as_toml_and_ssd(tmp_path) -> None:
    system = design_system("demo", N, M, plant_period=0.001, controller_period=0.002)
    toml, ssd = tmp_path / "demo.toml", tmp_path / "demo.ssd"
    assert write_system(system, toml, ssd) == [toml, ssd]
    assert load_system(toml) == system
    back = read_ssd(ssd)
    assert (back.connections, back.inputs, back.outputs, back.step) == (system.connections, system.inputs,
                                                                        system.outputs, system.step)
    assert [(c.name, c.fmu, c.ratio) for c in back.components] == [(c.name, c.fmu, c.ratio)
                                                                    for c in system.components]
