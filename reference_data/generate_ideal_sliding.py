#!/usr/bin/env python3
"""Ideal-sliding reference trajectories: the motion on s = 0 for each harness scenario.

On the sliding surface (32), s = e3 + c2 e2 + c1 e1 = 0 with e1 = x - x_ref, e2 = de1/dt, e3 = d2e1/dt2, so the
tracking error obeys e'' + c2 e' + c1 e = 0. For a constant reference (v_ref = a_ref = 0) starting from
e(0) = e0, e'(0) = de0 the closed form is (lambda_1,2 the roots of lambda^2 + c2 lambda + c1 = 0):

    distinct real roots:  e = A exp(l1 t) + B exp(l2 t),  A = (de0 - l2 e0)/(l1 - l2),  B = e0 - A
    repeated root l:      e = (e0 + (de0 - l e0) t) exp(l t)
    complex a +- i w:     e = exp(a t) (e0 cos(w t) + (de0 - a e0)/w sin(w t))

For c1 = 100, c2 = 20 (repeated root -10) and de0 = 0 this is e = e0 (1 + 10 t) exp(-10 t).
The reference is idealised: it assumes the state is on s = 0 from the first instant (instantaneous reaching).

Step scenarios: one segment from t = 0 with e0 = x0 - final, de0 = 0. Square scenarios: the trajectory restarts
at every edge t_m = m*period/2 with e0 = x_ideal(t_m) - x_ref(t_m) and de0 = v_ideal(t_m) (position and velocity
continuous; the acceleration jumps). Output: reference_data/ideal_sliding/<scenario>.csv with columns
time, x_ref, x_ideal, v_ideal, a_ideal on a 1 ms grid over the scenario duration.

    .venv/bin/python reference_data/generate_ideal_sliding.py [--out DIR]
"""
from __future__ import annotations

import argparse
import datetime as _dt
import math
import sys
import tomllib
from pathlib import Path
from typing import Sequence

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PAPER_TOML = HERE / "paper.toml"
SCENARIO_DIR = ROOT / "harness" / "scenarios"
OUT_DIR = HERE / "ideal_sliding"
GRID_STEP = 1.0e-3  # s
COLUMNS = ("time", "x_ref", "x_ideal", "v_ideal", "a_ideal")
CSV_FORMAT = "%.12g"  # analytic values; 12 significant digits are far below any comparison tolerance


