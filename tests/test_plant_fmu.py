"""The hydraulic-axis plant FMU against an independent scipy solution of its model equations.

    M dv/dt                   = A_p p_L - B_v v - F_c tanh(v/v_s) - G x - F_ext
    (A_p L / (4 beta)) dp_L/dt = Q_L - A_p v - C_ip p_L
    Q_L = C_d K_v u sqrt(max(P_s - sign(u) p_L, 0) / rho)
    x(0) = x0, v(0) = 0, p_L(0) = (G x0 + F_ext(0)) / A_p

The reference is integrated by solve_ivp (DOP853, rtol 1e-13) interval by interval with u and F_ext held, exactly
as the FMU's zero-order hold prescribes. The reference runs stay inside the stroke, where no end stop acts.
"""
from __future__ import annotations

import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from typing import Callable, Sequence

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmu_helpers import FMUInstance, model_description

STEP = 1e-3
N_STEPS = 2000  # 2 s at 1 ms
# Tolerances about ten times the worst error measured over the five scenarios (the FMU's own integration error: the
# reference is solved to rtol 1e-13). Measured: max|dx| 1.42e-10 m (chatter; 1.40e-10 m variable steps);
# max|dv| / max|v| 2.0e-7 (chatter, where max|v| is 0.022 m/s; 1.8e-8 steps, 4.8e-8 variable steps);
# max|dp_L| / max|p_L| 9.7e-8 (variable steps; 4.2e-8 chatter, the worst at 1 ms).
X_TOL = 1e-9  # m (7 x 1.42e-10)
V_RTOL = 2e-6  # of max |v| (10 x 2.0e-7)
P_RTOL = 1e-6  # of max |p_L| (10 x 9.7e-8)
RTOL_REF = 1e-13
ATOL_REF = (1e-14, 1e-13, 1e-5)  # x [m], v [m/s], p_L [Pa]
SEED = 442


def table_i() -> dict[str, float]:
    """The plant's parameter start values (Table I in SI, plus x0 and v_s) from its modelDescription.xml."""
    return {v.name: float(v.start) for v in model_description("hydraulic_axis").modelVariables
            if v.causality == "parameter"}


def sign(value: float) -> float:
    """sign(u) with sign(0) = 0."""
    return 1.0 if value > 0 else (-1.0 if value < 0 else 0.0)


def plant_rhs(p: dict[str, float], u: float, f_ext: float) -> Callable[[float, Sequence[float]], list[float]]:
    """The plant's state derivative (x, v, p_L) with u and F_ext held, as f(t, y) for solve_ivp.

    Constants are bound once: the chattering reference needs about a million evaluations."""
    area, damping, coulomb, stiffness, mass = p["A_p"], p["B_v"], p["F_c"], p["G"], p["M"]
    leakage, v_scale, supply = p["C_ip"], p["v_s"], p["P_s"]
    k_pressure = 4.0 * p["beta"] / (area * p["L"])  # 1 / (A_p L / (4 beta))
    valve = p["C_d"] * p["K_v"] * u
    rho = p["rho"]
    u_sign = sign(u)
    tanh, sqrt = math.tanh, math.sqrt

    def rhs(t: float, y: Sequence[float]) -> list[float]:
        x, v, p_l = y
        q_l = valve * sqrt(max(supply - u_sign * p_l, 0.0) / rho)  # C_d K_v u sqrt(max(P_s - sign(u) p_L, 0) / rho)
        dv = (area * p_l - damping * v - coulomb * tanh(v / v_scale) - stiffness * x - f_ext) / mass
        dp = k_pressure * (q_l - area * v - leakage * p_l)
        return [v, dv, dp]

    return rhs


def acceleration(p: dict[str, float], x: float, v: float, p_l: float, f_ext: float) -> tuple[float, float]:
    """dv/dt at a state, and the scale (sum of |force terms| / M) of its rounding error."""
    terms = (p["A_p"] * p_l, -p["B_v"] * v, -p["F_c"] * math.tanh(v / p["v_s"]), -p["G"] * x, -f_ext)
    return sum(terms) / p["M"], sum(abs(t) for t in terms) / p["M"]


