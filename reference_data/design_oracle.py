#!/usr/bin/env python3
"""Independent numpy/scipy oracle for Section II of the paper: the FSMC of any linear plant with n states, m inputs.

Written from the paper (Ha, Nguyen, Rye, Durrant-Whyte, "Fuzzy Sliding-Mode Controllers with Applications", IEEE
Trans. Ind. Electron. 48(1), 2001, Section II) in plain numpy/scipy. It shares no code with fmu_src/, harness/ or
build_fmu.py, so that it can serve as the oracle of the design-file FMUs. It reads design files (designs/*.toml) and
design scenario files (designs/scenarios/*.toml) itself.

Contents
    synthesis   sliding_surface(A, B, poles): C from requested sliding poles. m = 1: Ackermann's formula places the
                n-1 poles and one eigenvalue at 0 (Remark 3), C spans the left null space of A - b k_E (10), scaled to
                c_n = 1. m > 1: regular form (orthogonal T with T B = [0; B2]), the sliding dynamics A11 - A12 M are
                assigned by a single-input reduction (a fixed random feedback makes the pair cyclic, then Ackermann),
                C = B2^-1 [M I] T, so CB = I (when n - m <= m and A12 has full row rank, M = A12^+ (A11 - L) with L
                real block-diagonal holding the poles: minimum-norm and diagonalisable). Either way
                K_E = (CB)^-1 C A (9) and C (A - B K_E) = 0.
    law         control(design, x, x_ref, dx_ref, s_prev) -> ControlOutput (u, u_eq, u_sw, u_fuzzy, s, phi), the law
                of (4), (9), (14)/(16), (15), (21)+(24)/(25) or (27), (28) in error coordinates e = x - x_ref.
    simulation  simulate(...): x' = (A + dA) x + (B + dB) u + w with u held over each sample period T and dA, dB, w
                held over each sample, integrated exactly (matrix exponential of the augmented system) on q
                sub-steps per sample; returns the state at every sub-step and the held u, s, phi of every sample.
    bounds      matching_bounds(A_hat, B_hat, vertices): delta, epsilon of (3) from perturbed (A, B) and the part of
                each perturbation that is not in the range of B (unmatched).
    scenarios   load_design_scenario(path): a design scenario file (designs/scenarios/*.toml) read by this module
                itself: the run's grid, x0, the plant the controller meets, the step reference and disturbance
                sampled on the grid, and the design with the scenario's controller start values (law()). Where C
                is not unique (m > 1 with poles, Remark 2) law() takes the FMU's C and checks it (check_surface).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

FUZZY_LAWS = ("none", "tanh", "gamma_delta", "gamma")
SWITCHING_LAWS = ("robust", "known_plant")

# Schema of a design file (issue 11 part 1): table -> (required keys, optional keys). [sliding] needs exactly one of
# poles / C; [fuzzy] needs the parameters of its law (FUZZY_PARAMS) and may carry the others.
SCHEMA: dict[str, tuple[set[str], set[str]]] = {
    "design": ({"name", "description", "source"}, set()),
    "plant": ({"A", "B"}, {"states", "state_units", "inputs", "input_units"}),  # names and units: not the law's
    "sliding": (set(), {"poles", "C"}),
    "bounds": ({"delta", "epsilon", "upsilon"}, set()),
    "switching": ({"law", "phi_bl"}, set()),
    "fuzzy": ({"law"}, {"u_Fm", "sigma_phi", "gamma_m", "sigma_s", "sigma_ds"}),
    "limits": ({"u_max"}, set()),
}
FUZZY_PARAMS: dict[str, tuple[str, ...]] = {
    "none": (),
    "tanh": ("u_Fm", "sigma_phi"),
    "gamma_delta": ("gamma_m", "sigma_s", "sigma_ds"),
    "gamma": ("gamma_m", "sigma_s"),
}


class DesignError(ValueError):
    """A design that cannot be synthesised or a design file that does not follow the schema."""


# ============================================================================================== synthesis
def expand_poles(poles: Iterable) -> np.ndarray:
    """Return the complex eigenvalues a `poles` list denotes: a number is a real pole, [re, im] is re +- i im."""
    out: list[complex] = []
    for p in poles:
        if isinstance(p, (list, tuple, np.ndarray)):
            if len(p) != 2:
                raise DesignError(f"a complex pole is [re, im], got {p!r}")
            re, im = float(p[0]), float(p[1])
            if im == 0.0:
                raise DesignError(f"a complex pole needs im != 0, got {p!r}")
            out += [complex(re, abs(im)), complex(re, -abs(im))]
        else:
            out.append(complex(float(p), 0.0))
    return np.array(out, dtype=complex)


def real_poly(roots: np.ndarray) -> np.ndarray:
    """Coefficients (highest power first) of prod (s - r) for a conjugate-closed set of roots, as real numbers."""
    c = np.poly(roots) if len(roots) else np.array([1.0 + 0j])
    if np.max(np.abs(c.imag)) > 1e-9 * max(1.0, float(np.max(np.abs(c)))):
        raise DesignError("the poles are not closed under complex conjugation")
    return c.real


def matrix_poly(A: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """p(A) by Horner's rule for coefficients given highest power first."""
    P = np.zeros_like(A)
    eye = np.eye(A.shape[0])
    for c in coeffs:
        P = P @ A + c * eye
    return P


