"""The simulation check of the sampling rule for any design (harness.design.sampling; docs/sampling-rule.md, Part II,
Sec. 17): the rule's verdict per (case, plant, channel) against the behaviour of the simulated sampled loop.

Cases: the four example designs (designs/*.toml) at their scenario's controller period and at ten times it, and
seeded random designs (n 2..6, m 1..3, every switching and fuzzy law, an [uncertainty] box of input-gain errors,
a matched Delta A and, for some m > 1 designs, a cross-coupling of the inputs) at two periods each, the first with
every channel's margin below 1, the second a random factor later.

Each case is simulated on every plant of the rule (the nominal plant and the box's vertices) with the independent
oracle (reference_data/design_oracle.py: its law `control` and its exact ZOH discretisation, the design's own C),
without disturbance, once per channel j from x0 = Q s0 with s0 = a e_j (channel j alone excited, the sliding states
0; Q from the oracle's surface coordinates), |phi_j(0)| at half the boundary layer phi_bl,j (for sgn: three
first-order chatter amplitudes), scaled down until the |e_i| terms of (14) add at most 1 % to the gain g0 (the rule's
e -> 0). `classify_trajectory` names the simulated s_j with the rule's verdicts; `disagreement` says why they
differ where they do. The example designs' nominal cases are also run on their controller and plant FMUs
(dist/NAME.fmu, dist/NAME_plant.fmu) and classified the same way (column fmu_verdict).
"""
from __future__ import annotations

import math
import sys
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pandas as pd

from harness import paths
from harness.design import sampling
from harness.design.synthesis import Design, load_design
from harness.errors import InputError

EXAMPLES = ("excavator", "load_frequency", "two_mass_drive", "two_input")
#: The second period of an example design: this many times its scenario's controller period.
EXAMPLE_FACTOR = 10.0
RANDOM_DESIGNS = 40
SEED = 2001
#: A channel has decayed when max |s_j| over the last TAIL share of the run is below DECAYED times its peak, or
#: below SLOW times it while max |s_j| over the last tenth is below STILL_DECAYING times that over the tenth before
#: (slow, still decaying).
DECAYED, SLOW, TAIL, STILL_DECAYING = 1e-3, 0.1, 0.2, 0.9
#: Sign flips between consecutive samples, as a share of the pairs: >= ALTERNATE over the decay window (until
#: |s_j| first falls below WINDOW times its peak) is 'alternates'; >= OSCILLATE over the tail of a channel that did
#: not decay is 'oscillates' (else 'drifts').
ALTERNATE, OSCILLATE, WINDOW = 0.5, 0.05, 1e-2
#: Samples per run: enough for the slower of the rule's and the exact map's decay to 1e-5, within these limits.
MIN_SAMPLES, MAX_SAMPLES, UNSTABLE_SAMPLES = 100, 8000, 1000
#: A run stops when |x| exceeds this multiple of |x0| (diverged).
DIVERGED = 1e8
#: A pure-sgn channel starts at this many first-order chatter amplitudes T ((CB)^T C B)_jj g0_j / 2 (Part I, Sec. 5).
RELAY_START = 3.0
#: An eigenvalue this close to a verdict boundary is 'near a boundary' (`near_boundary`).
BOUNDARY = 0.1


def _oracle() -> ModuleType:
    """reference_data/design_oracle.py (the checkout's root put on sys.path if it is not there)."""
    if str(paths.ROOT) not in sys.path:
        sys.path.insert(0, str(paths.ROOT))
    from reference_data import design_oracle

    return design_oracle


@dataclass
class Case:
    """One design at one sample period."""

    label: str
    source: str      # "example" or "random"
    design: Design
    period: float


# ------------------------------------------------------------------------------------------------ the cases
def example_cases() -> list[Case]:
    """The four example designs at their scenario's controller period and at EXAMPLE_FACTOR times it."""
    import tomllib

    cases = []
    for name in EXAMPLES:
        design = load_design(paths.ROOT / "designs" / f"{name}.toml")
        scenario = next(p for p in sorted((paths.ROOT / "designs" / "scenarios").glob("*.toml"))
                        if tomllib.loads(p.read_text(encoding="utf-8"))["scenario"]["design"] == name)
        period = float(tomllib.loads(scenario.read_text(encoding="utf-8"))["scenario"]["controller_period"])
        for T in (period, EXAMPLE_FACTOR * period):
            cases.append(Case(f"{name} T={T:g}", "example", design, T))
    return cases


