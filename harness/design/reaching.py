"""The reaching laws of a design file's [switching] table: their parameters checked, completed with defaults, and the
discrete law's model Phi = e^(A T_s), Gamma = int_0^T_s e^(A t) dt B.

On s = C e the nominal plant under u = u_eq + (CB)^-1 h(s) has s' = h(s); sw(s_j) is sat(s_j / phi_bl_j) where
phi_bl_j > 0, else sgn(s_j):

    constant_rate      h_j = -eta_j sw(s_j)                                   (Gao and Hung 1993)
    exponential_rate   h_j = -eta_j sw(s_j) - k_j s_j
    power_rate         h_j = -k_j |s_j|^alpha_j sw(s_j), 0 < alpha_j < 1
    super_twisting     h_j = -k1_j |s_j|^(1/2) sw(s_j) + v_j, v_j <- v_j - T k2_j sw(s_j) per step   (Levant 1993)
    discrete           s_k+1 = (1 - q_j T_s) s_k - eps_j T_s sw(s_k), 0 < q_j T_s < 1, eps_j > 0
                       (Gao, Wang and Homaifa 1995)

Every key may be given for any law (the controller FMU carries them all, so that a tool can switch switching_mode);
a key the law needs must be given; the others take REACHING_DEFAULTS.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from harness.design.schema import Switching
from harness.errors import InputError

#: switching law -> switching_mode of the controller FMU.
SWITCHING_LAWS = {"robust": 0, "known_plant": 1, "constant_rate": 2, "exponential_rate": 3, "power_rate": 4,
                  "super_twisting": 5, "discrete": 6}
#: The m-vector parameters of the reaching laws and their defaults when a file does not give them.
REACHING_DEFAULTS = {"eta": 0.0, "k": 0.0, "alpha": 0.5, "k1": 0.0, "k2": 0.0, "q": 0.0, "eps": 0.0}
#: T_s when the file does not give it (the controller FMU's default experiment step).
T_S_DEFAULT = 0.001
#: The keys each law needs (super_twisting: k1 and k2, or L instead).
NEEDED = {"robust": (), "known_plant": (), "constant_rate": ("eta",), "exponential_rate": ("eta", "k"),
          "power_rate": ("k", "alpha"), "super_twisting": (), "discrete": ("q", "eps", "T_s")}
#: The smallest reciprocal condition number of C Gamma accepted (the controller FMU uses the same limit).
RCOND_MIN = 1e-12


def _fail(path: Path, key: str, message: str) -> InputError:
    return InputError(f"{path}: [switching] {key}: {message}")


def _vector(path: Path, key: str, values: list[float], m: int) -> np.ndarray:
    array = np.array(values, dtype=float)
    if array.shape != (m,):
        raise _fail(path, key, f"has {len(values)} entries, must have {m}")
    if not np.all(np.isfinite(array)):
        raise _fail(path, key, "entries must be finite (no nan or inf)")
    return array


def reaching_parameters(path: Path, table: Switching, m: int) -> tuple[dict[str, np.ndarray], float]:
    """The m-vectors eta, k, alpha, k1, k2, q, eps and T_s of [switching], checked; InputError naming the key for a
    missing needed key, a wrong length, a negative gain, alpha outside (0, 1), k1/k2 with L, q T_s outside (0, 1) or
    eps <= 0 for the discrete law."""
    law = table.law
    for key in NEEDED[law]:
        if getattr(table, key) is None:
            raise _fail(path, key, f"missing: law '{law}' uses {', '.join(NEEDED[law])}")
    values: dict[str, np.ndarray] = {}
    for key, default in REACHING_DEFAULTS.items():
        given = getattr(table, key)
        values[key] = np.full(m, default) if given is None else _vector(path, key, given, m)
        if key != "alpha" and np.any(values[key] < 0):
            raise _fail(path, key, f"entries must be >= 0 (got {values[key].tolist()})")
    if np.any(values["alpha"] <= 0) or np.any(values["alpha"] >= 1):
        raise _fail(path, "alpha", f"entries must satisfy 0 < alpha_j < 1 (got {values['alpha'].tolist()})")
    if table.L is not None:
        if table.k1 is not None or table.k2 is not None:
            raise _fail(path, "L", "give k1 and k2, or L, not both")
        bound = _vector(path, "L", table.L, m)
        if np.any(bound <= 0):
            raise _fail(path, "L", f"entries must be > 0 (got {bound.tolist()})")
        values["k1"], values["k2"] = 1.5 * np.sqrt(bound), 1.1 * bound
    elif law == "super_twisting" and (table.k1 is None or table.k2 is None):
        raise _fail(path, "k1" if table.k1 is None else "k2", "missing: law 'super_twisting' needs k1 and k2, or L")
    T_s = T_S_DEFAULT if table.T_s is None else float(table.T_s)
    if not (math.isfinite(T_s) and T_s > 0):
        raise _fail(path, "T_s", f"= {T_s}: must be finite and > 0")
    if law == "discrete":
        qT = values["q"] * T_s
        if np.any(qT <= 0) or np.any(qT >= 1):
            raise _fail(path, "q", f"q_j T_s = {qT.tolist()}: the discrete law needs 0 < q_j T_s < 1")
        if np.any(values["eps"] <= 0):
            raise _fail(path, "eps", f"entries must be > 0 for the discrete law (got {values['eps'].tolist()})")
    return values, T_s


def discrete_model(A: np.ndarray, B: np.ndarray, T_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi = e^(A T_s) and Gamma = int_0^T_s e^(A t) dt B, from one exponential of [[A, B], [0, 0]] T_s."""
    from scipy.linalg import expm  # here: reading a design file of another law does not need scipy.linalg

    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A, B
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported by check_discrete
        E = expm(aug * T_s)
    return E[:n, :n], E[:n, n:]


