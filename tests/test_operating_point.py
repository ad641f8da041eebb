"""A design about a non-zero operating point ([operating_point] x, u of a design file, issue 20 item 1).

The example: a pendulum (unit mass on a massless rod of unit length, g = 9.81 m/s^2, viscous friction 0.5 N m s/rad)
theta'' = -g sin(theta) - 0.5 theta' + tau, held at theta = 0.5 rad by the constant torque tau_op = g sin(0.5);
linearised there, A = [[0, 1], [-g cos(0.5), -0.5]], B = [[0], [1]] describe the deviations. All numbers are ours,
made up for the test. The checks:

* the design file's operating point becomes the FMUs' x_op, u_op; the acceptance check's contract and law vs the
  oracle (random absolute inputs about x_op) pass;
* a scenario (x0 = 0.3 rad, reference x_ref = x_op, a torque step at 3 s): sample by sample the controller FMU's u
  is the oracle's law at the loop's state and the plant FMU's step the oracle's exact step of the deviation model;
  the oracle's own closed loop stays with the FMU loop over the whole run; the loop settles at 0.5 rad with
  u -> u_op (+ the torque step's compensation);
* the controller FMU on the nonlinear pendulum (integrated here by RK4) settles at 0.5 rad: a design about an
  operating point drops into a loop with the nonlinear plant;
* bad [operating_point] values are one line naming the file and key.

Short runs (6 s at 10 ms) prove the same as long ones here: the sliding pole is -4 1/s.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from build_cache import build_inputs, cached, key
from harness.design import load_design
from harness.design.accept import run_design_acceptance, sample_by_sample
from harness.design.scenario import load_design_scenario, run_design_scenario
from harness.errors import InputError
from harness.simulation.fmu import Fmu
from reference_data import design_oracle as oracle

ROOT = Path(__file__).resolve().parents[1]
G, FRICTION, THETA_OP = 9.81, 0.5, 0.5
TAU_OP = G * math.sin(THETA_OP)

PENDULUM = f"""
[design]
name = "pendulum_op"
description = "a pendulum held at 0.5 rad by a constant torque"
source = "made up for the test: unit mass and length, g = 9.81, friction 0.5, linearised at 0.5 rad"
[plant]
A = [[0.0, 1.0], [{-G * math.cos(THETA_OP)!r}, {-FRICTION!r}]]
B = [[0.0], [1.0]]
[sliding]
poles = [-4.0]
[bounds]
delta = [1.0, 0.0]
epsilon = 0.1
upsilon = [0.6]
[switching]
law = "robust"
phi_bl = [0.05]
[fuzzy]
law = "tanh"
u_Fm = [0.5]
sigma_phi = [0.1]
[limits]
u_max = [20.0]
[operating_point]
x = [{THETA_OP!r}, 0.0]
u = [{TAU_OP!r}]
"""

SCENARIO = """
[scenario]
name = "pendulum_op_step"
title = "pendulum from 0.3 rad to its operating point, torque step at 3 s"
source = "made up for the test"
design = "pendulum_op.toml"
duration = 6.0
plant_step = 0.005
controller_period = 0.01
[initial]
x0 = [0.3, 0.0]
[reference]
kind = "step"
value = [0.5, 0.0]
time = 0.0
[disturbance]
kind = "step"
value = [0.0, -0.5]
time = 3.0
"""


@pytest.fixture(scope="module")
def pendulum() -> Path:
    """A folder with pendulum_op.toml, its scenario and its two FMUs (linux64, FMI 2.0 and 3.0), built once."""

    def build(folder: Path) -> None:
        (folder / "pendulum_op.toml").write_text(PENDULUM, encoding="utf-8")
        (folder / "pendulum_op_step.toml").write_text(SCENARIO, encoding="utf-8")
        subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--design", str(folder / "pendulum_op.toml"),
                        "--dist", str(folder / "dist"), "--build-dir", str(folder / "build")], check=True,
                       capture_output=True, env=dict(os.environ, MINGW_CC="/nonexistent/x86_64-w64-mingw32-gcc"))

    return cached("operating-point", key(build_inputs(), [PENDULUM, SCENARIO]), build)


def test_the_design_carries_its_operating_point(pendulum: Path) -> None:
    design = load_design(pendulum / "pendulum_op.toml")
    np.testing.assert_array_equal(design.x_op, [THETA_OP, 0.0])
    np.testing.assert_array_equal(design.u_op, [TAU_OP])
    assert design.controller_parameters()["u_op"] == [TAU_OP]
    assert design.plant_parameters()["x0"] == [THETA_OP, 0.0]  # the plant starts at rest at the operating point
    own = oracle.load_design(pendulum / "pendulum_op.toml")
    np.testing.assert_array_equal(own.x_op, design.x_op)
    np.testing.assert_array_equal(own.u_op, design.u_op)
    dist = pendulum / "dist"
    results = run_design_acceptance(dist / "pendulum_op.fmu", dist / "pendulum_op_plant.fmu",
                                    pendulum / "pendulum_op.toml")
    assert [r.passed for r in results[:2]] == [True, True], [(r.name, r.summary) for r in results]
    # at rest at the operating point the FMU holds it with u = u_op; with x_op, u_op zeroed (a model about the
    # origin) the same state gets the tracking term -(CB)^-1 C A x_ref alone, which does not hold it
    at_op = {"x[1]": THETA_OP, "x[2]": 0.0, "x_ref[1]": THETA_OP, "x_ref[2]": 0.0}
    about_origin = float(-np.linalg.solve(design.CB, design.C @ design.A @ np.array([THETA_OP, 0.0]))[0])
    for name, starts, expected in (("op", {}, TAU_OP), ("zeroed", {"u_op[1]": 0.0, "x_op[1]": 0.0}, about_origin)):
        fmu = Fmu(dist / "pendulum_op.fmu", name)
        try:
            fmu.initialize(starts)
            fmu.set_values(at_op)
            assert fmu.get_values(["u[1]"])[0] == pytest.approx(expected, rel=1e-12, abs=0), name
        finally:
            fmu.close()
    assert abs(about_origin - TAU_OP) > 0.3
    fmu = Fmu(dist / "pendulum_op.fmu", "tracking")  # the tracking modes with an operating point: not yet supported
    try:
        with pytest.raises(InputError, match="tracking_mode 1 with a non-zero operating point"):
            fmu.initialize({"tracking_mode": 1})
    finally:
        fmu.close()


def test_closed_loop_about_the_operating_point_agrees_with_the_oracle(pendulum: Path) -> None:
    scenario = load_design_scenario(pendulum / "pendulum_op_step.toml")
    dist = pendulum / "dist"
    law, step = sample_by_sample(scenario, dist)
    print(f"sample by sample: law {law:.2e}, plant step {step:.2e}")
    assert law < 1e-9 and step < 1e-11
    rec = run_design_scenario(scenario, dist)
    assert rec.complete, rec.error
    own = oracle.load_design_scenario(pendulum / "pendulum_op_step.toml", designs=pendulum)
    model = own.law()
    ratio, T = own.ratio, own.plant_step * own.ratio
    N = own.steps // ratio
    x_ref, w = own.x_ref[::ratio][:N], own.w[::ratio][:N]
    perts = {tuple(v): oracle.Perturbation(np.zeros((2, 2)), np.zeros((2, 1)), np.array(v)) for v in w}
    traj = oracle.simulate(model, own.x0, T, N, perturbation=lambda k, t: perts[tuple(w[k])],
                           reference=lambda t: (x_ref[int(round(t / T))], np.zeros(2)))
    x_fmu = np.column_stack([rec.columns[f"x[{i}]"][::ratio][:N + 1] for i in (1, 2)])
    u_fmu = np.asarray(rec.columns["u[1]"][::ratio][:N])
    worst_x = float((np.abs(x_fmu - traj.x) / np.abs(x_fmu).max(axis=0)).max())
    worst_u = float(np.abs(u_fmu - traj.u[:, 0]).max() / np.abs(u_fmu).max())
    print(f"; whole run: x {worst_x:.2e}, u {worst_u:.2e}")
    assert worst_x < 1e-9 and worst_u < 1e-9
    t = np.asarray(rec.columns["time"][::ratio][:N])
    # before the torque step it settles at the operating point with u = u_op
    before, after = (t > 2.5) & (t < 3.0), t > 5.5
    assert np.abs(x_fmu[:N][before, 0] - THETA_OP).max() < 1e-4
    assert np.abs(u_fmu[before] - TAU_OP).max() < 1e-3
    # after the -0.5 N m step (w enters x2' like the torque) it rests inside the boundary layer (|s| < phi_bl: no
    # integral action, so an offset of the angle remains) at the deviation model's equilibrium,
    # 0 = A21 (theta - theta_op) + (u - u_op) + w2
    s = np.asarray(rec.columns["s[1]"][::ratio][:N])
    assert np.abs(s[after]).max() < 0.05 and np.abs(x_fmu[:N][after, 1]).max() < 1e-4
    balance = model.A[1, 0] * (x_fmu[:N][after, 0] - THETA_OP) + (u_fmu[after] - TAU_OP) - 0.5
    assert np.abs(balance).max() < 1e-3
    assert 1e-3 < np.abs(u_fmu[after] - TAU_OP - 0.5).max()  # the offset is visible in u
    assert x_fmu[0, 0] == 0.3  # x0 is absolute


def _pendulum_step(x: np.ndarray, tau: float, h: float, substeps: int = 10) -> np.ndarray:
    """The nonlinear pendulum theta'' = -g sin(theta) - 0.5 theta' + tau over h, tau held (classical RK4)."""
    def f(y: np.ndarray) -> np.ndarray:
        return np.array([y[1], -G * math.sin(y[0]) - FRICTION * y[1] + tau])

    dt = h / substeps
    for _ in range(substeps):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_the_controller_holds_the_nonlinear_pendulum_at_its_operating_point(pendulum: Path) -> None:
    """The controller FMU sampled every 10 ms against the nonlinear pendulum, from 0.1 rad (0.4 rad from the
    operating point, where sin is far from its linearisation): it settles at 0.5 rad, holding u = tau_op."""
    fmu = Fmu(pendulum / "dist" / "pendulum_op.fmu", "nonlinear")
    x, h, us, xs = np.array([0.1, 0.0]), 0.01, [], []
    try:
        fmu.initialize({})
        fmu.set_values({"x_ref[1]": THETA_OP, "x_ref[2]": 0.0})
        for k in range(500):
            fmu.set_values({"x[1]": float(x[0]), "x[2]": float(x[1])})
            u = fmu.get_values(["u[1]"])[0]
            fmu.call("doStep", k * h, h)
            x = _pendulum_step(x, u, h)
            us.append(u)
            xs.append(x[0])
    finally:
        fmu.close()
    print(f"theta(5 s) = {xs[-1]:.9f} rad, u(5 s) = {us[-1]:.9f} N m (tau_op = {TAU_OP:.9f})")
    assert abs(xs[-1] - THETA_OP) < 1e-5 and abs(us[-1] - TAU_OP) < 1e-3
    assert max(xs) < THETA_OP + 0.05  # no large overshoot: the sliding motion is first order at -4 1/s


@pytest.mark.parametrize("table, message", [
    ("x = [0.5]", "[operating_point] x: has 1 entries, must have 2"),
    ("u = [nan]", "[operating_point] u: entries must be finite"),
    ("u = [20.0]", "[operating_point] u: u[1] = 20 is not inside +-u_max = +-20"),
    ("u = [-25.0]", "[operating_point] u: u[1] = -25 is not inside +-u_max"),
    ("y = [1.0]", "[operating_point] unknown key 'y'"),
    ('[tracking]\nmode = "output"\nC_y = [[1.0, 0.0]]', "[operating_point]: not yet supported with [tracking] mode"),
])
def test_bad_operating_point_is_one_line(tmp_path: Path, table: str, message: str) -> None:
    text = PENDULUM.split("[operating_point]")[0] + f"[operating_point]\n{table}\n"
    if table.startswith("[tracking]"):  # a whole table after the pendulum's operating point
        text = PENDULUM + table + "\n"
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as caught:
        load_design(path)
    assert message in str(caught.value) and str(path) in str(caught.value) and "\n" not in str(caught.value)