def _rows(M: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in M) + "]"


def _strings(M: list[list[str]]) -> str:
    return "[" + ", ".join("[" + ", ".join(f'"{v}"' for v in row) + "]" for row in M) + "]"


def _design_text(name: str, A: np.ndarray, B: np.ndarray, poles: list[float], delta: np.ndarray, epsilon: float,
                 upsilon: np.ndarray, law: str, phi_bl: np.ndarray, fuzzy_law: str, fuzzy: dict[str, np.ndarray],
                 uncertainty: str) -> str:
    fz = "".join(f"{k} = {[float(v) for v in values]}\n" for k, values in fuzzy.items())
    m = B.shape[1]
    return (f'[design]\nname = "{name}"\ndescription = "seeded random design of the period check"\n'
            f'source = "harness/study/period_check.py, seed {SEED}"\n'
            f"[plant]\nA = {_rows(A)}\nB = {_rows(B)}\n[sliding]\npoles = {[float(p) for p in poles]}\n"
            f"[bounds]\ndelta = {[float(v) for v in delta]}\nepsilon = {epsilon!r}\nupsilon = "
            f"{[float(v) for v in upsilon]}\n[switching]\nlaw = \"{law}\"\nphi_bl = {[float(v) for v in phi_bl]}\n"
            f"[fuzzy]\nlaw = \"{fuzzy_law}\"\n{fz}[limits]\nu_max = {[1e6] * m}\n{uncertainty}")


def _uncertainty(rng: np.random.Generator, A: np.ndarray, B: np.ndarray, epsilon: float) -> str:
    """An [uncertainty] table: input-gain errors e_j in [-r_j, r_j] (r_j <= epsilon, diagonal E of (3b)), a matched
    Delta A = a B D0 (a in [-1, 1]) and, for half the m > 1 designs, an input coupling c B F (c in [0, 0.3], F
    off-diagonal: E not diagonal, outside (3b))."""
    n, m = B.shape
    r = rng.uniform(0.3, 1.0, m) * epsilon
    D0 = 0.3 * rng.normal(size=(m, n))
    BD = B @ D0
    coupled = m > 1 and rng.random() < 0.5
    F = rng.normal(0.0, 0.5, (m, m)) * (1 - np.eye(m)) if coupled else np.zeros((m, m))
    BF = B @ F
    params = {f"e{j + 1}": [-float(r[j]), float(r[j])] for j in range(m)} | {"a": [-1.0, 1.0]}
    A, BD, B, BF = (np.asarray(M, float).tolist() for M in (A, BD, B, BF))  # Python floats: repr is a number
    if coupled:
        params["c"] = [0.0, 0.3]
    A_expr = [[f"{A[i][k]!r} + a*({BD[i][k]!r})" for k in range(n)] for i in range(n)]
    B_expr = [[f"{B[i][j]!r}*(1 + e{j + 1})" + (f" + c*({BF[i][j]!r})" if coupled else "") for j in range(m)]
              for i in range(n)]
    table = ", ".join(f"{k} = [{v[0]!r}, {v[1]!r}]" for k, v in params.items())
    nominal = ", ".join(f"{k} = 0.0" for k in params)
    return (f"[uncertainty]\nparameters = {{ {table} }}\nnominal = {{ {nominal} }}\nA = {_strings(A_expr)}\n"
            f"B = {_strings(B_expr)}\n")