def check_discrete(path: Path, A: np.ndarray, B: np.ndarray, C: np.ndarray, T_s: float) -> None:
    """InputError naming [switching] T_s if C Gamma is singular or ill-conditioned (the discrete law needs its
    inverse)."""
    _, Gamma = discrete_model(A, B, T_s)
    with np.errstate(over="ignore", invalid="ignore"):
        CG = C @ Gamma
    rcond = 1.0 / np.linalg.cond(CG, 1) if np.all(np.isfinite(CG)) else 0.0
    if not rcond >= RCOND_MIN:
        raise _fail(path, "T_s", f"C Gamma is singular or ill-conditioned (reciprocal condition number {rcond:.2e} < "
                    f"{RCOND_MIN:g}): the discrete reaching law does not exist")


def discrete_closed_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, q: np.ndarray, T_s: float) -> np.ndarray:
    """The eigenvalues of the discrete law's linear closed loop on the nominal model (x_ref = 0, the sw term left
    out): x_k+1 = Phi x_k + Gamma u_k with u_k = (C Gamma)^-1 ((I - diag(q) T_s) C - C Phi) x_k. m of them are
    1 - q_j T_s (the reaching of s); the other n - m are the zeros of C (zI - Phi)^-1 Gamma, the sampled dynamics
    on s = 0, which the law does not place: outside the unit circle the loop is unstable whatever q and eps are."""
    Phi, Gamma = discrete_model(A, B, T_s)
    m = B.shape[1]
    gain = np.linalg.solve(C @ Gamma, (np.eye(m) - np.diag(q) * T_s) @ C - C @ Phi)
    return np.linalg.eigvals(Phi + Gamma @ gain)


def quasi_sliding_band(q: np.ndarray, eps: np.ndarray, T_s: float) -> np.ndarray:
    """The discrete law's band eps_j T_s / (1 - q_j T_s): once |s_j| is inside, it stays (nominal plant, sgn)."""
    return eps * T_s / (1.0 - q * T_s)
