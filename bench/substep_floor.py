"""How few right-hand-side evaluations per 1 ms step keep the plant within 1e-9 m on the chattering input.

    python bench/substep_floor.py [--steps N]

The input is u = -0.16, +0.16, -0.16, ... V, alternating every 1 ms communication step (2 s by default): the worst
case of bench/bench_fmu.c and of tests/test_plant_fmu.py, and what the literal FSMC does at 1 ms in its limit
cycle. The plant equations are those of fmu_src/hydraulic_axis/model.c, with the Table I defaults read from
fmu_src/hydraulic_axis/model.toml; the piston stays inside the stroke, so no end stop acts.

Each explicit Runge-Kutta method (the classical RK4, and scipy's Dormand-Prince 5 and DOP853 tableaux) runs with n
equal substeps per communication step. For each n the table prints the right-hand-side evaluations per step and
max |x - x_ref| over the run; x_ref is solve_ivp (DOP853, rtol 1e-13) interval by interval, as in the plant tests.
The last line names the fewest evaluations per step that met 1e-9 m. This is a study of the floor that the FMU's
adaptive pair works against, not a test and not a timing.

Why there is a floor: the friction F_c tanh(v/v_s) has poles at v = +-i (pi/2) v_s. On this input the velocity
crosses zero once per step at |dv/dt| = 10.5 to 13.2 m/s^2 (measured over these 2 s), so the solution has
complex-time singularities about (pi/2) v_s / |dv/dt| = 120 to 150 us from the real axis. Every polynomial
(Runge-Kutta) step must stay well inside that radius, whatever its order.
"""
from __future__ import annotations

import argparse
import math
import sys
import tomllib
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp
from scipy.integrate._ivp.rk import DOP853, RK45

ROOT = Path(__file__).resolve().parents[1]
MODEL_TOML = ROOT / "fmu_src" / "hydraulic_axis" / "model.toml"
STEP = 1e-3  # s, communication step
U_AMPLITUDE = 0.16  # V
X_TARGET = 1e-9  # m, the plant's accuracy requirement
Rhs = Callable[[Sequence[float]], tuple[float, float, float]]

RK4_TABLEAU = (np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]], dtype=float),
               np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]))
METHODS = {  # name: (A, b, substep counts to try)
    "RK4": (*RK4_TABLEAU, (12, 16, 20, 24, 32)),
    "Dormand-Prince 5": (RK45.A, RK45.B, (8, 10, 12, 14, 16)),
    "DOP853": (DOP853.A, DOP853.B, (4, 6, 8, 10, 12)),
}


def table_i() -> dict[str, float]:
    """Start values of the plant's parameters from its single source of truth, model.toml."""
    spec = tomllib.loads(MODEL_TOML.read_text())
    return {v["name"]: float(v["start"]) for v in spec["variable"] if v["causality"] == "parameter"}


def plant_rhs(p: dict[str, float], u: float) -> Rhs:
    """d(x, v, p_L)/dt with u held and F_ext = 0: the equations of model.c inside the stroke, where the pressure drop
    across the valve stays far above dp_t (so the orifice law is the plain square root)."""
    area, damping, coulomb, stiffness, inv_mass = p["A_p"], p["B_v"], p["F_c"], p["G"], 1.0 / p["M"]
    leakage, v_scale, supply = p["C_ip"], p["v_s"], p["P_s"]
    k_pressure = 4.0 * p["beta"] / (area * p["L"])
    valve = p["C_d"] * p["K_v"] * u / math.sqrt(p["rho"])
    u_sign = 1.0 if u > 0 else -1.0
    tanh, sqrt = math.tanh, math.sqrt

    def rhs(y: Sequence[float]) -> tuple[float, float, float]:
        x, v, p_l = y
        force = area * p_l - damping * v - coulomb * tanh(v / v_scale) - stiffness * x
        return v, force * inv_mass, k_pressure * (valve * sqrt(supply - u_sign * p_l) - area * v - leakage * p_l)

    return rhs


def initial_state(p: dict[str, float]) -> list[float]:
    """At rest at x0, with the pressure balancing the spring: p_L(0) = G x0 / A_p."""
    return [p["x0"], 0.0, p["G"] * p["x0"] / p["A_p"]]


def inputs(n_steps: int) -> list[float]:
    """The chattering input, -0.16 V on even steps and +0.16 V on odd ones."""
    return [U_AMPLITUDE if k % 2 else -U_AMPLITUDE for k in range(n_steps)]


def reference_positions(p: dict[str, float], us: Sequence[float]) -> np.ndarray:
    """x after each step from solve_ivp (DOP853, rtol 1e-13), restarted at every step as the zero-order hold says."""
    y, xs = initial_state(p), np.empty(len(us))
    for k, u in enumerate(us):
        rhs = plant_rhs(p, u)
        sol = solve_ivp(lambda t, s: rhs(s), (k * STEP, (k + 1) * STEP), y, method="DOP853", rtol=1e-13,
                        atol=(1e-14, 1e-13, 1e-5))
        y = list(sol.y[:, -1])
        xs[k] = y[0]
    return xs


def fixed_step_positions(p: dict[str, float], us: Sequence[float], a: np.ndarray, b: np.ndarray,
                         substeps: int) -> tuple[np.ndarray, int]:
    """x after each step from an explicit Runge-Kutta tableau (a, b) with `substeps` equal substeps per step;
    also returns the number of right-hand-side evaluations."""
    stages, h = len(b), STEP / substeps
    a_rows = [list(map(float, a[s, :s])) for s in range(stages)]
    weights = list(map(float, b))
    y, xs, evaluations = initial_state(p), np.empty(len(us)), 0
    for k, u in enumerate(us):
        rhs = plant_rhs(p, u)
        for _ in range(substeps):
            slopes: list[tuple[float, float, float]] = []
            for row in a_rows:
                point = [y[i] + h * sum(c * slope[i] for c, slope in zip(row, slopes)) for i in range(3)]
                slopes.append(rhs(point))
            y = [y[i] + h * sum(w * slope[i] for w, slope in zip(weights, slopes)) for i in range(3)]
            evaluations += stages
        xs[k] = y[0]
    return xs, evaluations


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="communication steps of 1 ms (default 2000)")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error(f"--steps must be at least 1, got {args.steps}")
    p, us = table_i(), inputs(args.steps)
    x_ref = reference_positions(p, us)
    print(f"u alternating +-{U_AMPLITUDE} V every {STEP * 1e3:g} ms, {args.steps} steps; "
          f"target max|dx| < {X_TARGET:g} m")
    print(f"{'method':<18}{'substeps':>9}{'evals/step':>12}{'max|dx| [m]':>14}")
    best: tuple[float, str] | None = None
    for name, (a, b, counts) in METHODS.items():
        for substeps in counts:
            xs, evaluations = fixed_step_positions(p, us, a, b, substeps)
            per_step, error = evaluations / args.steps, float(np.max(np.abs(xs - x_ref)))
            print(f"{name:<18}{substeps:>9}{per_step:>12.0f}{error:>14.2e}")
            if error < X_TARGET and (best is None or per_step < best[0]):
                best = (per_step, f"{name} with {substeps} substeps")
    print("fewest evaluations per step within the target: " +
          (f"{best[0]:.0f} ({best[1]})" if best else "none of those tried"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