def random_case_pair(rng: np.random.Generator, index: int, folder: Path, kind: str = "layer") -> list[Case]:
    """One seeded random design file (written to `folder`) and its two periods: T1 log-uniform in [5 ms, 50 ms]
    with channel margins log-uniform in [0.08, 0.95] there, T2 = f T1 with f log-uniform in [1.5, 15]. kind
    'layer': a boundary layer; 'sgn': phi_bl = 0; 'zero': no slope at all (law (16), upsilon = 0, no fuzzy term)."""
    while True:
        n = int(rng.integers(2, 7))
        m = int(rng.integers(1, min(3, n - 1) + 1))
        A, B = rng.normal(size=(n, n)), rng.normal(size=(n, m))
        poles = sorted(-rng.uniform(1.0, 5.0, n - m))
        epsilon = float(rng.uniform(0.05, 0.4))
        delta, upsilon = rng.uniform(0.0, 0.5, n), rng.uniform(0.1, 1.0, m)
        law = "known_plant" if kind == "zero" or rng.random() < 0.2 else "robust"
        fuzzy_law = "none" if kind == "zero" else str(rng.choice(["none", "tanh", "gamma", "gamma_delta"]))
        if kind == "zero":
            upsilon = np.zeros(m)
        uncertainty = _uncertainty(rng, A, B, epsilon)
        placeholder = {"none": {}, "tanh": {"u_Fm": np.ones(m), "sigma_phi": np.ones(m)},
                       "gamma": {"gamma_m": np.ones(m), "sigma_s": np.ones(m)},
                       "gamma_delta": {"gamma_m": np.ones(m), "sigma_s": np.ones(m), "sigma_ds": np.ones(m)}}
        name = f"random_{index:02d}"
        path = folder / f"{name}.toml"
        path.write_text(_design_text(name, A, B, poles, delta, epsilon, upsilon, law, np.ones(m), fuzzy_law,
                                     placeholder[fuzzy_law], uncertainty), encoding="utf-8")
        try:
            design = load_design(path)
        except InputError:
            continue  # not controllable, a failed placement, an ill-conditioned CB: draw again
        if np.any(np.diag(design.CB) == 0):
            continue
        T1 = float(np.exp(rng.uniform(np.log(5e-3), np.log(5e-2))))
        factor = float(np.exp(rng.uniform(np.log(1.5), np.log(15.0))))
        plant_list, _ = sampling.plants(design)
        bound = sampling.first_order_bound(design, plant_list, T1)
        if not np.all(np.isfinite(bound)):
            continue
        margin = np.exp(rng.uniform(np.log(0.08), np.log(0.95), m))
        kappa = margin * bound / np.abs(np.diag(design.CB))
        g0 = sampling.switching_gain_at_zero(design)
        share = np.zeros(m) if fuzzy_law == "none" else rng.uniform(0.2, 0.8, m)
        phi_bl = np.zeros(m) if kind == "sgn" else (np.ones(m) if kind == "zero" else g0 / ((1 - share) * kappa))
        layer_s = np.abs(np.where(phi_bl > 0, phi_bl, g0 / kappa) / np.diag(design.CB))
        fuzzy: dict[str, np.ndarray] = {}
        if fuzzy_law == "tanh":
            fuzzy["u_Fm"] = g0 * rng.uniform(0.5, 2.0, m)
            fuzzy["sigma_phi"] = fuzzy["u_Fm"] / (share * kappa)
        elif fuzzy_law in ("gamma", "gamma_delta"):
            fuzzy["gamma_m"] = share * kappa
            fuzzy["sigma_s"] = layer_s * rng.uniform(0.05, 1.0, m)
            if fuzzy_law == "gamma_delta":
                fuzzy["sigma_ds"] = fuzzy["sigma_s"] * rng.uniform(0.05, 1.0, m)
        path.write_text(_design_text(name, A, B, poles, delta, epsilon, upsilon, law, phi_bl, fuzzy_law, fuzzy,
                                     uncertainty), encoding="utf-8")
        design = load_design(path)
        return [Case(f"{name} T={T:.4g}", "random", design, T) for T in (T1, T1 * factor)]


def random_cases(seed: int, count: int, folder: Path) -> list[Case]:
    """`count` random designs (files in `folder`), two cases each: a tenth (rounded) keep sgn, a twentieth have no
    slope, the others a boundary layer, in a seeded order."""
    rng = np.random.default_rng(seed)
    kinds = ["sgn"] * round(count / 10) + ["zero"] * round(count / 20)
    kinds = list(rng.permutation(kinds + ["layer"] * (count - len(kinds))))
    return [case for index, kind in enumerate(kinds, start=1)
            for case in random_case_pair(rng, index, folder, str(kind))]


# ------------------------------------------------------------------------------------------------ simulation
def oracle_design(design: Design) -> Any:
    """The oracle's Design (reference_data.design_oracle.Design) with the harness design's C (so that both speak of
    the same surface)."""
    O = _oracle()
    return O.Design(A=design.A, B=design.B, C=design.C, delta=design.delta, epsilon=design.epsilon,
                    upsilon=design.upsilon, switching=design.switching_law, phi_bl=design.phi_bl,
                    fuzzy=design.fuzzy_law, u_max=design.u_max, name=design.name, **design.fuzzy)


