#!/usr/bin/env python3
"""Independent numerical oracle for the SMC/FSMC closed loop of one electrohydraulic axis.

Written from the paper (Ha, Nguyen, Rye, Durrant-Whyte, IEEE Trans. Ind. Electron. 48(1), 2001) and the plant
equations of the project brief, in plain numpy/scipy. It shares no code with fmu_src/ or harness/ (it reads only
reference_data/paper.toml for Table I and the design constants, and harness/scenarios/*.toml for the scenario
definitions, which are data).

Plant (state x, v, p_L):
    M dv/dt              = A_p p_L - B_v v - F_c tanh(v/v_s) - G x - F_ext
    (A_p L/(4 beta)) dp_L/dt = Q_L - A_p v - C_ip p_L
    Q_L                  = C_d K_v u sqrt(max(P_s - sign(u) p_L, 0)/rho)
    x(0) = x0, v(0) = 0, p_L(0) = (G x0 + F_ext(0))/A_p; inelastic end stops at x = 0 and x = L.
integrated between communication points by solve_ivp(DOP853, rtol=1e-12, atol=ATOL) with u, F_ext held.

Controller ((32)-(36)): e = (x - x_ref, v - v_ref, a - a_ref), s = e3 + c2 e2 + c1 e1,
    u_eq    = (a1 x + (a2 - c1) v + (a3 - c2) a + c1 v_ref + c2 a_ref)/b           (34)
    K_E     = [-a1, c1 - a2, c2 - a3]/b                                              (33)
    u_sw    = -(v_bound + sum_i (delta_i + eps |K_E,i|) |e_i|)/(1 - eps) * sgn(b s)  (35)
              (sgn(b s) -> sat(s/phi_bl) when phi_bl > 0)
    u_fuzzy = -u_Fm tanh(b s/sigma_t) (fuzzy_mode 1, (36)) or 0 (fuzzy_mode 0)
    u       = clip(u_eq + u_sw + u_fuzzy, -u_max, u_max)

Master (communication step h, controller period n h), at t_k = k h, k = 0..N:
    F_ext(t_k) is applied to the plant; outputs x, v, a (= dv/dt at the state with F_ext(t_k)), p_L are read;
    if k % n == 0 the controller samples x_ref(t_k), v_ref(t_k), a_ref(t_k), x, v, a and computes u (held);
    the row at t_k is recorded; if k < N the plant advances from t_k to t_k + h with u and F_ext(t_k) held.

Run `.venv/bin/python reference_data/oracle.py` to regenerate reference_data/oracle/*.csv (about a minute on one
core); `--quick` runs short versions of every case into a temporary or given directory (used by the tests).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import math
import sys
import time as _time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.integrate import solve_ivp

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PAPER_TOML = HERE / "paper.toml"
SCENARIO_DIR = ROOT / "harness" / "scenarios"
OUT_DIR = HERE / "oracle"

COLUMNS: tuple[str, ...] = (
    "time", "x_ref", "v_ref", "a_ref", "F_ext", "x", "v", "a", "p_L", "u", "u_eq", "u_sw", "u_fuzzy", "s",
)
UNITS: dict[str, str] = {
    "time": "s", "x_ref": "m", "v_ref": "m/s", "a_ref": "m/s2", "F_ext": "N", "x": "m", "v": "m/s", "a": "m/s2",
    "p_L": "Pa", "u": "V", "u_eq": "V", "u_sw": "V", "u_fuzzy": "V", "s": "m/s2",
}
RTOL = 1e-12
ATOL = (1e-14, 1e-13, 1e-5)  # x [m], v [m/s], p_L [Pa]
CSV_FORMAT = "%.12g"  # 12 significant digits: the integration (rtol 1e-12) is not more accurate than that


# ----------------------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class PlantParams:
    """Table I in SI units plus the friction smoothing scale v_s (not in the paper)."""

    A_p: float
    B_v: float
    C_d: float
    F_c: float
    G: float
    M: float
    C_ip: float
    K_v: float
    P_s: float
    L: float
    beta: float
    rho: float
    v_s: float = 1.0e-3

    @classmethod
    def from_paper(cls, path: Path = PAPER_TOML) -> "PlantParams":
        """Read the SI values of Table I from paper.toml ([[table_I]] rows keyed by symbol)."""
        with open(path, "rb") as fh:
            rows = {r["symbol"]: float(r["si_value"]) for r in tomllib.load(fh)["table_I"]}
        return cls(A_p=rows["A"], B_v=rows["B"], C_d=rows["C_d"], F_c=rows["F_c"], G=rows["G"], M=rows["M"],
                   C_ip=rows["C_ip"], K_v=rows["K"], P_s=rows["P_S"], L=rows["L"], beta=rows["beta"],
                   rho=rows["rho"])


def nominal_coefficients(p: PlantParams) -> tuple[float, float, float, float]:
    """Return (a1_hat, a2_hat, a3_hat, b_hat) of (29) computed by (30) from the plant parameters (P_L = 0)."""
    k = 4.0 * p.beta / (p.A_p * p.L)
    a1 = k * p.C_ip / p.M * p.G
    a2 = 4.0 * p.beta / p.L * p.A_p / p.M + k * p.C_ip / p.M * p.B_v + p.G / p.M
    a3 = k * p.C_ip + p.B_v / p.M
    b = 4.0 * p.beta / p.L * p.C_d / p.M * p.K_v * math.sqrt(p.P_s / p.rho)
    return a1, a2, a3, b


@dataclass(frozen=True)
class ControllerParams:
    """Constants of the control law (32)-(36) plus the boundary layer phi_bl and the saturation u_max."""

    c1: float
    c2: float
    a1: float
    a2: float
    a3: float
    b: float
    delta: tuple[float, float, float]
    epsilon: float
    v_bound: float
    u_Fm: float
    sigma_t: float
    phi_bl: float
    u_max: float
    fuzzy_mode: int

    @classmethod
    def from_paper(cls, plant: PlantParams, fuzzy_mode: int, phi_bl: float, path: Path = PAPER_TOML,
                   u_max: float = 10.0) -> "ControllerParams":
        """Design constants of Section III-C from paper.toml; a_i_hat, b_hat by (30); delta_i = 0.3 a_i_hat/b_hat."""
        if fuzzy_mode not in (0, 1):
            raise ValueError(f"fuzzy_mode must be 0 (SMC) or 1 (FSMC, (36)), got {fuzzy_mode}")
        if phi_bl < 0.0:
            raise ValueError(f"phi_bl must be >= 0, got {phi_bl}")
        with open(path, "rb") as fh:
            d = tomllib.load(fh)["design"]
        a1, a2, a3, b = nominal_coefficients(plant)
        if b <= 0.0:
            raise ValueError("b_hat must be positive")
        return cls(c1=float(d["c1"]["value"]), c2=float(d["c2"]["value"]), a1=a1, a2=a2, a3=a3, b=b,
                   delta=(0.3 * a1 / b, 0.3 * a2 / b, 0.3 * a3 / b), epsilon=float(d["epsilon"]["value"]),
                   v_bound=float(d["v"]["value"]), u_Fm=float(d["u_Fm"]["value"]),
                   sigma_t=float(d["sigma_t"]["value"]), phi_bl=float(phi_bl), u_max=float(u_max),
                   fuzzy_mode=int(fuzzy_mode))


def control_law(c: ControllerParams, x_ref: float, v_ref: float, a_ref: float, x: float, v: float,
                a: float) -> tuple[float, float, float, float, float]:
    """Return (u, u_eq, u_sw, u_fuzzy, s) of (32)-(36) for one sample; u = clip(u_eq+u_sw+u_fuzzy, +-u_max).

    sgn(0) = 0; with phi_bl > 0 the switching sign is sat(s/phi_bl) = clip(s/phi_bl, -1, 1).
    """
    e = (x - x_ref, v - v_ref, a - a_ref)
    s = e[2] + c.c2 * e[1] + c.c1 * e[0]
    u_eq = (c.a1 * x + (c.a2 - c.c1) * v + (c.a3 - c.c2) * a + c.c1 * v_ref + c.c2 * a_ref) / c.b
    k_e = (-c.a1 / c.b, (c.c1 - c.a2) / c.b, (c.c2 - c.a3) / c.b)
    gain = (c.v_bound + sum((c.delta[i] + c.epsilon * abs(k_e[i])) * abs(e[i]) for i in range(3))) / (1.0 - c.epsilon)
    if c.phi_bl > 0.0:
        switch = min(1.0, max(-1.0, s / c.phi_bl))
    else:
        bs = c.b * s
        switch = 1.0 if bs > 0.0 else (-1.0 if bs < 0.0 else 0.0)
    u_sw = -gain * switch
    u_fuzzy = -c.u_Fm * math.tanh(c.b * s / c.sigma_t) if c.fuzzy_mode == 1 else 0.0
    u = min(c.u_max, max(-c.u_max, u_eq + u_sw + u_fuzzy))
    return u, u_eq, u_sw, u_fuzzy, s


# ----------------------------------------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class Scenario:
    """The parts of a harness/scenarios/*.toml file the closed loop needs."""

    name: str
    duration: float
    plant_step: float
    controller_period: float
    reference: dict
    load: dict
    x0: float

    @classmethod
    def from_toml(cls, path: Path) -> "Scenario":
        """Parse a scenario file; only reference kinds 'step'/'square' and load kinds 'none'/'cutting_stroke'."""
        with open(path, "rb") as fh:
            d = tomllib.load(fh)
        sc = cls(name=d["scenario"]["name"], duration=float(d["scenario"]["duration"]),
                 plant_step=float(d["scenario"]["plant_step"]),
                 controller_period=float(d["scenario"]["controller_period"]), reference=dict(d["reference"]),
                 load=dict(d.get("load", {"kind": "none"})), x0=float(d["plant"]["x0"]))
        if sc.reference["kind"] not in ("step", "square"):
            raise ValueError(f"{path}: unsupported reference kind {sc.reference['kind']!r}")
        if sc.load["kind"] not in ("none", "cutting_stroke"):
            raise ValueError(f"{path}: unsupported load kind {sc.load['kind']!r}")
        return sc

    @classmethod
    def named(cls, name: str) -> "Scenario":
        """Load harness/scenarios/<name>.toml."""
        return cls.from_toml(SCENARIO_DIR / f"{name}.toml")

    def n_controller(self) -> int:
        """Controller period as an integer number of plant steps (must divide exactly)."""
        n = round(self.controller_period / self.plant_step)
        if n < 1 or abs(n * self.plant_step - self.controller_period) > 1e-9 * self.controller_period:
            raise ValueError(f"{self.name}: controller_period is not an integer multiple of plant_step")
        return n

    def x_ref(self, t: float) -> float:
        """Step: `final` for t >= 0. Square: `high`/`low` alternating every period/2, first half at `high`
        when start_high (the level changes at t = m*period/2; a 1e-9 relative guard absorbs rounding of k*h)."""
        r = self.reference
        if r["kind"] == "step":
            return float(r["final"])
        half = float(r["period"]) / 2.0
        m = math.floor(t / half * (1.0 + 1e-12) + 1e-9)
        first, second = (float(r["high"]), float(r["low"])) if r.get("start_high", True) else (float(r["low"]), float(r["high"]))
        return first if m % 2 == 0 else second

    def f_ext(self, t: float) -> float:
        """'none': 0. 'cutting_stroke': `force` while x_ref(t) is at `high`, else 0."""
        if self.load["kind"] == "none":
            return 0.0
        return float(self.load["force"]) if self.x_ref(t) == float(self.reference["high"]) else 0.0


# ----------------------------------------------------------------------------------------------- plant
class Plant:
    """The hydraulic axis with inelastic end stops; mode 0 free, -1 resting on x = 0, +1 resting on x = L."""

    def __init__(self, p: PlantParams, x0: float, f0: float) -> None:
        if not 0.0 <= x0 <= p.L:
            raise ValueError(f"x0 = {x0} outside the stroke [0, {p.L}]")
        self.p = p
        self.y = np.array([x0, 0.0, (p.G * x0 + f0) / p.A_p])
        self.mode = 0
        self.n_rhs = 0
        self._update_mode(f0)

    # net force on the piston at rest (friction tanh(0) = 0)
    def _net_rest(self, y: Sequence[float], f: float) -> float:
        return self.p.A_p * y[2] - self.p.G * y[0] - f

    def _flow(self, u: float, pl: float) -> float:
        p = self.p
        sg = 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)
        return p.C_d * p.K_v * u * math.sqrt(max(p.P_s - sg * pl, 0.0) / p.rho)

    def _rhs_free(self, t: float, y: np.ndarray, u: float, f: float) -> list[float]:
        self.n_rhs += 1
        p = self.p
        x, v, pl = y
        dv = (p.A_p * pl - p.B_v * v - p.F_c * math.tanh(v / p.v_s) - p.G * x - f) / p.M
        dp = 4.0 * p.beta / (p.A_p * p.L) * (self._flow(u, pl) - p.A_p * v - p.C_ip * pl)
        return [v, dv, dp]

    def _rhs_stop(self, t: float, y: np.ndarray, u: float, f: float) -> list[float]:
        self.n_rhs += 1
        p = self.p
        dp = 4.0 * p.beta / (p.A_p * p.L) * (self._flow(u, y[2]) - p.C_ip * y[2])
        return [0.0, 0.0, dp]

    def _update_mode(self, f: float) -> None:
        """Enter a stop when at/over it and moving or pushed into it; leave it when pushed away."""
        x, v = self.y[0], self.y[1]
        net = self._net_rest(self.y, f)
        if self.mode == 0:
            if x <= 0.0 and (v < 0.0 or (v == 0.0 and net <= 0.0)):
                self.mode, self.y[0], self.y[1] = -1, 0.0, 0.0
            elif x >= self.p.L and (v > 0.0 or (v == 0.0 and net >= 0.0)):
                self.mode, self.y[0], self.y[1] = 1, self.p.L, 0.0
        elif (self.mode == -1 and net > 0.0) or (self.mode == 1 and net < 0.0):
            self.mode = 0

    def acceleration(self, f: float) -> float:
        """dv/dt at the current state with external force f (0 while resting on a stop)."""
        if self.mode != 0:
            return 0.0
        return self._rhs_free(0.0, self.y, 0.0, f)[1]

    def _reach_bound(self, h: float, f: float) -> float:
        """Generous bound on |x(t) - x(t0)| over a step h (|a| bounded by the largest force terms, x2)."""
        p = self.p
        a_max = 2.0 * (p.A_p * max(abs(self.y[2]), p.P_s) + p.B_v * abs(self.y[1]) + p.F_c + p.G * p.L + abs(f)) / p.M
        return abs(self.y[1]) * h + 0.5 * a_max * h * h

    def advance(self, t0: float, h: float, u: float, f: float) -> None:
        """Integrate from t0 to t0 + h with u and f held, handling end-stop impacts and releases as events."""
        self._update_mode(f)
        t, t1 = t0, t0 + h
        for _ in range(100):
            if t >= t1:
                return
            if self.mode == 0:
                events = None
                if min(self.y[0], self.p.L - self.y[0]) <= 10.0 * self._reach_bound(t1 - t, f) + 1e-9:
                    ev_lo = lambda tt, y, *a: y[0]
                    ev_hi = lambda tt, y, *a: y[0] - self.p.L
                    ev_lo.terminal, ev_lo.direction = True, -1.0
                    ev_hi.terminal, ev_hi.direction = True, 1.0
                    events = [ev_lo, ev_hi]
                sol = solve_ivp(self._rhs_free, (t, t1), self.y, method="DOP853", rtol=RTOL, atol=ATOL,
                                args=(u, f), events=events)
            else:
                ev_rel = lambda tt, y, *a: self._net_rest(y, f)
                ev_rel.terminal, ev_rel.direction = True, (1.0 if self.mode == -1 else -1.0)
                sol = solve_ivp(self._rhs_stop, (t, t1), self.y, method="DOP853", rtol=RTOL, atol=ATOL,
                                args=(u, f), events=[ev_rel])
            if not sol.success:
                raise RuntimeError(f"solve_ivp failed at t = {t}: {sol.message}")
            self.y = np.array(sol.y[:, -1])
            if sol.status == 1:  # an event ended the integration
                t = float(sol.t[-1])
                if self.mode == 0:
                    self.y[0] = 0.0 if self.y[0] < 0.5 * self.p.L else self.p.L
                    self.y[1] = 0.0
                    net = self._net_rest(self.y, f)
                    lower = self.y[0] == 0.0
                    self.mode = (-1 if net <= 0.0 else 0) if lower else (1 if net >= 0.0 else 0)
                else:
                    self.mode = 0
            else:
                t = t1
        raise RuntimeError("too many end-stop events in one step")


# ----------------------------------------------------------------------------------------------- master loop
def simulate(scenario: Scenario, ctrl: ControllerParams, plant_params: PlantParams, duration: float | None = None,
             record_every: int = 1) -> np.ndarray:
    """Run the closed loop with the master semantics of the module docstring; return rows k = 0, r, 2r, ..., N
    (r = record_every, plus the last row N) with the columns COLUMNS."""
    h = scenario.plant_step
    n = scenario.n_controller()
    t_end = scenario.duration if duration is None else duration
    n_steps = int(round(t_end / h))
    plant = Plant(plant_params, scenario.x0, scenario.f_ext(0.0))
    rows: list[list[float]] = []
    ctrl_out = (0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(n_steps + 1):
        t = k * h
        xr, vr, ar = scenario.x_ref(t), 0.0, 0.0
        f = scenario.f_ext(t)
        plant._update_mode(f)
        x, v, pl = float(plant.y[0]), float(plant.y[1]), float(plant.y[2])
        a = plant.acceleration(f)
        if k % n == 0:
            ctrl_out = control_law(ctrl, xr, vr, ar, x, v, a)
        if k % record_every == 0 or k == n_steps:
            rows.append([t, xr, vr, ar, f, x, v, a, pl, *ctrl_out])
        if k < n_steps:
            plant.advance(t, h, ctrl_out[0], f)
    return np.array(rows)


# ----------------------------------------------------------------------------------------------- cases / files
@dataclass(frozen=True)
class Case:
    """One oracle file: a scenario, a controller (smc: fuzzy_mode 0, fsmc: fuzzy_mode 1) and a boundary layer."""

    scenario: str
    controller: str
    phi_bl: float
    duration: float | None = None  # None: the scenario's duration
    record_every: int = 1

    @property
    def variant(self) -> str:
        """'bl<phi_bl>' with '.' written as 'p', e.g. bl0, bl0p5, bl50."""
        return "bl" + f"{self.phi_bl:g}".replace(".", "p")

    @property
    def filename(self) -> str:
        """<scenario>_<controller>_<variant>.csv"""
        return f"{self.scenario}_{self.controller}_{self.variant}.csv"


PHI_BL_1MS = 50.0  # m/s2; see reference_data/README.md ("Why phi_bl = 50 m/s2")
CASES: tuple[Case, ...] = (
    Case("free_motion", "smc", PHI_BL_1MS),
    Case("free_motion", "fsmc", PHI_BL_1MS),
    Case("digging", "smc", PHI_BL_1MS),
    Case("digging", "fsmc", PHI_BL_1MS),
    Case("free_motion_fine", "smc", 0.0, duration=0.3, record_every=10),
    Case("free_motion_fine", "fsmc", 0.0, duration=0.3, record_every=10),
)
QUICK_DURATION = {"free_motion": 0.05, "digging": 0.05, "free_motion_fine": 0.005}


def header_lines(case: Case, scenario: Scenario, ctrl: ControllerParams, plant: PlantParams, duration: float,
                 elapsed: float) -> list[str]:
    """The '# ' comment block written above the column names of an oracle CSV."""
    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    pp = ", ".join(f"{k}={getattr(plant, k)!r}" for k in plant.__dataclass_fields__)
    cp = ", ".join(f"{k}={getattr(ctrl, k)!r}" for k in ctrl.__dataclass_fields__)
    return [
        "generated by reference_data/oracle.py (independent numpy/scipy oracle; no FMU or harness code)",
        f"date {now}; wall time {elapsed:.1f} s",
        f"scenario {case.scenario} (harness/scenarios/{case.scenario}.toml); controller {case.controller} "
        f"(fuzzy_mode {ctrl.fuzzy_mode}); variant {case.variant} (phi_bl = {ctrl.phi_bl!r} m/s2)",
        f"plant_step {scenario.plant_step!r} s; controller_period {scenario.controller_period!r} s; "
        f"duration {duration!r} s; rows recorded every {case.record_every} plant step(s)",
        f"reference {scenario.reference}; load {scenario.load}; x0 {scenario.x0!r} m",
        f"plant (Table I, SI) {pp}",
        f"controller {cp}",
        f"integration solve_ivp DOP853 rtol={RTOL!r} atol={ATOL!r} between communication points, u and F_ext held",
        "semantics: at t_k F_ext(t_k) is applied, x,v,a(with F_ext(t_k)),p_L read; controller samples when "
        "k % n == 0 (outputs held); row recorded; plant advances by plant_step",
        "units " + ", ".join(f"{c} [{UNITS[c]}]" for c in COLUMNS),
    ]


def write_csv(path: Path, data: np.ndarray, header: list[str]) -> None:
    """Write `data` (columns COLUMNS) as CSV with the '# ' header block and CSV_FORMAT numbers."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        for line in header:
            fh.write(f"# {line}\n")
        fh.write(",".join(COLUMNS) + "\n")
        np.savetxt(fh, data, fmt=CSV_FORMAT, delimiter=",")


def run_case(case: Case, out_dir: Path, quick: bool = False) -> tuple[Path, float]:
    """Simulate one case and write out_dir/<case.filename>; return (path, wall time in s)."""
    plant = PlantParams.from_paper()
    scenario = Scenario.named(case.scenario)
    ctrl = ControllerParams.from_paper(plant, fuzzy_mode=0 if case.controller == "smc" else 1, phi_bl=case.phi_bl)
    duration = QUICK_DURATION[case.scenario] if quick else (case.duration or scenario.duration)
    t0 = _time.perf_counter()
    data = simulate(scenario, ctrl, plant, duration=duration, record_every=case.record_every)
    elapsed = _time.perf_counter() - t0
    path = out_dir / case.filename
    write_csv(path, data, header_lines(case, scenario, ctrl, plant, duration, elapsed))
    return path, elapsed


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: regenerate all oracle CSVs (or short --quick versions) and print the wall time of each."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (tests); default output dir is then required")
    ap.add_argument("--out", type=Path, default=None, help=f"output directory (default {OUT_DIR})")
    ap.add_argument("--only", nargs="*", default=None, help="file names (or prefixes) of the cases to run")
    args = ap.parse_args(argv)
    if args.quick and args.out is None:
        ap.error("--quick needs --out (the committed files are full-length runs)")
    out = args.out or OUT_DIR
    total = 0.0
    for case in CASES:
        if args.only and not any(case.filename.startswith(o) for o in args.only):
            continue
        path, elapsed = run_case(case, out, quick=args.quick)
        total += elapsed
        print(f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}: {elapsed:.1f} s, "
              f"{path.stat().st_size / 1e6:.2f} MB")
    print(f"total {total:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