def controllability_matrix(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """[B, AB, ..., A^(n-1) B]."""
    blocks = [B]
    for _ in range(A.shape[0] - 1):
        blocks.append(A @ blocks[-1])
    return np.hstack(blocks)


def is_controllable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> bool:
    """Rank test on the column-scaled controllability matrix (smallest/largest singular value > tol)."""
    Q = controllability_matrix(A, B)
    Q = Q / np.maximum(np.linalg.norm(Q, axis=0), 1e-300)
    sv = np.linalg.svd(Q, compute_uv=False)
    return bool(sv[A.shape[0] - 1] > tol * sv[0])


def ackermann(A: np.ndarray, b: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """Row k with eig(A - b k) = roots (single input), by Ackermann's formula k = e_n^T Q^-1 p(A)."""
    n = A.shape[0]
    Q = controllability_matrix(A, b.reshape(n, 1))
    en = np.zeros(n)
    en[-1] = 1.0
    q = np.linalg.solve(Q.T, en)  # q^T = e_n^T Q^-1
    return q @ matrix_poly(A, real_poly(roots))


def left_null_space(M: np.ndarray, dim: int) -> np.ndarray:
    """`dim` orthonormal rows spanning the left null space of M (the rows y with y M = 0), from the SVD of M^T."""
    _, sv, vh = np.linalg.svd(M.T)
    return vh[M.shape[0] - dim:, :].copy()


def real_block_diagonal(roots: np.ndarray) -> np.ndarray:
    """A real matrix with eigenvalues `roots` (conjugate-closed): reals on the diagonal, each pair re +- i im as the
    block [[re, im], [-im, re]]; diagonalisable even for repeated poles."""
    k = len(roots)
    L = np.zeros((k, k))
    i = 0
    for r in sorted(roots, key=lambda z: (z.real, -z.imag)):
        if abs(r.imag) > 0 and r.imag < 0:
            continue  # the partner of a pair already placed
        if r.imag == 0:
            L[i, i] = r.real
            i += 1
        else:
            L[i:i + 2, i:i + 2] = [[r.real, r.imag], [-r.imag, r.real]]
            i += 2
    if i != k:
        raise DesignError("the poles are not closed under complex conjugation")
    return L


def place_multi_input(A: np.ndarray, B: np.ndarray, roots: np.ndarray, seed: int = 7) -> np.ndarray:
    """F with eig(A - B F) = roots for a multi-input pair, any multiplicities.

    Single-input reduction (Heymann): with a fixed pseudo-random F0 and g, (A - B F0, B g) is controllable for almost
    every choice; Ackermann's formula then gives k and F = F0 + g k. Retries with other draws if the reduced pair is
    badly conditioned.
    """
    n, m = B.shape
    rng = np.random.default_rng(seed)
    scale = max(1.0, float(np.linalg.norm(A, 2)) / max(float(np.linalg.norm(B, 2)), 1e-300))
    for attempt in range(20):
        F0 = np.zeros((m, n)) if attempt == 0 and m == 1 else scale * rng.standard_normal((m, n))
        g = rng.standard_normal(m)
        A0, b0 = A - B @ F0, B @ g
        Q = controllability_matrix(A0, b0.reshape(n, 1))
        if np.linalg.cond(Q) < 1e10:
            return F0 + np.outer(g, ackermann(A0, b0, roots))
    raise DesignError("pole placement failed: no well-conditioned single-input reduction found")


def sliding_surface(A: np.ndarray, B: np.ndarray, poles: Iterable) -> np.ndarray:
    """C (m x n) whose sliding dynamics have the n - m requested poles; c_n = 1 for m = 1, CB = I for m > 1.

    m = 1 (Remark 3): k_E by Ackermann for the poles and one eigenvalue at 0, C the left null vector of A - b k_E (10).
    m > 1 (Remark 2, one of the many solutions): regular form T B = [0; B2] with T orthogonal; on s = 0, x2 = -M x1 and
    x1' = (A11 - A12 M) x1. If n - m <= m and A12 has full row rank, M = A12^+ (A11 - L) with L real block-diagonal
    holding the poles; otherwise M from place_multi_input. C = B2^-1 [M I] T, so CB = I.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n, m = B.shape
    roots = expand_poles(poles)
    if len(roots) != n - m:
        raise DesignError(f"need n - m = {n - m} sliding poles, got {len(roots)}")
    if np.any(roots.real >= 0.0):
        raise DesignError("sliding poles must lie in the open left half plane")
    if not is_controllable(A, B):
        raise DesignError("(A, B) is not controllable")
    if m == 1:
        k = ackermann(A, B[:, 0], np.concatenate([roots, [0.0]]))
        c = left_null_space(A - np.outer(B[:, 0], k), 1)[0]
        if abs(c[-1]) < 1e-9 * np.max(np.abs(c)):
            raise DesignError("c_n = 0: the surface cannot be normalised to c_n = 1")
        return (c / c[-1]).reshape(1, n)
    # regular form: the last m rows of T span range(B) (T orthogonal, T B = [0; B2])
    q, _ = np.linalg.qr(B, mode="complete")
    T = np.vstack([q[:, m:].T, q[:, :m].T])
    At, Bt = T @ A @ T.T, T @ B
    A11, A12, B2 = At[: n - m, : n - m], At[: n - m, n - m:], Bt[n - m:, :]
    if n - m <= m and np.linalg.svd(A12, compute_uv=False)[-1] > 1e-6 * max(1.0, np.linalg.norm(A12, 2)):
        # A12 has full row rank: M = A12^+ (A11 - L) makes A11 - A12 M = L, a real block-diagonal matrix with the
        # poles (minimum-norm M, sliding dynamics diagonalisable even for repeated poles)
        M = np.linalg.pinv(A12) @ (A11 - real_block_diagonal(roots))
    else:
        M = place_multi_input(A11, A12, roots)
    return np.linalg.solve(B2, np.hstack([M, np.eye(m)]) @ T)


def equivalent_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """K_E = (CB)^-1 C A, (9)."""
    return np.linalg.solve(C @ B, C @ A)


def surface_coordinates(B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(W, P, Q): W ((n-m) x n) orthonormal rows with W B = 0, and [P Q] = [W; C]^-1, so x = P (W x) + Q (C x)."""
    n, m = B.shape
    W = left_null_space(B, n - m)
    inv = np.linalg.inv(np.vstack([W, C]))
    return W, inv[:, : n - m], inv[:, n - m:]


# ============================================================================================== design
@dataclass
class Design:
    """A complete design: nominal plant (1), surface C, bounds (3), switching and fuzzy laws, limits (28).

    K_E (9), CB, its inverse and the gain rows of (14) are computed at construction: build a new Design (rather than
    assigning to A, B, C, delta, epsilon or phi_bl) to change them. Vectors left None default to 0 (u_max: no limit,
    sigma_*: 1).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    delta: np.ndarray
    epsilon: float
    upsilon: np.ndarray
    switching: str = "robust"
    phi_bl: np.ndarray | None = None
    fuzzy: str = "none"
    u_Fm: np.ndarray | None = None
    sigma_phi: np.ndarray | None = None
    gamma_m: np.ndarray | None = None
    sigma_s: np.ndarray | None = None
    sigma_ds: np.ndarray | None = None
    u_max: np.ndarray | None = None
    name: str = ""
    poles: np.ndarray | None = None
    K_E: np.ndarray = field(init=False)
    CB: np.ndarray = field(init=False)
    CB_inv: np.ndarray = field(init=False)
    gain_rows: np.ndarray = field(init=False)
    has_bl: bool = field(init=False)
    KC: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.A = np.asarray(self.A, float)
        self.B = np.asarray(self.B, float)
        self.C = np.asarray(self.C, float)
        n, m = self.B.shape
        if self.A.shape != (n, n) or self.C.shape != (m, n):
            raise DesignError(f"dimensions: A {self.A.shape}, B {self.B.shape}, C {self.C.shape}")
        self.CB = self.C @ self.B
        if np.linalg.cond(self.CB) > 1e12:
            raise DesignError("CB is singular or ill-conditioned")
        self.CB_inv = np.linalg.inv(self.CB)
        self.K_E = equivalent_gain(self.A, self.B, self.C)
        vec = lambda v, k, d: np.full(k, d) if v is None else np.asarray(v, float).reshape(k)  # noqa: E731
        self.delta = vec(self.delta, n, 0.0)
        self.upsilon = vec(self.upsilon, m, 0.0)
        self.phi_bl = vec(self.phi_bl, m, 0.0)
        self.u_Fm = vec(self.u_Fm, m, 0.0)
        self.sigma_phi = vec(self.sigma_phi, m, 1.0)
        self.gamma_m = vec(self.gamma_m, m, 0.0)
        self.sigma_s = vec(self.sigma_s, m, 1.0)
        self.sigma_ds = vec(self.sigma_ds, m, 1.0)
        self.u_max = vec(self.u_max, m, np.inf)
        if not 0.0 <= self.epsilon < 1.0:
            raise DesignError(f"epsilon must be in [0, 1), got {self.epsilon}")
        self.has_bl = bool(np.any(self.phi_bl > 0.0))
        self.KC = np.vstack([self.K_E, self.C])  # one product gives K_E e and s = C e
        self.gain_rows = self.delta[None, :] + self.epsilon * np.abs(self.K_E)  # delta_i + eps |K_E,ji| of (14)
        if self.switching not in SWITCHING_LAWS or self.fuzzy not in FUZZY_LAWS:
            raise DesignError(f"unknown law: switching {self.switching!r}, fuzzy {self.fuzzy!r}")

    @property
    def n(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    def switching_gain(self, e: np.ndarray) -> np.ndarray:
        """The bracket of (14), (upsilon_j + sum_i (delta_i + eps |K_E,ji|) |e_i|)/(1 - eps), or upsilon_j for (16)."""
        if self.switching == "known_plant":
            return self.upsilon.copy()
        return (self.upsilon + self.gain_rows @ np.abs(e)) / (1.0 - self.epsilon)


@dataclass(frozen=True)
class ControlOutput:
    """One evaluation of the law: u (28) saturated, its parts, s (4) and phi (15)."""

    u: np.ndarray
    u_eq: np.ndarray
    u_sw: np.ndarray
    u_fuzzy: np.ndarray
    s: np.ndarray
    phi: np.ndarray


def fuzzy_gamma(d: Design, s: np.ndarray, s_prev: np.ndarray | None) -> np.ndarray:
    """gamma_j of (24) (law gamma_delta, Delta s_j = s_j - s_prev_j) or (25) (law gamma, or where s_j Delta s_j = 0)."""
    gamma = d.gamma_m * (1.0 - np.exp(-np.abs(s) / d.sigma_s))  # (25)
    if d.fuzzy == "gamma_delta" and s_prev is not None:
        ds = s - s_prev
        small_ds = np.exp(-np.abs(ds) / d.sigma_ds)
        prod = s * ds
        factor = np.where(prod > 0, 1.0 - small_ds, small_ds)  # (24): moving away / approaching the surface
        gamma = np.where(prod == 0, gamma, gamma * factor)     # (25) where s_j Delta s_j = 0
    return gamma


def control(d: Design, x: Sequence[float], x_ref: Sequence[float] | None = None,
            dx_ref: Sequence[float] | None = None, s_prev: Sequence[float] | None = None) -> ControlOutput:
    """The FSMC law for one sample, in error coordinates e = x - x_ref.

    s = C e (4); phi = (CB)^T s (15); u_eq = -K_E e + (CB)^-1 C (dx_ref - A x_ref) (7)-(9) with the tracking term;
    u_sw,j = -gain_j * sw_j with gain of (14) (|e_i| for |x_i|) or (16), sw_j = sgn(phi_j) or sat(phi_j/phi_bl_j) when
    phi_bl_j > 0; u_fuzzy by (27) -u_Fm tanh(phi/sigma_phi) or (21) -gamma phi with gamma of (24)/(25);
    u = clip(u_eq + u_sw + u_fuzzy, -u_max, u_max) (28). s_prev is s of the previous sample (None on the first).
    x_ref None means x_ref = 0 and dx_ref = 0 (regulation).
    """
    m = d.m
    x = np.asarray(x, float)
    if x_ref is None:
        e = x
        ks = d.KC @ e
        u_eq = -ks[:m]
    else:
        x_ref = np.asarray(x_ref, float)
        dx_ref = np.zeros(d.n) if dx_ref is None else np.asarray(dx_ref, float)
        e = x - x_ref
        ks = d.KC @ e
        u_eq = d.CB_inv @ (d.C @ (dx_ref - d.A @ x_ref)) - ks[:m]
    s = ks[m:]  # (4)
    phi = d.CB.T @ s  # (15)
    sw = np.sign(phi)
    if d.has_bl:
        bl = d.phi_bl > 0.0
        sw = np.where(bl, np.minimum(np.maximum(phi / np.where(bl, d.phi_bl, 1.0), -1.0), 1.0), sw)
    u_sw = -d.switching_gain(e) * sw  # (14) / (16)
    if d.fuzzy == "tanh":
        u_f = -d.u_Fm * np.tanh(phi / d.sigma_phi)  # (27)
    elif d.fuzzy == "none":
        u_f = np.zeros(m)
    else:
        u_f = -fuzzy_gamma(d, s, None if s_prev is None else np.asarray(s_prev, float)) * phi  # (21)
    u = np.minimum(np.maximum(u_eq + u_sw + u_f, -d.u_max), d.u_max)  # (28)
    return ControlOutput(u=u, u_eq=u_eq, u_sw=u_sw, u_fuzzy=u_f, s=s, phi=phi)


# ============================================================================================== simulation
@dataclass(frozen=True)
class Perturbation:
    """dA, dB, w held over one or more samples (same object = same values, so the discretisation is reused)."""

    dA: np.ndarray
    dB: np.ndarray
    w: np.ndarray


@dataclass
class Trajectory:
    """Result of simulate() over N samples of period T, each split into q sub-steps of T/q.

    t, x: the sub-step grid (N q + 1 points) and the state on it. dx[k, i]: x' at t_k + i T/q, i = 0..q, with the
    u held over sample k (i = q is the left limit at t_(k+1)). Per sample k: t_sample, u, u_eq, u_sw, u_fuzzy, s, phi
    of the law at t_k, and pert[k] the Perturbation the plant used over [t_k, t_(k+1)).
    """

    t: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    t_sample: np.ndarray
    u: np.ndarray
    u_eq: np.ndarray
    u_sw: np.ndarray
    u_fuzzy: np.ndarray
    s: np.ndarray
    phi: np.ndarray
    pert: list


def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a degree-18 Taylor polynomial.

    M is scaled by 2^-s so that ||M 2^-s||_1 <= 1/2; the truncation error is then below 0.5^19/19! ~ 1.6e-23
    relative, so the result is exact to rounding (unit-tested against scipy.linalg.expm). Used instead of
    scipy.linalg.expm because that one's linear solve costs milliseconds on small matrices with threaded BLAS.
    """
    norm = float(np.abs(M).sum(axis=0).max()) if M.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = M / (2.0 ** s)
    eye = np.eye(M.shape[0])
    E = eye.copy()
    for k in range(18, 0, -1):  # Horner: I + X/1 (I + X/2 (I + ... (I + X/18)))
        E = eye + (X @ E) / k
    for _ in range(s):
        E = E @ E
    return E


def discretise(Ap: np.ndarray, Bp: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of x' = Ap x + Bp u + w over h: (Phi, Gamma_u, Gamma_w) from one expm of
    [[Ap, Bp, I], [0, 0, 0]] h."""
    n, m = Bp.shape
    M = np.zeros((2 * n + m, 2 * n + m))
    M[:n, :n] = Ap
    M[:n, n:n + m] = Bp
    M[:n, n + m:] = np.eye(n)
    E = expm(M * h)
    return E[:n, :n], E[:n, n:n + m], E[:n, n + m:]


def _substep_maps(Ap: np.ndarray, Bp: np.ndarray, h: float, q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For i = 1..q: Phi^i, and the maps of u and w to x(t_k + i h) (sums of Phi^l Gamma, l < i), stacked."""
    Phi, Gu, Gw = discretise(Ap, Bp, h)
    n = Ap.shape[0]
    P = np.zeros((q, n, n))
    Su = np.zeros((q,) + Gu.shape)
    Sw = np.zeros((q, n, n))
    Pi, su, sw = np.eye(n), np.zeros_like(Gu), np.zeros((n, n))
    for i in range(q):
        su, sw = Phi @ su + Gu, Phi @ sw + Gw
        Pi = Phi @ Pi
        P[i], Su[i], Sw[i] = Pi, su, sw
    return P, Su, Sw


def simulate(d: Design, x0: Sequence[float], T: float, N: int, q: int = 1,
             perturbation: Callable[[int, float], Perturbation] | None = None,
             reference: Callable[[float], tuple[np.ndarray, np.ndarray]] | None = None) -> Trajectory:
    """Sampled-data closed loop over N periods T, each split into q exact sub-steps.

    At t_k = k T the law control() samples x(t_k), x_ref(t_k), dx_ref(t_k) (reference(t) -> (x_ref, dx_ref); zero if
    None) and s of the previous sample; u is held over [t_k, t_k + T). The plant x' = (A + dA) x + (B + dB) u + w
    uses the Perturbation returned by perturbation(k, t_k), held over the same period (None: the nominal plant); its
    exact discretisation is recomputed only when a different Perturbation object is returned.
    """
    n, m = d.n, d.m
    h = T / q
    zero = Perturbation(np.zeros((n, n)), np.zeros((n, m)), np.zeros(n))
    x = np.asarray(x0, float).copy()
    xs = np.zeros((N * q + 1, n))
    dxs = np.zeros((N, q + 1, n))
    outs: dict[str, np.ndarray] = {k: np.zeros((N, m)) for k in ("u", "u_eq", "u_sw", "u_fuzzy", "s", "phi")}
    xs[0] = x
    s_prev = None
    cache_key, cache = None, None
    perts = []
    for k in range(N):
        tk = k * T
        if reference is None:
            o = control(d, x, None, None, s_prev)
        else:
            xr, dxr = reference(tk)
            o = control(d, x, xr, dxr, s_prev)
        s_prev = o.s
        for name in outs:
            outs[name][k] = getattr(o, name)
        p = perturbation(k, tk) if perturbation is not None else zero
        perts.append(p)
        if p is not cache_key:
            Ap, Bp = d.A + p.dA, d.B + p.dB
            cache = (Ap, Bp) + _substep_maps(Ap, Bp, h, q)
            cache_key = p
        Ap, Bp, P, Su, Sw = cache
        pts = P @ x + Su @ o.u + Sw @ p.w           # (q, n): x at t_k + i h, i = 1..q
        xs[k * q + 1:(k + 1) * q + 1] = pts
        force = Bp @ o.u + p.w
        dxs[k, 0] = Ap @ x + force
        dxs[k, 1:] = pts @ Ap.T + force
        x = pts[-1]
    t = np.arange(N * q + 1) * h
    return Trajectory(t=t, x=xs, dx=dxs, t_sample=np.arange(N) * T, pert=perts, **outs)


# ============================================================================================== bounds
@dataclass(frozen=True)
class MatchingBounds:
    """delta (n), epsilon of (3) over the given vertices, and the largest unmatched residuals (0 if matched)."""

    delta: np.ndarray
    epsilon: float
    unmatched_dA: float   # max over vertices of ||dA - B D||_max, D = B^+ dA
    unmatched_dB: float   # max over vertices of ||dB - B E||_max
    offdiag_E: float      # max |E_jk|, j != k (3b needs E diagonal)


def matching_bounds(A_hat: np.ndarray, B_hat: np.ndarray,
                    vertices: Iterable[tuple[np.ndarray, np.ndarray]]) -> MatchingBounds:
    """delta_i = max_p max_j |D_ji(p)|, epsilon = max_p max_j |E_jj(p)| with D = B^+ (A(p) - A_hat),
    E = B^+ (B(p) - B_hat) (B^+ the pseudo-inverse: exact when the perturbation is in the range of B), and the
    residuals that are not."""
    A_hat, B_hat = np.asarray(A_hat, float), np.asarray(B_hat, float)
    Bp = np.linalg.pinv(B_hat)
    n, m = B_hat.shape
    delta, eps, ua, ub, off = np.zeros(n), 0.0, 0.0, 0.0, 0.0
    for Av, Bv in vertices:
        dA, dB = np.asarray(Av, float) - A_hat, np.asarray(Bv, float) - B_hat
        D, E = Bp @ dA, Bp @ dB
        delta = np.maximum(delta, np.max(np.abs(D), axis=0))
        eps = max(eps, float(np.max(np.abs(np.diag(E)))))
        ua = max(ua, float(np.max(np.abs(dA - B_hat @ D))))
        ub = max(ub, float(np.max(np.abs(dB - B_hat @ E))))
        if m > 1:
            off = max(off, float(np.max(np.abs(E - np.diag(np.diag(E))))))
    return MatchingBounds(delta=delta, epsilon=eps, unmatched_dA=ua, unmatched_dB=ub, offdiag_E=off)


# ============================================================================================== design files
def _matrix(value: object, rows: int | None, cols: int | None, where: str) -> np.ndarray:
    """A row-major list of lists of numbers as an array of the given shape (None: any)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DesignError(f"{where}: not a matrix of numbers") from exc
    if arr.ndim != 2 or (rows is not None and arr.shape[0] != rows) or (cols is not None and arr.shape[1] != cols):
        raise DesignError(f"{where}: expected shape ({rows}, {cols}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{where}: not finite")
    return arr


def _vector(value: object, k: int, where: str) -> np.ndarray:
    """A list of k finite numbers."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DesignError(f"{where}: not a list of numbers") from exc
    if arr.shape != (k,) or not np.all(np.isfinite(arr)):
        raise DesignError(f"{where}: expected {k} finite numbers, got {value!r}")
    return arr


def check_schema(doc: dict, where: str) -> None:
    """Exactly the tables and keys of SCHEMA (and the optional [uncertainty] table, the physical model behind the
    bounds, which the oracle does not use): missing or unknown keys raise DesignError naming file and key."""
    for table in doc:
        if table not in SCHEMA and table != "uncertainty":
            raise DesignError(f"{where}: unknown table [{table}]")
    for table, (required, optional) in SCHEMA.items():
        if table not in doc:
            raise DesignError(f"{where}: missing table [{table}]")
        keys = set(doc[table])
        for k in sorted(required - keys):
            raise DesignError(f"{where}: [{table}] missing key {k!r}")
        for k in sorted(keys - required - optional):
            raise DesignError(f"{where}: [{table}] unknown key {k!r}")
    if len(set(doc["sliding"]) & {"poles", "C"}) != 1:
        raise DesignError(f"{where}: [sliding] needs exactly one of 'poles' or 'C'")
    law = doc["fuzzy"]["law"]
    if law not in FUZZY_PARAMS:
        raise DesignError(f"{where}: [fuzzy] law {law!r} is not one of {list(FUZZY_PARAMS)}")
    for k in FUZZY_PARAMS[law]:
        if k not in doc["fuzzy"]:
            raise DesignError(f"{where}: [fuzzy] law {law!r} needs key {k!r}")


def load_design(path: str | Path) -> Design:
    """Read a designs/*.toml file (schema of issue 11 part 1) and synthesise C from the poles if they are given."""
    path = Path(path)
    with open(path, "rb") as fh:
        doc = tomllib.load(fh)
    where = path.name
    check_schema(doc, where)
    A = _matrix(doc["plant"]["A"], None, None, f"{where}: [plant] A")
    n = A.shape[0]
    B = _matrix(doc["plant"]["B"], n, None, f"{where}: [plant] B")
    m = B.shape[1]
    poles = None
    if "poles" in doc["sliding"]:
        poles = expand_poles(doc["sliding"]["poles"])
        C = sliding_surface(A, B, doc["sliding"]["poles"])
    else:
        C = _matrix(doc["sliding"]["C"], m, n, f"{where}: [sliding] C")
    fz = doc["fuzzy"]
    get = lambda key: _vector(fz[key], m, f"{where}: [fuzzy] {key}") if key in fz else None  # noqa: E731
    return Design(A=A, B=B, C=C, delta=_vector(doc["bounds"]["delta"], n, f"{where}: [bounds] delta"),
                  epsilon=float(doc["bounds"]["epsilon"]),
                  upsilon=_vector(doc["bounds"]["upsilon"], m, f"{where}: [bounds] upsilon"),
                  switching=doc["switching"]["law"],
                  phi_bl=_vector(doc["switching"]["phi_bl"], m, f"{where}: [switching] phi_bl"),
                  fuzzy=fz["law"], u_Fm=get("u_Fm"), sigma_phi=get("sigma_phi"), gamma_m=get("gamma_m"),
                  sigma_s=get("sigma_s"), sigma_ds=get("sigma_ds"),
                  u_max=_vector(doc["limits"]["u_max"], m, f"{where}: [limits] u_max"),
                  name=str(doc["design"]["name"]), poles=poles)


def pole_errors(d: Design, poles: np.ndarray) -> tuple[np.ndarray, float]:
    """Eigenvalues of A - B K_E and the largest distance of the requested poles plus m zeros to them (matched
    greedily nearest-first)."""
    eig = np.linalg.eigvals(d.A - d.B @ d.K_E)
    want = list(np.concatenate([np.asarray(poles, complex), np.zeros(d.m)]))
    left = list(eig)
    worst = 0.0
    for w in want:
        i = int(np.argmin([abs(w - e) for e in left]))
        worst = max(worst, abs(w - left.pop(i)))
    return eig, worst


# ============================================================================================== design scenarios
#: Schema of a design scenario file: table -> (required keys, optional keys); [scenario] and [initial] are required,
#: the others optional; [controller] holds start values by FMI name (checked by Design-level rules in law()).
SCENARIO_SCHEMA: dict[str, tuple[set[str], set[str]]] = {
    "scenario": ({"name", "title", "source", "design", "duration", "plant_step", "controller_period"},
                 {"output"}),  # the output of interest names what the metrics measure, not what runs
    "initial": ({"x0"}, set()),
    "reference": ({"kind"}, {"value", "time"}),
    "disturbance": ({"kind"}, {"value", "time"}),
    "plant": (set(), {"A", "B", "A_scale", "B_scale"}),
}
#: The kinds of signal a scenario may give: the reference x_ref (dx_ref is always 0) and the disturbance w.
REFERENCE_KINDS = ("zero", "step")
DISTURBANCE_KINDS = ("none", "step")
#: The design controller FMU's integer start values: fuzzy_mode 0..3 and switching_mode 0..1 select these laws
#: (the FMU's documented encoding: 0 none, 1 (27), 2 (21) with (24), 3 (21) with (25); 0 (14), 1 (16)).
FUZZY_MODES: dict[int, str] = dict(enumerate(FUZZY_LAWS))
SWITCHING_MODES: dict[int, str] = dict(enumerate(SWITCHING_LAWS))
#: Controller start values a scenario may set element by element as "name[k]" (k from 1): the vector and its length.
CONTROLLER_VECTORS: dict[str, str] = {"delta": "n", "upsilon": "m", "phi_bl": "m", "u_Fm": "m", "sigma_phi": "m",
                                      "gamma_m": "m", "sigma_s": "m", "sigma_ds": "m", "u_max": "m"}
#: check_surface: the largest distance of a sliding eigenvalue from its requested pole, relative to max(1, |poles|).
POLE_TOLERANCE = 1e-6
#: check_surface: the largest |(CB - I)_jk| accepted.
CB_TOLERANCE = 1e-10


def _whole(ratio: float, where: str) -> int:
    """`ratio` as an integer if it is one to 1e-9 relative, else DesignError naming `where`."""
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-9 * max(1.0, ratio):
        raise DesignError(f"{where}: {ratio!r} is not a whole number >= 1")
    return k


@dataclass(frozen=True)
class StepSignal:
    """A scenario signal: zero before `time`, `value` (n numbers) from `time` on; value None is zero throughout."""

    value: np.ndarray | None
    time: float

    def first_index(self, h: float) -> int:
        """The first grid index k with t_k = k h >= time (to 1e-9 of a step): the sample at which the step is on."""
        return max(0, math.ceil(self.time / h - 1e-9))

    def sampled(self, steps: int, h: float, n: int) -> np.ndarray:
        """The signal at t_k = k h, k = 0..steps, as rows ((steps + 1) x n)."""
        out = np.zeros((steps + 1, n))
        if self.value is not None:
            out[self.first_index(h):] = self.value
        return out


@dataclass
class DesignScenario:
    """A design scenario as this module reads it (designs/scenarios/NAME.toml and the design file it names).

    design is load_design of the design file (C synthesised here where poles are given); controller the start
    values of [controller] by FMI name; A, B the plant the controller meets ([plant]: given, the nominal scaled entry
    by entry, or the nominal); steps = duration / plant_step communication steps, ratio = controller_period /
    plant_step; x_ref, dx_ref, w the exogenous signals on the grid t_k = k plant_step, k = 0..steps.
    """

    path: Path
    name: str
    design_file: Path
    design: Design
    duration: float
    plant_step: float
    controller_period: float
    steps: int
    ratio: int
    x0: np.ndarray
    A: np.ndarray
    B: np.ndarray
    reference: StepSignal
    disturbance: StepSignal
    controller: dict[str, float | int]

    @property
    def times(self) -> np.ndarray:
        """The communication points t_k = k plant_step, k = 0..steps."""
        return np.arange(self.steps + 1) * self.plant_step

    @property
    def x_ref(self) -> np.ndarray:
        """x_ref at every communication point ((steps + 1) x n)."""
        return self.reference.sampled(self.steps, self.plant_step, self.design.n)

    @property
    def dx_ref(self) -> np.ndarray:
        """dx_ref at every communication point: zero (a step reference carries no derivative)."""
        return np.zeros((self.steps + 1, self.design.n))

    @property
    def w(self) -> np.ndarray:
        """The disturbance w of (1) at every communication point ((steps + 1) x n)."""
        return self.disturbance.sampled(self.steps, self.plant_step, self.design.n)

    @property
    def unique_surface(self) -> bool:
        """True if C is fixed by the design file alone: given there, or m = 1 (c_n = 1, Remark 3). False for m > 1
        with poles, where C is one of many (Remark 2) and law() needs the FMU's C."""
        return self.design.m == 1 or self.design.poles is None

    def law(self, fuzzy_mode: int | None = None, C: np.ndarray | None = None) -> Design:
        """The Design the scenario's controller runs: the design file's, with the [controller] start values applied
        (element start values "name[k]" of CONTROLLER_VECTORS, epsilon, fuzzy_mode, switching_mode), then the fuzzy
        law of `fuzzy_mode` if given. C: this module's own where unique_surface; otherwise the given C (the FMU's),
        accepted only after check_surface. DesignError for a C given where it is unique or missing where needed,
        and for a start value this module does not model."""
        d = self.design
        if self.unique_surface and C is not None:
            raise DesignError(f"{self.path.name}: design '{d.name}' fixes C itself (m = {d.m}"
                              f"{', C given' if d.poles is None else ', c_n = 1'}); do not pass one")
        if not self.unique_surface and C is None:
            raise DesignError(f"{self.path.name}: design '{d.name}' (m = {d.m}) has many surfaces for its poles "
                              "(Remark 2): pass the controller's C")
        vectors = {name: np.array(getattr(d, name), float) for name in CONTROLLER_VECTORS}
        scalars: dict[str, object] = {"epsilon": d.epsilon, "fuzzy": d.fuzzy, "switching": d.switching}
        for name, k, value in controller_starts(self.controller, d.n, d.m, f"{self.path.name}: [controller]"):
            if k is not None:
                vectors[name][k] = value
            else:
                scalars[name] = value
        if fuzzy_mode is not None:
            if fuzzy_mode not in FUZZY_MODES:
                raise DesignError(f"fuzzy_mode must be one of {sorted(FUZZY_MODES)}, got {fuzzy_mode!r}")
            scalars["fuzzy"] = FUZZY_MODES[fuzzy_mode]
        model = Design(A=d.A, B=d.B, C=d.C if C is None else np.asarray(C, float), epsilon=float(scalars["epsilon"]),
                       switching=str(scalars["switching"]), fuzzy=str(scalars["fuzzy"]), name=d.name, poles=d.poles,
                       **vectors)
        if C is not None:
            check_surface(model, d.poles)
        return model


def controller_starts(controller: dict, n: int, m: int, where: str) -> list[tuple[str, int | None, object]]:
    """A scenario's [controller] start values as (field of Design, element index from 0 or None, value): "name[k]"
    of CONTROLLER_VECTORS (k from 1 to n or m) an element, epsilon a float, fuzzy_mode 0..3 and switching_mode 0..1
    their laws (fields fuzzy, switching). DesignError naming `where` and the key for any other key or value."""
    sizes, out = {"n": n, "m": m}, []
    for key, value in controller.items():
        name, _, index = key.partition("[")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise DesignError(f"{where} {key!r}: must be a finite number, got {value!r}")
        if name in CONTROLLER_VECTORS and index.endswith("]") and index[:-1].isdigit():
            k, size = int(index[:-1]), sizes[CONTROLLER_VECTORS[name]]
            if not 1 <= k <= size:
                raise DesignError(f"{where} {key!r}: index out of 1..{size}")
            out.append((name, k - 1, float(value)))
        elif key == "epsilon":
            out.append(("epsilon", None, float(value)))
        elif key == "fuzzy_mode" and value in FUZZY_MODES and float(value) == int(value):
            out.append(("fuzzy", None, FUZZY_MODES[int(value)]))
        elif key == "switching_mode" and value in SWITCHING_MODES and float(value) == int(value):
            out.append(("switching", None, SWITCHING_MODES[int(value)]))
        else:
            raise DesignError(f"{where} {key!r}: not a start value the oracle models (element starts "
                              f"{', '.join(v + '[k]' for v in CONTROLLER_VECTORS)}, epsilon, fuzzy_mode 0..3, "
                              "switching_mode 0..1)")
    return out


def check_surface(d: Design, poles: np.ndarray) -> None:
    """DesignError unless d's C is a surface of the requested sliding poles with CB = I (the m > 1 normalisation):
    |CB - I| <= CB_TOLERANCE entry by entry, and numpy's eigenvalues of A - B K_E, K_E = (CB)^-1 C A (9), are the
    poles plus m zeros to POLE_TOLERANCE * max(1, |poles|) (pole_errors: nearest-first matching)."""
    off = float(np.abs(d.CB - np.eye(d.m)).max())
    if off > CB_TOLERANCE:
        raise DesignError(f"design '{d.name}': CB is not I (max |CB - I| = {off:.2e} > {CB_TOLERANCE:g})")
    eig, worst = pole_errors(d, poles)
    limit = POLE_TOLERANCE * max(1.0, float(np.abs(poles).max()))
    if worst > limit:
        text = lambda z: ", ".join(f"{v:.6g}" for v in np.sort_complex(z))  # noqa: E731
        raise DesignError(f"design '{d.name}': eig(A - B K_E) = [{text(eig)}] are not the poles [{text(poles)}] "
                          f"plus {d.m} zeros (off by {worst:.2e} > {limit:.2e})")


def _step_signal(doc: dict, table: str, kinds: tuple[str, ...], n: int, where: str) -> StepSignal:
    """[reference] or [disturbance]: absent or the first kind is zero; 'step' needs n values and a time >= 0."""
    spec = doc.get(table, {"kind": kinds[0]})
    kind = spec["kind"]
    if kind not in kinds:
        raise DesignError(f"{where}: [{table}] kind {kind!r} is not one of {list(kinds)}")
    time = spec.get("time", 0.0)
    if isinstance(time, bool) or not isinstance(time, (int, float)) or not (math.isfinite(time) and time >= 0.0):
        raise DesignError(f"{where}: [{table}] time must be a finite number >= 0, got {time!r}")
    time = float(time)
    if kind == kinds[0]:
        return StepSignal(None, time)
    if "value" not in spec:
        raise DesignError(f"{where}: [{table}] kind 'step' needs key 'value'")
    return StepSignal(_vector(spec["value"], n, f"{where}: [{table}] value"), time)


def load_design_scenario(path: str | Path, designs: Path | None = None) -> DesignScenario:
    """Read a design scenario file and the design file it names (designs/<design>.toml; `designs` defaults to the
    folder above the scenario's). DesignError naming the file and key for anything outside SCENARIO_SCHEMA."""
    path = Path(path)
    with open(path, "rb") as fh:
        doc = tomllib.load(fh)
    where = path.name
    for table in doc:
        if table not in SCENARIO_SCHEMA and table != "controller":
            raise DesignError(f"{where}: unknown table [{table}]")
    for table, (required, optional) in SCENARIO_SCHEMA.items():
        if table not in doc:
            if table in ("scenario", "initial"):
                raise DesignError(f"{where}: missing table [{table}]")
            continue
        keys = set(doc[table])
        for k in sorted(required - keys):
            raise DesignError(f"{where}: [{table}] missing key {k!r}")
        for k in sorted(keys - required - optional):
            raise DesignError(f"{where}: [{table}] unknown key {k!r}")
    run = doc["scenario"]
    design_file = (designs if designs is not None else path.parent.parent) / f"{run['design']}.toml"
    if not design_file.is_file():
        raise DesignError(f"{where}: [scenario] design {run['design']!r}: no file {design_file.name}")
    design = load_design(design_file)
    n, m = design.n, design.m
    for key in ("duration", "plant_step", "controller_period"):
        value = run[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise DesignError(f"{where}: [scenario] {key} must be a finite number > 0, got {value!r}")
    duration, h, period = (float(run[k]) for k in ("duration", "plant_step", "controller_period"))
    steps = _whole(duration / h, f"{where}: [scenario] duration / plant_step")
    ratio = _whole(period / h, f"{where}: [scenario] controller_period / plant_step")
    plant = doc.get("plant", {})
    for name in ("A", "B"):
        if name in plant and f"{name}_scale" in plant:
            raise DesignError(f"{where}: [plant] give {name} or {name}_scale, not both")
    A = _matrix(plant["A"], n, n, f"{where}: [plant] A") if "A" in plant else design.A.copy()
    B = _matrix(plant["B"], n, m, f"{where}: [plant] B") if "B" in plant else design.B.copy()
    if "A_scale" in plant:
        A = A * _matrix(plant["A_scale"], n, n, f"{where}: [plant] A_scale")
    if "B_scale" in plant:
        B = B * _matrix(plant["B_scale"], n, m, f"{where}: [plant] B_scale")
    controller = dict(doc.get("controller", {}))
    controller_starts(controller, n, m, f"{where}: [controller]")
    return DesignScenario(path=path, name=str(run["name"]), design_file=design_file, design=design,
                          duration=duration, plant_step=h, controller_period=period, steps=steps, ratio=ratio,
                          x0=_vector(doc["initial"]["x0"], n, f"{where}: [initial] x0"), A=A, B=B,
                          reference=_step_signal(doc, "reference", REFERENCE_KINDS, n, where),
                          disturbance=_step_signal(doc, "disturbance", DISTURBANCE_KINDS, n, where),
                          controller=controller)


if __name__ == "__main__":  # print the synthesis of every shipped design
    import sys

    for f in sorted((Path(__file__).resolve().parent.parent / "designs").glob("*.toml")):
        try:
            dz = load_design(f)
        except DesignError as exc:
            print(f"{f.name}: {exc}", file=sys.stderr)
            continue
        print(f"{f.name}: n={dz.n} m={dz.m}\n  C={dz.C}\n  K_E={dz.K_E}\n  CB={dz.CB}")
        print(f"  eig(A-BK_E)={np.sort_complex(np.linalg.eigvals(dz.A - dz.B @ dz.K_E))}")