def initial_state(design: Design, period: float, slopes: sampling.Slopes, channel: int, sign: float) -> np.ndarray:
    """x0 = Q s0 with s0 = sign * a e_j (only channel j = `channel` excited, the sliding states 0; Q from the
    oracle's surface coordinates): |phi_j(0)| = |(CB)_jj| a = phi_bl,j / 2, or for sgn RELAY_START first-order
    chatter amplitudes T ((CB)^T C B)_jj g0_j / 2, scaled down so that the |e_i| terms of (14) add at most 1 % to g0."""
    O = _oracle()
    j = channel
    w = float((design.CB.T @ design.C @ design.B)[j, j])
    size = RELAY_START * period * abs(w) * slopes.g0[j] / 2.0 if slopes.relay[j] else 0.5 * design.phi_bl[j]
    s0 = np.zeros(design.m)
    s0[j] = sign * (size if size > 0 else 1.0) / abs(float(design.CB[j, j]))
    _, _, Q = O.surface_coordinates(design.B, design.C)
    x0 = Q @ s0
    if design.switching_law == "robust":
        extra = (design.delta[None, :] + design.epsilon * np.abs(design.K_E)) @ np.abs(x0) / (1.0 - design.epsilon)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(slopes.g0 > 0, 0.01 * slopes.g0 / extra, np.inf)
        x0 = x0 * min(1.0, float(np.min(ratio)))
    return x0


def samples(radii: list[float | None], relay: bool) -> int:
    """Run length: the slowest of the given spectral radii's decay to 1e-5, clipped to [MIN_SAMPLES, MAX_SAMPLES];
    UNSTABLE_SAMPLES when one of them is >= 1; MIN_SAMPLES * 4 with a pure-sgn channel."""
    if relay:
        return 4 * MIN_SAMPLES
    if any(r is None or r >= 1.0 for r in radii):
        return UNSTABLE_SAMPLES
    need = max(math.log(1e-5) / math.log(max(r, 1e-300)) for r in radii)
    return int(min(MAX_SAMPLES, max(MIN_SAMPLES, math.ceil(need))))


def run_radii(design: Design, result: sampling.PlantResult, period: float, slopes: sampling.Slopes) -> list:
    """The radii that set a run's length: (P1)'s channel eigenvalues, the exact ZOH map at the rule's slope and at
    the slope at s = 0 itself (smaller for (21), whose gamma is 0 there)."""
    return [float(np.max(np.abs(result.eigenvalues))), result.zoh_radius,
            sampling.zoh_spectral_radius(design, result.plant, period, slopes.kappa_zero)]


def simulate_s(design: Design, plant: sampling.Plant, period: float, x0: np.ndarray, count: int) -> np.ndarray:
    """s at every sample of the sampled loop on `plant` (oracle law, oracle ZOH; no disturbance), stopping early
    when |x| exceeds DIVERGED |x0|."""
    O = _oracle()
    od = oracle_design(design)
    Phi, Gu, _ = O.discretise(plant.A, plant.B, period)
    x, s_prev = np.asarray(x0, float).copy(), None
    limit = DIVERGED * max(float(np.abs(x0).max()), 1e-300)
    out = np.zeros((count, design.m))
    for k in range(count):
        o = O.control(od, x, None, None, s_prev)
        out[k] = s_prev = o.s
        x = Phi @ x + Gu @ o.u
        if not np.all(np.isfinite(x)) or float(np.abs(x).max()) > limit:
            return out[:k + 1]
    return out