def reference_trajectory(p: dict[str, float], us: Sequence[float], fs: Sequence[float],
                         hs: Sequence[float]) -> np.ndarray:
    """States (x, v, p_L) after each communication interval, solved interval by interval by DOP853."""
    x0 = p["x0"]
    y = np.array([x0, 0.0, (p["G"] * x0 + fs[0]) / p["A_p"]])
    t = 0.0
    out = np.empty((len(us), 3))
    for k, (u, f, h) in enumerate(zip(us, fs, hs)):
        sol = solve_ivp(plant_rhs(p, float(u), float(f)), (t, t + h), y, method="DOP853", rtol=RTOL_REF,
                        atol=ATOL_REF)
        assert sol.success, sol.message
        y = sol.y[:, -1]
        t = t + h
        out[k] = y
    return out


def fmu_trajectory(us: Sequence[float], fs: Sequence[float], hs: Sequence[float],
                   params: dict[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """FMU states (x, v, p_L) and a after each communication step, with u and F_ext set before each step."""
    out = np.empty((len(us), 3))
    acc = np.empty(len(us))
    with FMUInstance("hydraulic_axis") as fmu:
        fmu.initialize({**(params or {}), "F_ext": fs[0]})
        for k, (u, f, h) in enumerate(zip(us, fs, hs)):
            fmu.set(u=u, F_ext=f)
            fmu.do_step(h)
            out[k] = fmu.get_many(("x", "v", "p_L"))
            acc[k] = fmu.get("a")
        assert not fmu.errors(), fmu.errors()
    return out, acc


# ------------------------------------------------------------------------------------------------ scenarios


def fixed_step_scenarios() -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Input sequences (u, F_ext, h) at a 1 ms step, 2 s each."""
    t = np.arange(N_STEPS) * STEP
    zero = np.zeros(N_STEPS)
    steps = np.select([t < 0.1, t < 0.6, t < 1.2, t < 1.6], [0.0, 0.1, -0.15, 0.05], -0.08)
    return {
        "chatter": (0.16 * (-1.0) ** np.arange(N_STEPS), zero, np.full(N_STEPS, STEP)),
        "steps": (steps, zero, np.full(N_STEPS, STEP)),
        "sine": (0.2 * np.sin(2 * np.pi * t) + 0.05 * np.sin(2 * np.pi * 3.3 * t), zero, np.full(N_STEPS, STEP)),
        "load_3400N": (0.15 * np.sin(2 * np.pi * 0.5 * t) + 0.02, np.full(N_STEPS, 3400.0), np.full(N_STEPS, STEP)),
    }


def variable_step_scenario() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A seeded mix of step sizes from 1e-6 to 0.1 s (log-uniform, both extremes included) over ~1.5 s, with u
    from a sine plus a square wave and F_ext stepping from 0 to 3400 N at 0.7 s."""
    rng = np.random.default_rng(SEED)
    hs = [1e-6, 0.1, 1e-6, 1e-6]
    while sum(hs) < 1.5:
        hs.append(float(10.0 ** rng.uniform(-6.0, -1.0)))
    hs += [0.1, 1e-6]
    t = np.cumsum([0.0] + hs[:-1])
    us = 0.2 * np.sin(2 * np.pi * t) + 0.05 * np.sign(np.sin(2 * np.pi * 7 * t))
    fs = np.where(t < 0.7, 0.0, 3400.0)
    return us, fs, np.array(hs)


def _reference_job(job: tuple[str, dict[str, float], np.ndarray, np.ndarray, np.ndarray]) -> tuple[str, np.ndarray]:
    name, p, us, fs, hs = job
    return name, reference_trajectory(p, us, fs, hs)


@pytest.fixture(scope="module")
def references() -> dict[str, tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]]:
    """Every scenario with its scipy reference, computed once, on two processes (the chattering one is costly)."""
    p = table_i()
    scenarios = fixed_step_scenarios() | {"variable_steps": variable_step_scenario()}
    jobs = [(name, p, *seq) for name, seq in scenarios.items()]
    try:
        ctx = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
            results = dict(pool.map(_reference_job, jobs))
    except (ValueError, OSError):  # no fork on this platform: serially
        results = dict(map(_reference_job, jobs))
    return {name: (scenarios[name], results[name]) for name in scenarios}


# ------------------------------------------------------------------------------------------------ tests


@pytest.mark.parametrize("name", ["chatter", "steps", "sine", "load_3400N"])
def test_open_loop_matches_scipy(name: str, references: dict) -> None:
    """2 s at 1 ms: max |x_FMU - x_ref| < X_TOL, max |v_FMU - v_ref| < V_RTOL max |v_ref|, and p_L likewise."""
    (us, fs, hs), ref = references[name]
    p = table_i()
    assert hs.sum() >= 2.0 - 1e-9
    assert ref[:, 0].min() > 0.0 and ref[:, 0].max() < p["L"], "the comparison must stay inside the stroke"
    got, _ = fmu_trajectory(us, fs, hs)
    dx = np.abs(got[:, 0] - ref[:, 0]).max()
    dv = np.abs(got[:, 1] - ref[:, 1]).max()
    dp = np.abs(got[:, 2] - ref[:, 2]).max()
    print(f"{name}: max|dx| = {dx:.3g} m, max|dv| = {dv:.3g} m/s, max|dp_L| = {dp:.3g} Pa")
    assert dx < X_TOL, f"{name}: max |dx| = {dx:.3g} m"
    assert dv < V_RTOL * np.abs(ref[:, 1]).max(), f"{name}: max |dv| = {dv:.3g} m/s"
    assert dp < P_RTOL * np.abs(ref[:, 2]).max(), f"{name}: max |dp_L| = {dp:.3g} Pa"
    assert np.ptp(ref[:, 0]) > (1e-5 if name == "chatter" else 1e-2), "the scenario must move the piston"


def test_variable_step_sizes_match_scipy(references: dict) -> None:
    """A seeded mix of 1e-6 .. 0.1 s communication steps still matches the reference."""
    (us, fs, hs), ref = references["variable_steps"]
    p = table_i()
    assert hs.min() <= 1e-6 and hs.max() >= 0.1 and len(hs) > 100
    assert ref[:, 0].min() > 0.0 and ref[:, 0].max() < p["L"]
    got, _ = fmu_trajectory(us, fs, hs)
    dx = np.abs(got[:, 0] - ref[:, 0]).max()
    dv = np.abs(got[:, 1] - ref[:, 1]).max()
    dp = np.abs(got[:, 2] - ref[:, 2]).max()
    print(f"variable_steps ({len(hs)} steps): max|dx| = {dx:.3g} m, max|dv| = {dv:.3g} m/s, max|dp_L| = {dp:.3g} Pa")
    assert dx < X_TOL, f"max |dx| = {dx:.3g} m"
    assert dv < V_RTOL * np.abs(ref[:, 1]).max(), f"max |dv| = {dv:.3g} m/s"
    assert dp < P_RTOL * np.abs(ref[:, 2]).max(), f"max |dp_L| = {dp:.3g} Pa"


@pytest.mark.parametrize("x0, f0", [(0.144, 0.0), (0.3, 3400.0), (0.0, 0.0), (0.442, -500.0)])
def test_initial_state_balances_static_load(x0: float, f0: float) -> None:
    """x(0) = x0, v(0) = 0, p_L(0) = (G x0 + F_ext(0)) / A_p, hence a(0) = 0."""
    p = table_i()
    with FMUInstance("hydraulic_axis") as fmu:
        fmu.initialize({"x0": x0, "F_ext": f0})
        x, v, p_l, a = fmu.get_many(("x", "v", "p_L", "a"))
    assert x == x0 and v == 0.0
    assert p_l == pytest.approx((p["G"] * x0 + f0) / p["A_p"], rel=1e-14, abs=1e-9)
    assert abs(a) <= 1e-12 * (abs(p["A_p"] * p_l) + abs(f0) + p["G"] * x0) / p["M"] + 1e-300


def test_output_a_is_the_acceleration_formula_at_the_current_state() -> None:
    """a = (A_p p_L - B_v v - F_c tanh(v/v_s) - G x - F_ext) / M at each state, and follows F_ext at once."""
    p = table_i()
    t = np.arange(600) * STEP
    us = 0.3 * np.sin(2 * np.pi * 2 * t)
    fs = 1000.0 * np.sin(2 * np.pi * 1.5 * t)
    with FMUInstance("hydraulic_axis") as fmu:
        fmu.initialize({"F_ext": fs[0]})
        moving = 0
        for u, f in zip(us, fs):
            fmu.set(u=u, F_ext=f)
            fmu.do_step(STEP)
            x, v, p_l, a = fmu.get_many(("x", "v", "p_L", "a"))
            want, scale = acceleration(p, x, v, p_l, f)
            assert abs(a - want) <= 1e-12 * scale, (a, want)
            moving += abs(v) > 1e-3
            # direct feedthrough of F_ext, no step
            f_new = f + 777.0
            fmu.set(F_ext=f_new)
            a_new = fmu.get("a")
            want_new, scale_new = acceleration(p, x, v, p_l, f_new)
            assert abs(a_new - want_new) <= 1e-12 * scale_new
            assert a_new == pytest.approx(a - 777.0 / p["M"], rel=1e-9, abs=1e-9)
        assert moving > 100


def run_phase(fmu: FMUInstance, u: float, duration: float, h: float) -> np.ndarray:
    """Hold u for duration in steps of h; rows (x, v, p_L, a) after each step."""
    rows = []
    for _ in range(int(round(duration / h))):
        fmu.set(u=u)
        fmu.do_step(h)
        rows.append(fmu.get_many(("x", "v", "p_L", "a")))
    return np.array(rows)


def assert_physical(rows: np.ndarray, p: dict[str, float]) -> None:
    """Finite, inside the stroke, and the load pressure no beyond the supply pressure."""
    assert np.isfinite(rows).all(), "NaN/Inf in the plant outputs"
    assert rows[:, 0].min() >= 0.0 and rows[:, 0].max() <= p["L"], (rows[:, 0].min(), rows[:, 0].max())
    assert np.abs(rows[:, 2]).max() <= 1.0001 * p["P_s"]


@pytest.mark.parametrize("h", [1e-3, 0.05], ids=["1ms", "50ms"])
def test_end_stops_hold_the_piston_inside_the_stroke(h: float) -> None:
    """Driving hard (+-10 V) into L and then into 0: x stays in [0, L], rests exactly at the stop with v = 0
    (and a = 0) while pushed, leaves the stop when the valve reverses, and nothing becomes NaN/Inf."""
    p = table_i()
    with FMUInstance("hydraulic_axis") as fmu:
        fmu.initialize()
        up = run_phase(fmu, 10.0, 0.3, h)
        assert_physical(up, p)
        at_top = np.flatnonzero(up[:, 0] == p["L"])
        assert at_top.size > 0 and at_top[-1] == len(up) - 1, "the piston must reach and stay at x = L"
        first = at_top[0]
        assert (up[first:, 0] == p["L"]).all() and (up[first:, 1] == 0.0).all() and (up[first:, 3] == 0.0).all()
        down = run_phase(fmu, -10.0, 0.3, h)
        assert_physical(down, p)
        assert down[0, 0] < p["L"] and down[0, 1] < 0.0, "reversing the valve must leave the upper stop"
        at_bottom = np.flatnonzero(down[:, 0] == 0.0)
        assert at_bottom.size > 0 and at_bottom[-1] == len(down) - 1, "the piston must reach and stay at x = 0"
        first = at_bottom[0]
        assert (down[first:, 0] == 0.0).all() and (down[first:, 1] == 0.0).all()
        assert (down[first:, 3] == 0.0).all()
        back = run_phase(fmu, 10.0, 0.05, 1e-3)
        assert_physical(back, p)
        assert back[-1, 0] > 0.0 and back[-1, 1] > 0.0, "reversing must leave the lower stop"
        assert not fmu.errors(), fmu.errors()


def test_end_stop_within_one_long_step() -> None:
    """A single 0.5 s step that crosses the stop, and a start at x0 = L pushed further, stay at the stop."""
    p = table_i()
    with FMUInstance("hydraulic_axis") as fmu:
        fmu.initialize()
        rows = run_phase(fmu, 10.0, 0.5, 0.5)
        assert_physical(rows, p)
        assert rows[-1, 0] == p["L"] and rows[-1, 1] == 0.0
    with FMUInstance("hydraulic_axis") as fmu:
        fmu.initialize({"x0": p["L"]})
        rows = run_phase(fmu, 1.0, 0.2, 1e-3)
        assert_physical(rows, p)
        assert (rows[:, 0] == p["L"]).all() and (rows[:, 1] == 0.0).all()


def test_model_structure() -> None:
    """x, v, p_L depend on no input (states); a depends on F_ext only (direct feedthrough of the load); x_spool on u
    (the ideal valve's spool is u / valve_u_rated; with the valve stage it is a state). The dependencies name the
    continuous states of Model Exchange too (the knowns of Continuous-Time Mode): each state itself, and a on all
    three."""
    md = model_description("hydraulic_axis")
    deps = {o.variable.name: {d.name for d in o.dependencies if d.causality == "input"} for o in md.outputs}
    assert deps == {"x": set(), "v": set(), "p_L": set(), "a": {"F_ext"}, "x_spool": {"u"}}
    states = {o.variable.name: {d.name for d in o.dependencies if d.causality != "input"} for o in md.outputs}
    assert states == {"x": {"x"}, "v": {"v"}, "p_L": {"p_L"}, "a": {"x", "v", "p_L"}, "x_spool": set()}