def error_response(t: np.ndarray, e0: float, de0: float, c1: float, c2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (e, e', e'') at times t >= 0 of e'' + c2 e' + c1 e = 0 with e(0) = e0, e'(0) = de0 (closed form).

    The root case is chosen from the discriminant c2^2 - 4 c1; |disc| <= 1e-12 c2^2 counts as repeated.
    """
    t = np.asarray(t, dtype=float)
    disc = c2 * c2 - 4.0 * c1
    if abs(disc) <= 1e-12 * c2 * c2:
        lam = -c2 / 2.0
        p, q = e0, de0 - lam * e0
        ex = np.exp(lam * t)
        return ((p + q * t) * ex, (q + lam * p + lam * q * t) * ex,
                (2.0 * lam * q + lam * lam * p + lam * lam * q * t) * ex)
    if disc > 0.0:
        r = math.sqrt(disc)
        l1, l2 = (-c2 + r) / 2.0, (-c2 - r) / 2.0
        a = (de0 - l2 * e0) / (l1 - l2)
        b = e0 - a
        x1, x2 = np.exp(l1 * t), np.exp(l2 * t)
        return a * x1 + b * x2, a * l1 * x1 + b * l2 * x2, a * l1 * l1 * x1 + b * l2 * l2 * x2
    al, w = -c2 / 2.0, math.sqrt(-disc) / 2.0
    p, q = e0, (de0 - al * e0) / w
    ex, co, si = np.exp(al * t), np.cos(w * t), np.sin(w * t)
    p1, q1 = al * p + w * q, al * q - w * p  # coefficients of e'
    p2, q2 = al * p1 + w * q1, al * q1 - w * p1  # coefficients of e''
    return ex * (p * co + q * si), ex * (p1 * co + q1 * si), ex * (p2 * co + q2 * si)


def settling_time(c1: float, c2: float, band: float = 0.02, t_max: float = 10.0) -> float:
    """Last time |e(t)/e0| exceeds `band` for e0 = 1, de0 = 0 (2% settling of the designed sliding dynamics),
    found on a 1 us grid and refined by bisection."""
    t = np.arange(0.0, t_max, 1e-6)
    e = np.abs(error_response(t, 1.0, 0.0, c1, c2)[0])
    idx = np.nonzero(e > band)[0]
    if len(idx) == 0:
        return 0.0
    lo, hi = t[idx[-1]], t[idx[-1]] + 1e-6
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if abs(error_response(np.array([mid]), 1.0, 0.0, c1, c2)[0][0]) > band:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def reference_levels(ref: dict, t: np.ndarray) -> np.ndarray:
    """x_ref(t) of a harness reference table: 'step' (final for t >= 0) or 'square' (edges at m*period/2)."""
    if ref["kind"] == "step":
        return np.full_like(t, float(ref["final"]))
    if ref["kind"] != "square":
        raise ValueError(f"unsupported reference kind {ref['kind']!r}")
    m = np.floor(t / (float(ref["period"]) / 2.0) * (1.0 + 1e-12) + 1e-9).astype(int)
    first, second = ((float(ref["high"]), float(ref["low"])) if ref.get("start_high", True)
                     else (float(ref["low"]), float(ref["high"])))
    return np.where(m % 2 == 0, first, second)


def ideal_trajectory(ref: dict, x0: float, duration: float, c1: float, c2: float,
                     step: float = GRID_STEP) -> np.ndarray:
    """Rows (time, x_ref, x_ideal, v_ideal, a_ideal) on t = 0, step, ..., duration, restarting at each edge."""
    n = int(round(duration / step))
    t = np.arange(n + 1) * step
    xr = reference_levels(ref, t)
    edges = [0.0]
    if ref["kind"] == "square":
        half = float(ref["period"]) / 2.0
        edges += [m * half for m in range(1, int(math.floor(duration / half + 1e-9)) + 1)]
    x = np.empty_like(t)
    v = np.empty_like(t)
    a = np.empty_like(t)
    pos, vel = x0, 0.0
    for i, t_start in enumerate(edges):
        t_stop = edges[i + 1] if i + 1 < len(edges) else math.inf
        level = float(reference_levels(ref, np.array([t_start]))[0])
        e0, de0 = pos - level, vel
        sel = (t >= t_start - 1e-9 * step) & (t < t_stop - 1e-9 * step)
        e, de, dde = error_response(t[sel] - t_start, e0, de0, c1, c2)
        x[sel], v[sel], a[sel] = level + e, de, dde
        if math.isfinite(t_stop):
            e_end, de_end, _ = error_response(np.array([t_stop - t_start]), e0, de0, c1, c2)
            pos, vel = level + float(e_end[0]), float(de_end[0])
    return np.column_stack([t, xr, x, v, a])


def design_constants(path: Path = PAPER_TOML) -> tuple[float, float]:
    """(c1, c2) from paper.toml [design]."""
    with open(path, "rb") as fh:
        d = tomllib.load(fh)["design"]
    return float(d["c1"]["value"]), float(d["c2"]["value"])


def write_scenario(scenario_path: Path, out_dir: Path) -> Path:
    """Write out_dir/<scenario>.csv for one harness scenario file; return its path."""
    with open(scenario_path, "rb") as fh:
        sc = tomllib.load(fh)
    name = sc["scenario"]["name"]
    c1, c2 = design_constants()
    data = ideal_trajectory(sc["reference"], float(sc["plant"]["x0"]), float(sc["scenario"]["duration"]), c1, c2)
    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    header = [
        "generated by reference_data/generate_ideal_sliding.py (closed-form motion on s = 0)",
        f"date {now}",
        f"scenario {name} (harness/scenarios/{scenario_path.name}); reference {sc['reference']}; "
        f"x0 {float(sc['plant']['x0'])!r} m; duration {float(sc['scenario']['duration'])!r} s",
        f"c1 = {c1!r} 1/s2, c2 = {c2!r} 1/s (paper.toml [design], Section III-C); "
        "e'' + c2 e' + c1 e = 0, restarted at each reference edge with continuous x and v",
        f"grid step {GRID_STEP!r} s; instantaneous reaching assumed (s = 0 from each edge on)",
        "units time [s], x_ref [m], x_ideal [m], v_ideal [m/s], a_ideal [m/s2]",
    ]
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.csv"
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        for line in header:
            fh.write(f"# {line}\n")
        fh.write(",".join(COLUMNS) + "\n")
        np.savetxt(fh, data, fmt=CSV_FORMAT, delimiter=",")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: write one CSV per harness/scenarios/*.toml."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT_DIR)
    args = ap.parse_args(argv)
    for sp in sorted(SCENARIO_DIR.glob("*.toml")):
        p = write_scenario(sp, args.out)
        print(f"{p}: {p.stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