def classify_trajectory(s: np.ndarray, diverged: bool = False) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Per channel the verdict of a simulated s_j (samples x channels), with the decay ratio (max |s_j| over the
    tail / peak) and the flip share used:

    * decayed (tail below DECAYED of the peak, or below SLOW of it with the last tenth's peak below STILL_DECAYING
      of the tenth before's; never for a run that `diverged`, i.e. stopped at |x| > DIVERGED |x0|):
      'alternates' if s_j changes sign at >= ALTERNATE of the consecutive pairs of the decay window (until |s_j|
      first falls below WINDOW of its peak), else 'converges';
    * not decayed: 'oscillates' if s_j changes sign at >= OSCILLATE of the pairs of the tail, else 'drifts'."""
    count, m = s.shape
    tail = max(2, int(round(TAIL * count)))
    tenth = max(1, count // 10)
    verdicts, decay, flips = [], np.zeros(m), np.zeros(m)
    for j in range(m):
        v = s[:, j]
        peak = float(np.abs(v).max())
        if peak == 0.0 or count < 3:
            verdicts.append("converges")
            continue
        decay[j] = float(np.abs(v[-tail:]).max()) / peak
        last, before = float(np.abs(v[-tenth:]).max()), float(np.abs(v[-2 * tenth:-tenth]).max())
        decayed = not diverged and (decay[j] <= DECAYED or (decay[j] <= SLOW and count >= 2 * tenth + 1
                                                           and last <= STILL_DECAYING * before))
        signs = np.sign(v)
        if decayed:
            small = np.flatnonzero(np.abs(v) < WINDOW * peak)
            end = int(small[0]) if small.size else count
            pairs = signs[:max(end, 2)]
            flips[j] = float(np.mean(pairs[1:] * pairs[:-1] < 0))
            verdicts.append("alternates" if flips[j] >= ALTERNATE else "converges")
        else:
            pairs = signs[-tail:]
            flips[j] = float(np.mean(pairs[1:] * pairs[:-1] < 0))
            verdicts.append("oscillates" if flips[j] >= OSCILLATE else "drifts")
    return verdicts, decay, flips


def _case_rng(case: Case, seed: int) -> np.random.Generator:
    """The generator of a case's initial signs: from the seed and the case's label (stable across runs)."""
    return np.random.default_rng([seed, zlib.crc32(case.label.encode())])


def near_boundary(lam: complex, width: float = BOUNDARY) -> bool:
    """True when an eigenvalue of (P1) lies within `width` of a verdict boundary (|lambda| = 1, or Re lambda = 0
    inside the unit circle)."""
    size = abs(lam)
    return math.isfinite(size) and (abs(size - 1.0) <= width or (size < 1.0 and abs(lam.real) <= width))


def exact_eigenvalue(design: Design, plant: sampling.Plant, period: float, kappa: np.ndarray,
                     lam: complex) -> complex | None:
    """The eigenvalue of the exact ZOH map (sampling.zoh_matrix) nearest to (P1)'s lambda: the s-mode that (P1)
    approximates (they meet as T -> 0); None for an infinite slope."""
    if not np.all(np.isfinite(kappa)) or not math.isfinite(abs(lam)):
        return None
    eig = np.linalg.eigvals(sampling.zoh_matrix(design, plant, period, kappa))
    return complex(eig[int(np.argmin(np.abs(eig - lam)))])


def disagreement(design: Design, result: sampling.PlantResult, at_zero: sampling.PlantResult, j: int,
                 simulated: str, diverged: bool, exact: complex | None) -> str:
    """Why the rule's verdict of channel j on this plant differs from the simulated one, the first that applies:

    * 'sector bound': a law (21) channel whose verdict at the slope at s = 0 itself (gamma = 0 there) is not the
      rule's: the sector bound gamma_m, which the rule uses, is reached only for |s_j| >> sigma_s,j;
    * 'exact map': the exact ZOH map of the linear loop (`exact`, its eigenvalue nearest lambda) has the simulated
      verdict, or is stable where (P1) is not or the other way: the plant's own dynamics over T and the residual of
      u_eq at a vertex, which (P1) leaves out;
    * 'coupled': s_j does not converge and another channel does not by the rule either: its cycle reaches channel j
      through the plant;
    * 'diverged': the run left every bound (|x| > DIVERGED |x0|): no boundary layer bounds the plant's own growth;
    * 'boundary': lambda within BOUNDARY of a verdict boundary;
    * 'other'."""
    bad = ("drifts", "oscillates")
    if at_zero.verdicts[j] != result.verdicts[j]:
        return "sector bound"
    if exact is not None and sampling.classify(exact) == simulated:
        return "exact map"
    if result.zoh_radius is not None and (result.zoh_radius < 1.0) != (result.radius < 1.0):
        return "exact map"
    if simulated in bad and any(v in bad for k, v in enumerate(result.verdicts) if k != j):
        return "coupled"
    if diverged:
        return "diverged"
    if near_boundary(result.eigenvalues[j]):
        return "boundary"
    return "other"


def check_case(case: Case, seed: int = SEED) -> list[dict]:
    """One row per (plant, channel): the rule's numbers and verdict (and, for the (21) laws, its verdict at the
    slope at s = 0 itself), and the verdict of s_j simulated from x0 with channel j alone excited (`initial_state`;
    the sign seeded from the case), with its measures and, where they differ, `disagreement`'s reason."""
    design, T = case.design, case.period
    report = sampling.evaluate(design, T)
    zero = sampling.at_zero(report.slopes)
    signs = _case_rng(case, seed).choice([-1.0, 1.0], design.m)
    rows = []
    for result in report.results:
        count = samples(run_radii(design, result, T, report.slopes), bool(report.slopes.relay.any()))
        at_zero = sampling.evaluate_plant(design, result.plant, T, zero)
        for j in range(design.m):
            s = simulate_s(design, result.plant, T, initial_state(design, T, report.slopes, j, signs[j]), count)
            diverged = len(s) < count
            verdicts, decay, flips = classify_trajectory(s, diverged)
            lam, simulated = result.eigenvalues[j], verdicts[j]
            exact = exact_eigenvalue(design, result.plant, T, report.slopes.kappa, lam)
            rows.append({"case": case.label, "source": case.source, "design": design.name, "n": design.n,
                         "m": design.m, "switching": design.switching_law, "fuzzy": design.fuzzy_law,
                         "period": T, "plant": result.plant.label, "channel": j + 1,
                         "k_eff": report.slopes.k_eff[j], "bound": report.bound[j], "margin": report.margin[j],
                         "lambda_re": lam.real, "lambda_im": lam.imag if math.isfinite(abs(lam)) else 0.0,
                         "rule": result.verdicts[j], "rule_at_zero": at_zero.verdicts[j], "radius": result.radius,
                         "zoh_radius": result.zoh_radius,
                         "exact_re": np.nan if exact is None else exact.real,
                         "exact_im": np.nan if exact is None else exact.imag,
                         "samples": len(s), "diverged": diverged, "decay": decay[j], "flip_share": flips[j],
                         "simulated": simulated, "agree": result.verdicts[j] == simulated,
                         "why": "" if result.verdicts[j] == simulated else
                         disagreement(design, result, at_zero, j, simulated, diverged, exact)})
    return rows


