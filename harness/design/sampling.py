"""The sample period in the design (docs/sampling-rule.md, Part II): the first-order sampling rule of any design file,
generalised to m inputs and evaluated on the plants of its [uncertainty] box.

Near s = 0 (inside the boundary layer, e -> 0) the switching and fuzzy terms of (28) are linear in phi = (CB)^T s
(15), channel by channel:

    u_sw,j + u_F,j = -kappa_j phi_j,   kappa_j = g0_j / phi_bl_j            (14) at e = 0 (or (16)), sat(phi / phi_bl)
                                              + u_Fm,j / sigma_phi,j       (27): the slope of tanh at 0
                                              + gamma_m,j                  (21) with (24)/(25): the sector bound

with g0_j = upsilon_j / (1 - epsilon) for (14) and upsilon_j for (16) (the controller FMU's gain at e = 0). So
u_sw + u_F = -K_s s with K_s = diag(kappa) (CB)^T, whose diagonal entries kappa_j (CB)_jj are the slopes of channel
j's input in its own s_j; k_eff_j = kappa_j |(CB)_jj| (for m = 1 and CB = b_hat the excavator's k_eff of Part I,
Sec. 2). With u_eq cancelling the
nominal dynamics and s integrating C B_true u over one period T (u held), the first-order map is

    s_{k+1} = (I - T C B_true K_s) s_k                                                                       (P1)

for B_true = B(p) at every vertex p of the box (the nominal B alone without [uncertainty]). Each eigenvalue lambda
of the matrix in (P1) is classified (`classify`), and channel j gets the verdict of its own eigenvalue
(`channel_eigenvalues`: the mode that lives mostly in s_j), the worst over the plants. The per-channel first-order
bound keeps only channel j's own term of (P1), lambda_j = 1 - T b_j(p) k_eff_j with the channel's input gain
b_j(p) = sgn((CB)_jj) (C B(p))_jj (exact for a diagonal CB, which every designed surface with m > 1 has: CB = I):

    k_eff_j < bound_j = 2 / (T max_p b_j(p)),     margin_j = k_eff_j / bound_j.                            (P2)

Nothing here runs a simulation; harness.study.period_check checks the verdicts by simulation.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy import integrate, optimize
from scipy.linalg import expm

from harness.design.synthesis import Design
from harness.design.uncertainty import MAX_VERTEX_PARAMETERS, UncertainModel

#: The verdicts, mildest first (a channel's verdict is the most severe over the plants).
VERDICTS = ("converges", "alternates", "drifts", "oscillates")
#: Rounding allowance: |Im lambda| up to this share of |lambda| counts as real (for 'drifts': a real eigenvalue
#: >= 1), and Re lambda counts as negative ('alternates') only below -REAL_TOLERANCE (so that --suggest 0.5, which
#: puts lambda at 0 on the worst plant, reads 'converges' there).
REAL_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Plant:
    """One plant the rule is evaluated on: the nominal [plant] or a vertex of the [uncertainty] box."""

    label: str
    values: dict[str, float]
    A: np.ndarray
    B: np.ndarray


def plants(design: Design) -> tuple[list[Plant], str]:
    """The nominal plant ([plant] A, B) first, then A(p), B(p) at every vertex of the [uncertainty] box; and one line
    saying which. With more than MAX_VERTEX_PARAMETERS parameters the vertices are not enumerated: the seeded
    points of the matching check (harness.design.uncertainty) are used instead."""
    out = [Plant("nominal", {}, design.A, design.B)]
    table = design.raw.uncertainty
    if table is None:
        return out, "no [uncertainty] table: the nominal B only"
    model = UncertainModel(table, str(design.path), design.n, design.m)
    ranges = [table.parameters[p] for p in model.names]
    if len(model.names) <= MAX_VERTEX_PARAMETERS:
        points = [dict(zip(model.names, corner)) for corner in itertools.product(*ranges)]
        what = f"the {len(points)} vertices of [uncertainty] ({len(model.names)} parameters)"
    else:
        points = model.points()
        what = (f"{len(points)} seeded points of [uncertainty] ({len(model.names)} parameters, too many to enumerate "
                f"the 2^{len(model.names)} vertices)")
    for k, point in enumerate(points, start=1):
        A, B = model.matrices(point)
        out.append(Plant(f"vertex {k}", point, A, B))
    return out, f"{what} and the nominal plant"


@dataclass(frozen=True)
class Slopes:
    """The slopes of u_sw + u_F at s = 0, per channel (module docstring)."""

    g0: np.ndarray          # the switching gain at e = 0: (14) upsilon / (1 - epsilon), or (16) upsilon
    switching: np.ndarray   # g0 / phi_bl per unit phi; inf for sgn (phi_bl = 0) with g0 > 0; 0 where g0 = 0
    fuzzy: np.ndarray       # per unit phi: u_Fm / sigma_phi (27), gamma_m (21) with (24)/(25), 0 without
    kappa: np.ndarray       # switching + fuzzy, per unit phi: the rule's slope
    kappa_zero: np.ndarray  # the slope at s = 0 itself: kappa without the sector term of (21) (gamma is 0 there)
    cb: np.ndarray          # (CB)_jj

    @property
    def k_eff(self) -> np.ndarray:
        """kappa_j |(CB)_jj|, the size of the slope of u_j in s_j (per unit s)."""
        return self.kappa * np.abs(self.cb)

    @property
    def k_zero(self) -> np.ndarray:
        """kappa_zero_j |(CB)_jj| (per unit s)."""
        return self.kappa_zero * np.abs(self.cb)

    @property
    def relay(self) -> np.ndarray:
        """Channels whose slope is infinite (sgn with a nonzero gain)."""
        return ~np.isfinite(self.kappa)


def switching_gain_at_zero(design: Design) -> np.ndarray:
    """g0 = the gain of (14) at e = 0, upsilon_j / (1 - epsilon), or of (16), upsilon_j (the controller FMU's)."""
    return design.switching_gain(np.zeros(design.n))


def slopes(design: Design, phi_bl: np.ndarray | None = None, fuzzy: dict[str, np.ndarray] | None = None) -> Slopes:
    """The slopes for the design's phi_bl and fuzzy parameters, or for the ones given instead."""
    g0 = switching_gain_at_zero(design)
    bl = design.phi_bl if phi_bl is None else np.asarray(phi_bl, float)
    par = design.fuzzy if fuzzy is None else fuzzy
    with np.errstate(divide="ignore"):
        switching = np.where(g0 == 0, 0.0, np.where(bl > 0, g0 / np.where(bl > 0, bl, 1.0), np.inf))
    if design.fuzzy_law == "tanh":
        fz = par["u_Fm"] / par["sigma_phi"]
    elif design.fuzzy_law in ("gamma", "gamma_delta"):
        fz = np.array(par["gamma_m"], float)
    else:
        fz = np.zeros(design.m)
    at_zero = switching + (fz if design.fuzzy_law == "tanh" else 0.0)
    return Slopes(g0=g0, switching=switching, fuzzy=fz, kappa=switching + fz, kappa_zero=at_zero,
                  cb=np.diag(design.CB).copy())


def first_order_matrix(design: Design, B_true: np.ndarray, period: float, kappa: np.ndarray) -> np.ndarray:
    """The matrix of (P1), I - T C B_true diag(kappa) (CB)^T, for finite slopes kappa."""
    return np.eye(design.m) - period * (design.C @ B_true) @ np.diag(kappa) @ design.CB.T


def classify(lam: complex) -> str:
    """The verdict of one eigenvalue of (P1):

    * converges: |lambda| < 1 and Re lambda >= 0 (s decays without changing sign from sample to sample);
    * alternates: |lambda| < 1 and Re lambda < 0 (s decays, its sign flipping at more than half of the samples:
      a mode r e^{i theta} changes sign at a share theta / pi of the samples);
    * drifts: lambda real and >= 1 (no restoring slope, k_eff = 0, or C B_true reverses the input's sign): s is
      not pulled back to 0 and wanders with the disturbance and the residual dynamics;
    * oscillates: |lambda| >= 1 otherwise (the linear map overshoots by more than it corrects: a limit cycle that
      the boundary layer's edge bounds, where the slope falls; the pure sgn, lambda = -inf, always)."""
    lam = complex(lam)
    if not math.isfinite(abs(lam)):
        return "oscillates"
    size = abs(lam)
    if size < 1.0:
        return "alternates" if lam.real < -REAL_TOLERANCE else "converges"
    if abs(lam.imag) <= REAL_TOLERANCE * size and lam.real >= 1.0:
        return "drifts"
    return "oscillates"


def channel_eigenvalues(M: np.ndarray) -> np.ndarray:
    """Per channel j the eigenvalue of M whose mode lives mostly in s_j: eigenvalues and channels paired one to one
    so that the summed eigenvector components |v_jl| (each eigenvector scaled to a largest component of 1) are
    largest (the assignment problem); for a diagonal M, M_jj."""
    lam, vec = np.linalg.eig(M)
    weight = np.abs(vec) / np.abs(vec).max(axis=0, keepdims=True)
    rows, cols = optimize.linear_sum_assignment(weight, maximize=True)
    out = np.zeros(M.shape[0], dtype=complex)
    out[rows] = lam[cols]
    return out


def severity(verdict: str) -> int:
    """Position of a verdict in VERDICTS (0 the mildest)."""
    return VERDICTS.index(verdict)


def zoh_matrix(design: Design, plant: Plant, period: float, kappa: np.ndarray) -> np.ndarray:
    """The exact sampled linear loop (Part I, Sec. 4, for any design): plant x' = A(p) x + B(p) u discretised with u
    held over T (Phi, Gamma from one expm), u_k = -(K_E + diag(kappa) (CB)^T C) x_k (the law (28) linearised at
    s = 0, regulation): x_{k+1} = (Phi - Gamma (K_E + diag(kappa) (CB)^T C)) x_k. Finite slopes only."""
    n, m = design.n, design.m
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = plant.A * period, plant.B * period
    ex = expm(aug)
    gain = design.K_E + np.diag(kappa) @ design.CB.T @ design.C
    return ex[:n, :n] - ex[:n, n:] @ gain


def zoh_spectral_radius(design: Design, plant: Plant, period: float, kappa: np.ndarray) -> float | None:
    """Spectral radius of `zoh_matrix`; None for an infinite slope (sgn: no linearisation)."""
    if not np.all(np.isfinite(kappa)):
        return None
    return float(np.max(np.abs(np.linalg.eigvals(zoh_matrix(design, plant, period, kappa)))))


@dataclass
class PlantResult:
    """The rule on one plant: per channel its own eigenvalue and its verdict, the spectral radius of (P1)
    (inf with a pure-sgn channel) and of the exact ZOH map (None with a pure-sgn channel)."""

    plant: Plant
    eigenvalues: np.ndarray
    verdicts: list[str]
    radius: float
    zoh_radius: float | None


def evaluate_plant(design: Design, plant: Plant, period: float, s: Slopes) -> PlantResult:
    """(P1) on one plant. A pure-sgn channel (infinite slope) oscillates (lambda = -inf); the other channels are
    evaluated on the submatrix of (P1) without it (its bounded chatter is an input to them)."""
    m = design.m
    lam = np.full(m, complex(-np.inf), dtype=complex)
    finite = np.flatnonzero(~s.relay)
    radius = math.inf if s.relay.any() else 0.0
    if finite.size:
        full = first_order_matrix(design, plant.B, period, np.where(s.relay, 0.0, s.kappa))
        sub = full[np.ix_(finite, finite)]
        lam[finite] = channel_eigenvalues(sub)
        radius = max(radius, float(np.max(np.abs(np.linalg.eigvals(sub)))))
    return PlantResult(plant, lam, [classify(v) for v in lam], radius, zoh_spectral_radius(design, plant, period,
                                                                                          s.kappa))


def input_gains(design: Design, plant: Plant) -> np.ndarray:
    """b_j(p) = sgn((CB)_jj) (C B(p))_jj: per unit k_eff, what channel j's own term of (P1) takes from s_j per
    unit time (b_j <= 0: B(p) reverses the input's direction in s_j)."""
    return np.sign(np.diag(design.CB)) * np.diag(design.C @ plant.B)


def first_order_bound(design: Design, plant_list: list[Plant], period: float) -> np.ndarray:
    """(P2): bound_j = 2 / (T max_p b_j(p)) on k_eff_j; nan where b_j(p) <= 0 at every plant (no positive slope
    restores channel j)."""
    gains = np.array([input_gains(design, p) for p in plant_list]).max(axis=0)
    with np.errstate(divide="ignore"):
        return np.where(gains > 0, 2.0 / (period * np.where(gains > 0, gains, 1.0)), np.nan)


# ------------------------------------------------------------------------------------------------- reaching time
def _fuzzy_push(design: Design, j: int, phi: float, period: float, rate_scale: float, g0: float,
                u_max: float) -> float:
    """|u_sw,j + u_F,j| outside the layer at |phi_j| = phi, capped at u_max (u_eq taken as 0). (27): g0 + u_Fm
    tanh(phi/sigma_phi); (25): g0 + gamma phi with gamma = gamma_m (1 - exp(-|s_j|/sigma_s)), s_j = phi/(CB)_jj;
    (24) approaching the surface: gamma times exp(-|Delta s_j| / sigma_ds) with Delta s_j = T phi_j' / (CB)_jj,
    phi_j' = rate_scale * push (solved for push)."""
    par, law = design.fuzzy, design.fuzzy_law
    if law == "tanh":
        return min(g0 + float(par["u_Fm"][j] * math.tanh(phi / par["sigma_phi"][j])), u_max)
    if law not in ("gamma", "gamma_delta"):
        return min(g0, u_max)
    cb = abs(float(design.CB[j, j]))
    core = float(par["gamma_m"][j] * (1.0 - math.exp(-phi / (cb * par["sigma_s"][j]))) * phi)
    if law == "gamma":
        return min(g0 + core, u_max)
    c = period * rate_scale / (cb * float(par["sigma_ds"][j]))

    def excess(push: float) -> float:
        """push minus what that push gives through the (24) factor: zero at the self-consistent push."""
        return push - min(g0 + core * math.exp(-c * push), u_max)

    high = min(g0 + core, u_max)
    if excess(high) <= 0.0 or high <= 0.0:
        return high
    return float(optimize.brentq(excess, 0.0, high, xtol=1e-14 * max(high, 1e-300)))


def reaching_time(design: Design, j: int, phi0: float, rate_scale: float, g0: float, period: float) -> float:
    """Time for |phi_j| to fall from |phi0| to the layer's edge phi_bl,j (to 0 for sgn), with
    |phi_j|' = -rate_scale * push(|phi_j|), rate_scale = ((CB)^T C B_true)_jj, push = |u_sw,j + u_F,j| of
    `_fuzzy_push` (the gain at e = 0, no disturbance, the other channels' inputs ignored); 0 inside the layer, inf
    when nothing pushes (rate_scale <= 0, or no gain at the edge: g0 = 0 with phi_bl = 0)."""
    start, edge = abs(phi0), float(design.phi_bl[j])
    if start <= edge:
        return 0.0
    if rate_scale <= 0.0:
        return math.inf
    u_max = float(design.u_max[j])
    if _fuzzy_push(design, j, edge, period, rate_scale, g0, u_max) <= 0.0:
        return math.inf  # nothing pushes at the edge: the fuzzy terms vanish at phi = 0 (an exponential approach)

    def dt(phi: float) -> float:
        """d t / d |phi_j| at |phi_j| = phi."""
        return 1.0 / (rate_scale * _fuzzy_push(design, j, phi, period, rate_scale, g0, u_max))

    value, _ = integrate.quad(dt, edge, start, limit=200)
    return float(value)


# ------------------------------------------------------------------------------------------------- the report
@dataclass
class Suggestion:
    """Parameters that put the worst plant at `margin` of the bound, per channel, and the rule re-run with them."""

    margin: float
    phi_bl: np.ndarray
    fuzzy: dict[str, np.ndarray]
    notes: list[str]
    slopes: Slopes
    results: list[PlantResult]
    verdicts: list[str]


@dataclass
class PeriodReport:
    """The rule for one design at one sample period (see the module docstring)."""

    design: Design
    period: float
    plants_note: str
    slopes: Slopes
    bound: np.ndarray
    results: list[PlantResult]
    s0: np.ndarray | None = None
    s0_source: str = ""
    reaching: np.ndarray | None = None          # the longest over the plants
    reaching_nominal: np.ndarray | None = None
    suggestion: Suggestion | None = None
    results_at_zero: list[PlantResult] | None = None  # (21) laws: (P1) at the slope at s = 0 itself

    def verdicts_at_zero(self) -> list[str] | None:
        """(21) laws: per channel the most severe verdict over the plants at the slope at s = 0 itself (gamma = 0
        there, the switching term alone); None for the other laws (their slope at 0 is the rule's)."""
        if self.results_at_zero is None:
            return None
        return [max((r.verdicts[j] for r in self.results_at_zero), key=severity) for j in range(self.design.m)]

    @property
    def margin(self) -> np.ndarray:
        """k_eff_j / bound_j (inf for sgn, nan where there is no bound)."""
        with np.errstate(invalid="ignore"):
            return self.slopes.k_eff / self.bound

    def worst(self, j: int) -> PlantResult:
        """The plant with channel j's most severe verdict (ties: the largest |lambda|)."""
        return max(self.results, key=lambda r: (severity(r.verdicts[j]), abs(r.eigenvalues[j])))

    @property
    def verdicts(self) -> list[str]:
        """Per channel the most severe verdict over the plants."""
        return [self.worst(j).verdicts[j] for j in range(self.design.m)]

    @property
    def radius(self) -> float:
        """The largest spectral radius of (P1) over the plants."""
        return max(r.radius for r in self.results)

    @property
    def zoh_radius(self) -> float | None:
        """The largest spectral radius of the exact ZOH map over the plants (None with a pure-sgn channel)."""
        values = [r.zoh_radius for r in self.results]
        return None if any(v is None for v in values) else max(values)

    @property
    def ok(self) -> bool:
        """True when every channel converges or alternates on every plant."""
        return all(v in ("converges", "alternates") for v in self.verdicts)


def at_zero(s: Slopes) -> Slopes:
    """The slopes with kappa replaced by the slope at s = 0 itself (the (21) laws' sector term dropped)."""
    return Slopes(g0=s.g0, switching=s.switching, fuzzy=s.fuzzy, kappa=s.kappa_zero, kappa_zero=s.kappa_zero,
                  cb=s.cb)


def _evaluate_all(design: Design, plant_list: list[Plant], period: float, s: Slopes) -> list[PlantResult]:
    return [evaluate_plant(design, p, period, s) for p in plant_list]


def suggest(design: Design, plant_list: list[Plant], period: float, margin: float, bound: np.ndarray) -> Suggestion:
    """phi_bl (and sigma_phi for (27), gamma_m for (21)) with k_eff_j = margin * bound_j at the worst plant.

    The file's split of the slope between the switching and the fuzzy term is kept (both scaled by the same factor;
    for (27) u_Fm, the peak, is kept and sigma_phi scaled); with phi_bl = 0 (sgn, no finite split) the target is
    split equally between the two terms (all to the switching term without a fuzzy slope, all to the fuzzy term when
    g0 = 0). A channel without a bound or without any term to set keeps its parameters (a note says why)."""
    now = slopes(design)
    phi_bl = design.phi_bl.astype(float).copy()
    fuzzy = {k: v.astype(float).copy() for k, v in design.fuzzy.items()}
    notes: list[str] = []
    fuzzy_key = {"tanh": "sigma_phi", "gamma": "gamma_m", "gamma_delta": "gamma_m"}.get(design.fuzzy_law)
    can_fuzz = fuzzy_key is not None and not (design.fuzzy_law == "tanh" and np.all(design.fuzzy["u_Fm"] == 0))
    for j in range(design.m):
        if not np.isfinite(bound[j]):
            notes.append(f"channel {j + 1}: no bound (C B_true reverses its sign at every plant): parameters kept")
            continue
        target = margin * bound[j] / abs(float(design.CB[j, j]))  # the kappa_j with k_eff_j = margin * bound_j
        g0 = float(now.g0[j])
        fuzz_ok = can_fuzz and not (design.fuzzy_law == "tanh" and design.fuzzy["u_Fm"][j] == 0)
        if np.isfinite(now.kappa[j]) and now.kappa[j] > 0:
            sw, fz = target * now.switching[j] / now.kappa[j], target * now.fuzzy[j] / now.kappa[j]
        elif g0 > 0 and fuzz_ok:
            sw, fz = target / 2.0, target / 2.0
        elif g0 > 0:
            sw, fz = target, 0.0
        elif fuzz_ok:
            sw, fz = 0.0, target
        else:
            notes.append(f"channel {j + 1}: g0 = 0 and no fuzzy term: no slope to set, parameters kept")
            continue
        if g0 > 0:
            phi_bl[j] = g0 / sw
        if fuzz_ok and fuzzy_key == "sigma_phi":
            fuzzy["sigma_phi"][j] = fuzzy["u_Fm"][j] / fz
        elif fuzz_ok:
            fuzzy["gamma_m"][j] = fz
    s = slopes(design, phi_bl, fuzzy)
    results = _evaluate_all(design, plant_list, period, s)
    verdicts = [max((r.verdicts[j] for r in results), key=severity) for j in range(design.m)]
    return Suggestion(margin, phi_bl, fuzzy, notes, s, results, verdicts)


def evaluate(design: Design, period: float, s0: np.ndarray | None = None, s0_source: str = "",
             margin: float | None = None) -> PeriodReport:
    """The rule at sample period T: slopes, (P1) on every plant, (P2), the reaching time from s0 (if given) and the
    suggestion for `margin` (if given)."""
    plant_list, note = plants(design)
    s = slopes(design)
    bound = first_order_bound(design, plant_list, period)
    report = PeriodReport(design, period, note, s, bound, _evaluate_all(design, plant_list, period, s))
    if design.fuzzy_law in ("gamma", "gamma_delta"):
        report.results_at_zero = _evaluate_all(design, plant_list, period, at_zero(s))
    if s0 is not None:
        phi0 = design.CB.T @ s0
        times = np.array([[reaching_time(design, j, float(phi0[j]), float((design.CB.T @ design.C @ p.B)[j, j]),
                                         float(s.g0[j]), period) for j in range(design.m)] for p in plant_list])
        report.s0, report.s0_source = np.asarray(s0, float), s0_source
        report.reaching, report.reaching_nominal = times.max(axis=0), times[0]
    if margin is not None:
        report.suggestion = suggest(design, plant_list, period, margin, bound)
    return report


def _num(value: float) -> str:
    return "inf" if value == math.inf else ("-" if not math.isfinite(value) else f"{value:.4g}")


def _lam(value: complex) -> str:
    if not math.isfinite(abs(value)):
        return "-inf"
    return f"{value.real:.4g}" if value.imag == 0 else f"{value.real:.4g}{value.imag:+.4g}i"


def _where(result: PlantResult) -> str:
    values = ", ".join(f"{k} = {v:.4g}" for k, v in result.plant.values.items())
    return result.plant.label + (f" ({values})" if values else "")


def text(report: PeriodReport) -> str:
    """The section `design FILE --period T` prints."""
    d, s, T = report.design, report.slopes, report.period
    lines = [f"sample period T = {T:g} s: the first-order map near s = 0 (docs/sampling-rule.md, Part II)",
             "  s_{k+1} = (I - T C B_true K_s) s_k,  K_s = diag(kappa) (CB)^T,  kappa_j = g0_j / phi_bl_j + fuzzy "
             "slope at 0 (per unit phi)",
             f"  B_true: {report.plants_note}"]
    law = {"tanh": "u_Fm / sigma_phi (27)", "gamma": "gamma_m (21) with (25), sector bound",
           "gamma_delta": "gamma_m (21) with (24), sector bound", "none": "none"}[d.fuzzy_law]
    margin = report.margin
    for j in range(d.m):
        worst = report.worst(j)
        counts = {v: sum(r.verdicts[j] == v for r in report.results) for v in VERDICTS}
        spread = ", ".join(f"{v} {c}" for v, c in counts.items() if c)
        sgn = " (sgn)" if s.relay[j] else ""
        lines += [f"channel {j + 1}: g0 = {s.g0[j]:.4g}, phi_bl = {d.phi_bl[j]:.4g}{sgn}: switching slope "
                  f"{_num(s.switching[j])}; fuzzy {law}: {s.fuzzy[j]:.4g} (per unit phi)",
                  f"  k_eff = kappa |CB_jj| = {_num(s.k_eff[j])} per unit s; bound 2 / (T max_p b_j) = "
                  f"{_num(report.bound[j])}; margin k_eff / bound = {_num(margin[j])}",
                  f"  verdict: {worst.verdicts[j]} (worst: {_where(worst)}, lambda = {_lam(worst.eigenvalues[j])}; "
                  f"plants: {spread})"]
        if report.results_at_zero is not None:
            lines.append(f"  at s = 0 itself (gamma of (24)/(25) is 0 there): k = {_num(s.k_zero[j])}, "
                         f"{_num(s.k_zero[j] / report.bound[j])} of the bound, verdict {report.verdicts_at_zero()[j]}; "
                         "the verdict above (sector bound) covers |s_j| >> sigma_s,j")
        if report.reaching is not None:
            lines.append(f"  reaching time to |phi_j| <= phi_bl_j from s0: {_num(report.reaching[j])} s "
                         f"(nominal plant {_num(report.reaching_nominal[j])} s)")
    lines.append(f"spectral radius of I - T C B_true K_s, largest over the plants: {_num(report.radius)}")
    zoh = report.zoh_radius
    lines.append("exact ZOH map of the linear loop (u_eq held too): spectral radius " +
                 ("- (sgn: no linearisation)" if zoh is None else f"{zoh:.4g}, largest over the plants"))
    if zoh is not None and (zoh >= 1.0) == report.ok:
        lines.append("  the exact map and the first-order map disagree at this T: the plant's own dynamics over T "
                     "matter (docs/sampling-rule.md, Part II)")
    if report.s0 is not None:
        lines.append(f"s0 = {report.s0.tolist()} ({report.s0_source})")
    else:
        lines.append("no --s0 and no design scenario of this file: reaching time not estimated")
    if report.suggestion is not None:
        sg = report.suggestion
        lines.append(f"suggested for margin {sg.margin:g} (worst plant at {sg.margin:g} of the bound):")
        for j in range(d.m):
            parts = [f"phi_bl = {sg.phi_bl[j]:.6g}"]
            if d.fuzzy_law == "tanh":
                parts += [f"u_Fm = {sg.fuzzy['u_Fm'][j]:.6g}", f"sigma_phi = {sg.fuzzy['sigma_phi'][j]:.6g}"]
            elif d.fuzzy_law in ("gamma", "gamma_delta"):
                parts.append(f"gamma_m = {sg.fuzzy['gamma_m'][j]:.6g}")
            lines.append(f"  channel {j + 1}: {', '.join(parts)}: k_eff = {_num(sg.slopes.k_eff[j])}, verdict "
                         f"{sg.verdicts[j]}")
        lines += [f"  {note}" for note in sg.notes]
        zoh_after = [r.zoh_radius for r in sg.results]
        lines.append(f"  spectral radius with them: {_num(max(r.radius for r in sg.results))}; exact ZOH map: " +
                     ("-" if any(v is None for v in zoh_after) else f"{max(zoh_after):.4g}"))
    lines.append("verdict: " + ("every channel converges or alternates on every plant" if report.ok else
                                "NOT converging: " + ", ".join(f"channel {j + 1} {v}" for j, v in
                                                               enumerate(report.verdicts)
                                                               if v not in ("converges", "alternates"))))
    return "\n".join(lines) + "\n"


def document(report: PeriodReport) -> dict:
    """The JSON document of --json (non-finite numbers become null when written by harness.output.results)."""
    d, s = report.design, report.slopes
    channels = []
    at0 = report.verdicts_at_zero()
    for j in range(d.m):
        worst = report.worst(j)
        lam = worst.eigenvalues[j]
        entry = {"channel": j + 1, "sgn": bool(s.relay[j]), "g0": s.g0[j], "phi_bl": d.phi_bl[j],
                 "switching_slope": s.switching[j], "fuzzy_slope": s.fuzzy[j], "k_eff": s.k_eff[j],
                 "k_at_zero": s.k_zero[j], "bound": report.bound[j], "margin": report.margin[j],
                 "verdict": worst.verdicts[j], "verdict_at_zero": worst.verdicts[j] if at0 is None else at0[j],
                 "worst_plant": worst.plant.label, "worst_plant_parameters": worst.plant.values,
                 "eigenvalue": [lam.real, lam.imag] if math.isfinite(abs(lam)) else None,
                 "plants_by_verdict": {v: sum(r.verdicts[j] == v for r in report.results) for v in VERDICTS},
                 "reaching_time": None if report.reaching is None else report.reaching[j],
                 "reaching_time_nominal": None if report.reaching_nominal is None else report.reaching_nominal[j]}
        channels.append(entry)
    doc: dict = {"design": d.name, "file": str(d.path), "period": report.period, "n": d.n, "m": d.m,
                 "fuzzy_law": d.fuzzy_law, "switching_law": d.switching_law, "plants": report.plants_note,
                 "plant_count": len(report.results), "spectral_radius": report.radius,
                 "zoh_spectral_radius": report.zoh_radius, "converging": report.ok,
                 "s0": None if report.s0 is None else report.s0.tolist(), "s0_source": report.s0_source or None,
                 "units": {"k_eff": "u_j per unit s_j", "k_at_zero": "u_j per unit s_j", "bound": "u_j per unit s_j",
                           "switching_slope": "u_j per unit phi_j", "fuzzy_slope": "u_j per unit phi_j",
                           "reaching_time": "s", "period": "s"},
                 "channels": channels}
    if report.suggestion is not None:
        sg = report.suggestion
        doc["suggestion"] = {"margin": sg.margin, "notes": sg.notes,
                             "spectral_radius": max(r.radius for r in sg.results),
                             "zoh_spectral_radius": None if any(r.zoh_radius is None for r in sg.results) else
                             max(r.zoh_radius for r in sg.results),
                             "channels": [{"channel": j + 1, "phi_bl": sg.phi_bl[j],
                                           **({"u_Fm": sg.fuzzy["u_Fm"][j], "sigma_phi": sg.fuzzy["sigma_phi"][j]}
                                              if d.fuzzy_law == "tanh" else {}),
                                           **({"gamma_m": sg.fuzzy["gamma_m"][j]}
                                              if d.fuzzy_law in ("gamma", "gamma_delta") else {}),
                                           "k_eff": sg.slopes.k_eff[j], "verdict": sg.verdicts[j]}
                                          for j in range(d.m)]}
    return doc