def fmu_verdicts(case: Case, dist: Path, seed: int = SEED) -> list[str]:
    """The simulated verdicts of the nominal plant of an example case, run on the design's controller and plant
    FMUs (the generic master, plant step = controller period = T) from the same x0 as the oracle run."""
    from harness.design.scenario import design_system
    from harness.simulation.master import Master

    design, T = case.design, case.period
    report = sampling.evaluate(design, T)
    signs = _case_rng(case, seed).choice([-1.0, 1.0], design.m)
    count = samples(run_radii(design, report.results[0], T, report.slopes), bool(report.slopes.relay.any()))
    times = np.arange(count) * T
    n, m = design.n, design.m
    signals = {f"{name}[{i + 1}]": np.zeros(count) for name in ("x_ref", "dx_ref", "w") for i in range(n)}
    for name in (design.name, f"{design.name}_plant"):
        if not (dist / f"{name}.fmu").is_file():
            raise InputError(f"{dist / (name + '.fmu')} is missing: build it with `python build_fmu.py`")
    out = []
    with Master.load(design_system(design, T, T), dist) as master:
        for j in range(m):
            x0 = initial_state(design, T, report.slopes, j, signs[j])
            plant = {f"x0[{i + 1}]": float(x0[i]) for i in range(n)}
            plant |= {f"A[{i + 1},{k + 1}]": float(design.A[i, k]) for i in range(n) for k in range(n)}
            plant |= {f"B[{i + 1},{c + 1}]": float(design.B[i, c]) for i in range(n) for c in range(m)}
            rec = master.run(times, signals, {"plant": plant, "controller": {}})
            s = np.column_stack([rec.columns[f"s[{c + 1}]"][:rec.rows] for c in range(m)])
            out.append(classify_trajectory(s, not rec.complete)[0][j])
    return out


def run_check(seed: int = SEED, count: int = RANDOM_DESIGNS, folder: Path | None = None,
              dist: Path | None = None) -> pd.DataFrame:
    """Every row of every case (example cases first); the example designs' nominal rows get fmu_verdict."""
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(folder) if folder is not None else Path(tmp)
        where.mkdir(parents=True, exist_ok=True)
        cases = example_cases() + random_cases(seed, count, where)
        rows = [row for case in cases for row in check_case(case, seed)]
        table = pd.DataFrame(rows)
        table["fmu_verdict"] = ""
        if dist is not None:
            for case in cases:
                if case.source != "example":
                    continue
                verdicts = fmu_verdicts(case, dist, seed)
                for j, verdict in enumerate(verdicts):
                    at = (table["case"] == case.label) & (table["plant"] == "nominal") & (table["channel"] == j + 1)
                    table.loc[at, "fmu_verdict"] = verdict
    return table


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per (case, channel): the rule's and the simulation's worst verdict over the plants, and how many plants
    agree."""
    out = []
    for (case, channel), group in table.groupby(["case", "channel"], sort=False):
        first = group.iloc[0]
        out.append({"case": case, "source": first["source"], "n": first["n"], "m": first["m"],
                    "switching": first["switching"], "fuzzy": first["fuzzy"], "period": first["period"],
                    "channel": channel, "k_eff": first["k_eff"], "margin": first["margin"],
                    "rule": max(group["rule"], key=sampling.severity),
                    "rule_at_zero": max(group["rule_at_zero"], key=sampling.severity),
                    "simulated": max(group["simulated"], key=sampling.severity),
                    "zoh_radius": group["zoh_radius"].max(),
                    "plants": len(group), "agree": int(group["agree"].sum())})
    frame = pd.DataFrame(out)
    frame["worst_agree"] = frame["rule"] == frame["simulated"]
    return frame


def converging(verdicts: pd.Series) -> pd.Series:
    """True for 'converges' and 'alternates' (what the design command's exit code 0 means)."""
    return verdicts.isin(["converges", "alternates"])


def rates(table: pd.DataFrame) -> dict[str, float]:
    """Agreement rates over the rows (case, plant, channel): the verdict itself, the verdict at the slope at s = 0
    itself (the (21) laws without their sector term; the same verdict for the other laws), converging or not; over
    the cases (design, period): the design command's exit code (every channel converges or alternates on every plant,
    by the rule and by the simulation); over the (case, channel) pairs of `summary`: the worst verdict over the
    plants; and the verdict's rate for the example and the random designs apart."""
    cases = summary(table)
    by_case = table.assign(rule_ok=converging(table["rule"]), sim_ok=converging(table["simulated"])).groupby(
        "case", sort=False)[["rule_ok", "sim_ok"]].all()
    return {"rows": len(table), "verdict": float(table["agree"].mean()),
            "verdict_at_zero": float((table["rule_at_zero"] == table["simulated"]).mean()),
            "converging": float((converging(table["rule"]) == converging(table["simulated"])).mean()),
            "converging_at_zero": float((converging(table["rule_at_zero"]) == converging(table["simulated"])).mean()),
            "cases": len(by_case), "exit_code": float((by_case["rule_ok"] == by_case["sim_ok"]).mean()),
            "pairs": len(cases), "worst_verdict": float(cases["worst_agree"].mean()),
            "examples": float(table.loc[table["source"] == "example", "agree"].mean()),
            "random": float(table.loc[table["source"] == "random", "agree"].mean())}


def _md_table(frame: pd.DataFrame) -> str:
    head = "| " + " | ".join(frame.columns) + " |"
    rule = "|" + "---|" * len(frame.columns)
    body = ["| " + " | ".join(str(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *body])


def _g(value: float) -> str:
    return "inf" if value == math.inf else f"{value:.3g}"


def confusion(table: pd.DataFrame, column: str = "rule") -> pd.DataFrame:
    """Rows: the rule's verdict (or `column`'s); columns: the simulated verdict; cells: row counts."""
    frame = pd.crosstab(table[column], table["simulated"]).reindex(index=sampling.VERDICTS,
                                                                     columns=sampling.VERDICTS, fill_value=0)
    frame = frame.fillna(0).astype(int)
    frame.insert(0, "rule \\ simulated", frame.index)
    return frame.reset_index(drop=True)


def report_text(table: pd.DataFrame, seed: int, count: int) -> str:
    """summary.md: what was run, the agreement rates, the confusion table, the reasons of the disagreements and the
    table per (case, channel)."""
    r = rates(table)
    cases = summary(table)
    why = table.loc[table["why"] != "", "why"].value_counts()
    reasons = pd.DataFrame({"reason": why.index, "rows": why.values})
    per_case = cases.assign(k_eff=cases["k_eff"].map(_g), margin=cases["margin"].map(_g),
                            period=cases["period"].map(lambda v: f"{v:.4g}"),
                            zoh_radius=cases["zoh_radius"].map(lambda v: "-" if not np.isfinite(v) else f"{v:.3g}"),
                            agree=[f"{a}/{p}" for a, p in zip(cases["agree"], cases["plants"])])
    per_case = per_case[["case", "n", "m", "switching", "fuzzy", "period", "channel", "k_eff", "margin", "rule",
                         "rule_at_zero", "simulated", "zoh_radius", "agree"]]
    fmu = table[table["fmu_verdict"] != ""]
    fmu_same = int((fmu["fmu_verdict"] == fmu["simulated"]).sum())
    lines = [
        "# The sampling rule for any design, checked by simulation",
        "",
        f"`python -m harness study --part period-check --seed {seed}` (harness/study/period_check.py; the rule: "
        "harness/design/sampling.py; derivation: docs/sampling-rule.md, Part II). The four example designs at "
        f"their scenario's period and {EXAMPLE_FACTOR:g} times it, and {count} seeded random designs (n 2..6, "
        "m 1..3) at two periods each; every plant of the rule (nominal and the [uncertainty] vertices) simulated "
        "on the oracle (reference_data/design_oracle.py) with channel j alone excited near s = 0.",
        "",
        f"Agreement of the rule's verdict with the simulated one: {r['verdict']:.3f} of {r['rows']} rows "
        f"(case, plant, channel) (example designs {r['examples']:.3f}, random designs {r['random']:.3f}); with the "
        f"(21) laws' verdict at the slope at s = 0 itself instead of the sector bound's: {r['verdict_at_zero']:.3f}; "
        f"converging or not (converges/alternates against drifts/oscillates): {r['converging']:.3f} of the rows "
        f"({r['converging_at_zero']:.3f} at the slope at s = 0 itself), "
        f"and {r['exit_code']:.3f} of the {r['cases']} cases for the design command's exit code (every channel "
        f"converges or alternates on every plant); the worst verdict over the plants per (case, channel): "
        f"{r['worst_verdict']:.3f} of {r['pairs']}.",
        "",
        f"The example designs' nominal rows run on their controller and plant FMUs: {fmu_same} of {len(fmu)} give "
        "the oracle's simulated verdict (column fmu_verdict of period_check.csv).",
        "",
        "## Rule verdict (rows) against simulated behaviour (columns), all rows",
        "",
        _md_table(confusion(table)),
        "",
        "The same with the (21) laws' verdict at the slope at s = 0 itself (rule_at_zero; the other laws unchanged):",
        "",
        _md_table(confusion(table, "rule_at_zero")),
        "",
        "## Why they disagree (harness.study.period_check.disagreement, the first reason that applies)",
        "",
        _md_table(reasons),
        "",
        "## Per case and channel: the worst verdict over the plants, and how many plants agree",
        "",
        _md_table(per_case),
        "",
    ]
    return "\n".join(lines)


def write_outputs(table: pd.DataFrame, out: Path, seed: int, count: int) -> str:
    """period_check.csv (every row), period_check_cases.csv (`summary`) and summary.md into `out`, the last two
    made from period_check.csv as written (so that they can be re-made from it); returns the summary text."""
    from harness.output.results import atomic_write

    out = Path(out)
    atomic_write(out / "period_check.csv", lambda f: table.to_csv(f, index=False, float_format="%.6g"))
    table = load_table(out / "period_check.csv")  # the summaries from what was written, to the digit
    atomic_write(out / "period_check_cases.csv",
                 lambda f: summary(table).to_csv(f, index=False, float_format="%.6g"))
    text = report_text(table, seed, count)
    atomic_write(out / "summary.md", lambda f: f.write(text))
    return text


def load_table(path: Path) -> pd.DataFrame:
    """period_check.csv read back as run_check made it: empty text cells (fmu_verdict, why) as "", empty numbers
    (zoh_radius and exact_* of sgn rows) as NaN."""
    table = pd.read_csv(path, keep_default_na=False, na_values={"zoh_radius": [""], "exact_re": [""],
                                                                 "exact_im": [""]})
    for column in ("fmu_verdict", "why"):
        table[column] = table[column].astype(str)
    return table
