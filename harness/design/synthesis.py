"""From a design file to the controller's matrices: C by pole placement (9)-(10), K_E = (CB)^-1 CA, and every check.

The sliding surface is designed in the regular form (Utkin): an orthogonal T with T B = [0; B2], B2 m x m
nonsingular, splits z = T x into z1 (n - m) and z2 (m) with

    z1' = A11 z1 + A12 z2,     z2' = A21 z1 + A22 z2 + B2 u.

On s = S2 (F z1 + z2) = 0 the motion is z1' = (A11 - A12 F) z1, so F places the n - m sliding poles on the pair
(A11, A12), controllable when (A, B) is. Then C = S2 [F  I] T, and A - B K_E with K_E = (CB)^-1 C A (9) has the
sliding poles and m eigenvalues at the origin (Remark 2), since C (A - B K_E) = 0 (10). C is not unique
(Remark 2); we fix S2 so that c_n = 1 for m = 1 (Remark 3) and CB = I for m > 1 (S2 = B2^-1).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.errors import InputError
from harness.inputs.schema import load_toml
from harness.design.reaching import SWITCHING_LAWS, check_discrete, reaching_parameters  # noqa: F401 (re-export)
from harness.design.schema import DesignFile
from harness.design.tracking import TRACKING_MODES, tracking_parameters

#: The smallest reciprocal condition number of CB accepted (the controller FMU uses the same limit).
RCOND_MIN = 1e-12
#: Largest plant order (the FMUs' C code is built for n <= 20).
N_MAX = 20
#: Fuzzy law -> (fuzzy_mode of the FMU, the parameters it uses).
FUZZY_LAWS = {"none": (0, ()), "tanh": (1, ("u_Fm", "sigma_phi")),
              "gamma_delta": (2, ("gamma_m", "sigma_s", "sigma_ds")), "gamma": (3, ("gamma_m", "sigma_s"))}
#: Defaults of fuzzy parameters a law does not use (the FMU still carries them, so a tool can switch fuzzy_mode).
FUZZY_DEFAULTS = {"u_Fm": 0.0, "sigma_phi": 1.0, "gamma_m": 0.0, "sigma_s": 1.0, "sigma_ds": 1.0}


@dataclass
class Design:
    """A checked design: the plant, the switching function, the bounds and the law's parameters, as arrays."""

    path: Path
    name: str
    description: str
    source: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K_E: np.ndarray
    requested_poles: np.ndarray | None  # complex, n - m; None when C was given
    delta: np.ndarray
    epsilon: float
    upsilon: np.ndarray
    switching_law: str
    phi_bl: np.ndarray
    fuzzy_law: str
    fuzzy: dict[str, np.ndarray]
    u_max: np.ndarray
    raw: DesignFile = field(repr=False)
    state_names: list[str] = field(default_factory=list)  # n names ([plant] states; default x1..xn)
    state_units: list[str] = field(default_factory=list)  # n units ("" = unit-less)
    input_names: list[str] = field(default_factory=list)  # m names ([plant] inputs; default u1..um)
    input_units: list[str] = field(default_factory=list)  # m units ("" = unit-less)
    reaching: dict[str, np.ndarray] = field(default_factory=dict)  # eta, k, alpha, k1, k2, q, eps (m each)
    T_s: float = 0.001  # the discrete reaching law's controller period
    sliding_method: str = "poles"  # how C came: "poles", "C" (given) or "lq" (quadratic minimization)
    Q: np.ndarray | None = None  # the n x n weight of method "lq"
    tracking_mode: str = "state"  # [tracking] mode: "state", "output" or "model"
    C_y: np.ndarray | None = None  # m x n output matrix of the tracking modes (zero if not given)
    K_m: np.ndarray | None = None  # m x n reference-model gain (mode "model"; else zero)
    model_poles: np.ndarray | None = None  # the n eigenvalues of A_m (mode "model")
    x_op: np.ndarray | None = None  # n, the operating point's state ([operating_point] x; None: zero)
    u_op: np.ndarray | None = None  # m, the input that holds it ([operating_point] u; None: zero)

    def __post_init__(self) -> None:
        if self.x_op is None:
            self.x_op = np.zeros(self.A.shape[0])
        if self.u_op is None:
            self.u_op = np.zeros(self.B.shape[1])

    @property
    def n(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def CB(self) -> np.ndarray:
        """C B (m x m)."""
        return self.C @ self.B

    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A - B K_E: m at the origin and the n - m sliding poles (Remark 2)."""
        return np.linalg.eigvals(self.A - self.B @ self.K_E)

    def sliding_poles(self) -> np.ndarray:
        """The n - m eigenvalues of A - B K_E that are not the m at the origin, sorted."""
        eig = self.closed_loop_eigenvalues()
        order = np.argsort(np.abs(eig))
        return np.sort_complex(eig[order[self.m:]])

    def switching_gain(self, e: np.ndarray) -> np.ndarray:
        """The gain of (14) (or (16)) at error e: (upsilon_j + sum_i (delta_i + eps |K_E,ji|) |e_i|) / (1 - eps)."""
        if self.switching_law == "known_plant":
            return self.upsilon.copy()
        weights = self.delta[None, :] + self.epsilon * np.abs(self.K_E)
        return (self.upsilon + weights @ np.abs(e)) / (1.0 - self.epsilon)

    def controller_parameters(self) -> dict[str, object]:
        """The controller FMU's parameter start values (nested lists for matrices)."""
        values: dict[str, object] = {
            "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(), "delta": self.delta.tolist(),
            "epsilon": self.epsilon, "upsilon": self.upsilon.tolist(), "phi_bl": self.phi_bl.tolist(),
            "u_max": self.u_max.tolist(),
            "fuzzy_mode": FUZZY_LAWS[self.fuzzy_law][0], "switching_mode": SWITCHING_LAWS[self.switching_law],
            "x_op": self.x_op.tolist(), "u_op": self.u_op.tolist(),
        }
        values.update({k: v.tolist() for k, v in self.fuzzy.items()})
        values.update({k: v.tolist() for k, v in self.reaching.items()})
        values["T_s"] = self.T_s
        zero = np.zeros((self.m, self.n))
        values.update({"tracking_mode": TRACKING_MODES[self.tracking_mode],
                       "C_y": (zero if self.C_y is None else self.C_y).tolist(),
                       "K_m": (zero if self.K_m is None else self.K_m).tolist()})
        return values

    def plant_parameters(self) -> dict[str, object]:
        """The plant FMU's parameter start values: the nominal A, B, the operating point and x0 = x_op (at rest
        there)."""
        return {"A": self.A.tolist(), "B": self.B.tolist(), "x0": self.x_op.tolist(), "x_op": self.x_op.tolist(),
                "u_op": self.u_op.tolist()}


def _fail(path: Path, where: str, message: str) -> InputError:
    return InputError(f"{path}: {where}: {message}")


def _matrix(path: Path, where: str, rows: list[list[float]], shape: tuple[int | None, int | None]) -> np.ndarray:
    """A finite 2-D array with the given shape (None: any), or InputError naming the key."""
    lengths = {len(r) for r in rows}
    if not rows or len(lengths) != 1 or 0 in lengths:
        raise _fail(path, where, "must be a non-empty list of rows of equal length")
    array = np.array(rows, dtype=float)
    if not np.all(np.isfinite(array)):
        raise _fail(path, where, "entries must be finite (no nan or inf)")
    want = tuple(s if s is not None else array.shape[k] for k, s in enumerate(shape))
    if array.shape != want:
        raise _fail(path, where, f"is {array.shape[0]} x {array.shape[1]}, must be {want[0]} x {want[1]}")
    return array


def _vector(path: Path, where: str, values: list[float] | None, length: int, low: float | None = 0.0,
            positive: bool = False) -> np.ndarray:
    if values is None:
        raise _fail(path, where, "missing")
    array = np.array(values, dtype=float)
    if array.shape != (length,):
        raise _fail(path, where, f"has {len(values)} entries, must have {length}")
    if not np.all(np.isfinite(array)):
        raise _fail(path, where, "entries must be finite (no nan or inf)")
    if positive and np.any(array <= 0):
        raise _fail(path, where, f"entries must be > 0 (got {array.tolist()})")
    if low is not None and np.any(array < low):
        raise _fail(path, where, f"entries must be >= {low} (got {array.tolist()})")
    return array


#: A state or input name: it becomes a CSV column and a figure label, so letters, digits and _ only.
NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,63}$")
#: A unit string as FMI carries it (a unit's name): no control characters, no quotes.
UNIT_PATTERN = re.compile(r"^[^\x00-\x1f\x7f\"'<>&]{0,64}$")


def _names(path: Path, where: str, given: list[str] | None, count: int, default: str) -> list[str]:
    """The `count` names of [plant] states/inputs (default: default1..), each a name, all different."""
    if given is None:
        return [f"{default}{k}" for k in range(1, count + 1)]
    if len(given) != count:
        raise _fail(path, where, f"has {len(given)} names, must have {count}")
    for name in given:
        if not NAME_PATTERN.match(name):
            raise _fail(path, where, f"'{name}' is not a name (a letter, then letters, digits or _; at most 64)")
    duplicates = sorted({name for name in given if given.count(name) > 1})
    if duplicates:
        raise _fail(path, where, f"'{duplicates[0]}' is given twice")
    return list(given)


def _units(path: Path, where: str, given: list[str] | None, count: int) -> list[str]:
    """The `count` units of [plant] state_units/input_units (default: unit-less)."""
    if given is None:
        return [""] * count
    if len(given) != count:
        raise _fail(path, where, f"has {len(given)} units, must have {count}")
    for unit in given:
        if not UNIT_PATTERN.match(unit):
            raise _fail(path, where, f"'{unit}' is not a unit (at most 64 printable characters, no quotes or <>&)")
    return list(given)


def _poles(path: Path, raw: list[float | list[float]], count: int) -> np.ndarray:
    """Requested sliding poles as complex numbers; a [re, im] pair stands for re +- i im."""
    poles: list[complex] = []
    for item in raw:
        if isinstance(item, list):
            if len(item) != 2 or not all(math.isfinite(v) for v in item) or item[1] == 0:
                raise _fail(path, "[sliding] poles", f"{item}: a complex pair is [re, im] with im != 0")
            poles += [complex(item[0], item[1]), complex(item[0], -item[1])]
        else:
            if not math.isfinite(item):
                raise _fail(path, "[sliding] poles", f"{item} is not finite")
            poles.append(complex(item))
    if len(poles) != count:
        raise _fail(path, "[sliding] poles", f"gives {len(poles)} eigenvalues (a pair counts two), n - m = {count}")
    unstable = [p for p in poles if not p.real < 0]
    if unstable:
        raise _fail(path, "[sliding] poles", f"{unstable[0]} is not in the open left half plane (Re < 0)")
    return np.array(poles)


def _weight(path: Path, rows: list[list[float]] | None, n: int) -> np.ndarray:
    """The n x n weight Q of method 'lq', symmetric positive definite, or InputError naming [sliding] Q."""
    if rows is None:
        raise _fail(path, "[sliding] Q", "missing: method 'lq' needs the n x n weight Q")
    Q = _matrix(path, "[sliding] Q", rows, (n, n))
    if not np.allclose(Q, Q.T, rtol=1e-12, atol=0.0):
        raise _fail(path, "[sliding] Q", "must be symmetric")
    low = float(np.linalg.eigvalsh(Q).min())
    if not low > 1e-12 * float(np.abs(Q).max()):
        raise _fail(path, "[sliding] Q", f"must be positive definite (smallest eigenvalue {low:.3g})")
    return Q


def controllable(A: np.ndarray, B: np.ndarray) -> tuple[bool, float]:
    """PBH test: (A, B) is controllable iff [A - lambda I, B] has full row rank at every eigenvalue lambda of A.
    Returns the verdict and the smallest relative singular value seen."""
    n = A.shape[0]
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(B, 2), 1e-300)
    worst = math.inf
    for lam in np.linalg.eigvals(A):
        sv = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
        worst = min(worst, sv[-1] / scale)
    return worst > 1e-10, worst


def _place(A11: np.ndarray, A12: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """F with eig(A11 - A12 F) = poles. scipy's place_poles (robust, KNV0) where it applies; for a pole repeated
    more often than rank(A12), Ackermann's formula on a single combined input A12 g (g seeded, generic)."""
    from scipy import signal  # here, not at the top: a second of import that reading a design file does not need

    k = A11.shape[0]
    try:
        return signal.place_poles(A11, A12, poles, method="KNV0").gain_matrix
    except (ValueError, np.linalg.LinAlgError):
        pass
    rng = np.random.default_rng(2001)
    for _ in range(20):
        g = rng.standard_normal(A12.shape[1])
        b = A12 @ g
        ctrb = np.column_stack([np.linalg.matrix_power(A11, i) @ b for i in range(k)])
        if np.linalg.cond(ctrb) < 1e12:
            coeffs = np.real(np.poly(poles))  # desired characteristic polynomial
            phi = sum(c * np.linalg.matrix_power(A11, k - i) for i, c in enumerate(coeffs))
            row = np.linalg.solve(ctrb.T, np.eye(k)[:, -1]) @ phi  # e_k^T ctrb^-1 phi(A11)
            return np.outer(g, row)
    raise np.linalg.LinAlgError("no single-input combination of the sliding subsystem is controllable")


def regular_form(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, A11, A12): the orthogonal T with T B = [0; B2] and the blocks of z1' = A11 z1 + A12 z2, z = T x."""
    n, m = B.shape
    q, _ = np.linalg.qr(B, mode="complete")          # columns: range(B) first, then its orthogonal complement
    T = np.vstack([q[:, m:].T, q[:, :m].T])          # T B = [0; B2]
    At = T @ A @ T.T
    return T, At[:n - m, :n - m], At[:n - m, n - m:]


def design_switching_matrix(A: np.ndarray, B: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """C (m x n) whose sliding motion has the given n - m poles, normalised c_n = 1 (m = 1) or CB = I (m > 1)."""
    T, A11, A12 = regular_form(A, B)
    return _normalised_surface(B, np.hstack([_place(A11, A12, poles), np.eye(B.shape[1])]) @ T)


def lq_reduced_problem(A: np.ndarray, B: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, ...]:
    """(T, A11, A12, Q11, Q12, Q22): the regular form and Q in its coordinates, T Q T^T = [[Q11, Q12], [Q12^T, Q22]],
    so that x^T Q x = z1^T Q11 z1 + 2 z1^T Q12 z2 + z2^T Q22 z2 with z2 the reduced system's control."""
    T, A11, A12 = regular_form(A, B)
    k = A11.shape[0]
    Qz = T @ Q @ T.T
    return T, A11, A12, Qz[:k, :k], Qz[:k, k:], Qz[k:, k:]


def design_lq_switching_matrix(A: np.ndarray, B: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(C, P) by quadratic minimization (Utkin and Young 1978): the sliding motion z1' = A11 z1 + A12 z2 with
    z2 = -K z1 minimising int x^T Q x dt (cross term Q12 included) is the LQ regulator of the reduced system,
    K = Q22^-1 (A12^T P + Q12^T) with P the stabilising solution of the Riccati equation with cross term; then
    C = S2 [K I] T normalised as for poles. P gives the optimal cost z1(0)^T P z1(0) of a motion from z1(0)."""
    from scipy.linalg import solve_continuous_are  # here, not at the top (see _place)

    T, A11, A12, Q11, Q12, Q22 = lq_reduced_problem(A, B, Q)
    P = solve_continuous_are(A11, A12, Q11, Q22, s=Q12)
    K = np.linalg.solve(Q22, A12.T @ P + Q12.T)
    return _normalised_surface(B, np.hstack([K, np.eye(B.shape[1])]) @ T), P


def _normalised_surface(B: np.ndarray, surface: np.ndarray) -> np.ndarray:
    """The surface [F I] T scaled to c_n = 1 (m = 1, Remark 3) or CB = I (m > 1)."""
    m = B.shape[1]
    if m == 1:
        if abs(surface[0, -1]) < 1e-12 * np.abs(surface).max():
            raise np.linalg.LinAlgError("the designed surface has c_n = 0, so Remark 3's normalisation c_n = 1 "
                                        "is impossible; give [sliding] C instead")
        return surface / surface[0, -1]
    return np.linalg.solve(surface @ B, surface)  # CB = I: S2 = B2^-1, since [F I] T B = B2


def _operating_point(path: Path, raw: DesignFile, n: int, m: int,
                     u_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[operating_point] x (n finite values) and u (m finite values, |u_j| < u_max,j: the limit bounds the absolute
    u, so an operating point at or beyond it cannot be held); each defaults to zero."""
    op = raw.operating_point
    x = op.x if op is not None else None
    u = op.u if op is not None else None
    x_op = np.zeros(n) if x is None else _vector(path, "[operating_point] x", x, n, low=None)
    u_op = np.zeros(m) if u is None else _vector(path, "[operating_point] u", u, m, low=None)
    beyond = np.flatnonzero(np.abs(u_op) >= u_max)
    if beyond.size:
        j = int(beyond[0])
        raise _fail(path, "[operating_point] u", f"u[{j + 1}] = {u_op[j]:g} is not inside +-u_max = "
                    f"+-{u_max[j]:g} ([limits] u_max bounds the absolute input)")
    return x_op, u_op


def load_design(path: Path) -> Design:
    """Read, check and complete a design file; raise InputError with one line naming the file and key."""
    path = Path(path)
    raw = load_toml(path, DesignFile)
    A = _matrix(path, "[plant] A", raw.plant.A, (None, None))
    n = A.shape[0]
    if A.shape != (n, n):
        raise _fail(path, "[plant] A", f"is {A.shape[0]} x {A.shape[1]}, must be square")
    B = _matrix(path, "[plant] B", raw.plant.B, (n, None))
    m = B.shape[1]
    if not 1 <= m < n <= N_MAX:
        raise _fail(path, "[plant] B", f"n = {n}, m = {m}: need 1 <= m < n <= {N_MAX}")
    if np.linalg.matrix_rank(B) < m:
        raise _fail(path, "[plant] B", f"rank(B) = {np.linalg.matrix_rank(B)} < m = {m} (Section II-A: rank B = m)")
    ok, margin = controllable(A, B)
    if not ok:
        raise _fail(path, "[plant] A, B", f"(A, B) is not controllable (PBH test: smallest relative singular value "
                    f"{margin:.2e})")
    sliding = raw.sliding
    if sliding.Q is not None and sliding.method != "lq":
        raise _fail(path, "[sliding] Q", "is the weight of method = 'lq'; give method = 'lq' or leave Q out")
    if [sliding.poles is not None, sliding.C is not None, sliding.method is not None].count(True) != 1:
        raise _fail(path, "[sliding]", "give exactly one of 'poles', 'C' and method = 'lq'")
    requested, Q, method = None, None, "C" if sliding.C is not None else "poles"
    if sliding.C is not None:
        C = _matrix(path, "[sliding] C", sliding.C, (m, n))
    elif sliding.method == "lq":
        Q, method = _weight(path, sliding.Q, n), "lq"
        try:
            C, _ = design_lq_switching_matrix(A, B, Q)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise _fail(path, "[sliding] Q", f"quadratic minimization failed: {exc}") from None
    else:
        requested = _poles(path, sliding.poles, n - m)
        try:
            C = design_switching_matrix(A, B, requested)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise _fail(path, "[sliding] poles", f"pole placement failed: {exc}") from None
    CB = C @ B
    rcond = 1.0 / (np.linalg.norm(CB, 1) * np.linalg.norm(np.linalg.pinv(CB), 1)) if np.any(CB) else 0.0
    if not rcond >= RCOND_MIN:
        raise _fail(path, {"C": "[sliding] C", "poles": "[sliding] poles", "lq": "[sliding] Q"}[method],
                    f"C B is singular or ill-conditioned (reciprocal condition number {rcond:.2e} < {RCOND_MIN:g}): "
                    "(9) K_E = (CB)^-1 C A does not exist")
    K_E = np.linalg.solve(CB, C @ A)  # (9)
    bounds = raw.bounds
    delta = _vector(path, "[bounds] delta", bounds.delta, n)
    if not (0.0 <= bounds.epsilon < 1.0 and math.isfinite(bounds.epsilon)):
        raise _fail(path, "[bounds] epsilon", f"= {bounds.epsilon}: must satisfy 0 <= epsilon < 1 (3b)")
    upsilon = _vector(path, "[bounds] upsilon", bounds.upsilon, m)
    phi_bl = _vector(path, "[switching] phi_bl", raw.switching.phi_bl, m)
    u_max = _vector(path, "[limits] u_max", raw.limits.u_max, m, positive=True)
    used = FUZZY_LAWS[raw.fuzzy.law][1]
    fuzzy: dict[str, np.ndarray] = {}
    for key, default in FUZZY_DEFAULTS.items():
        given = getattr(raw.fuzzy, key)
        if given is None and key in used:
            raise _fail(path, f"[fuzzy] {key}", f"missing: law '{raw.fuzzy.law}' uses {', '.join(used)}")
        values = given if given is not None else [default] * m
        fuzzy[key] = _vector(path, f"[fuzzy] {key}", values, m, positive=key.startswith("sigma"))
    reaching, T_s = reaching_parameters(path, raw.switching, m)
    if raw.switching.law == "discrete":
        check_discrete(path, A, B, C, T_s)
    tracking = tracking_parameters(path, raw.tracking, A, B, _place)
    x_op, u_op = _operating_point(path, raw, n, m, u_max)
    if tracking[0] != "state" and (np.any(x_op) or np.any(u_op)):
        raise _fail(path, "[operating_point]", f"not yet supported with [tracking] mode '{tracking[0]}' (its "
                    "reference is computed in the linear model's coordinates); use mode 'state'")
    design = Design(path=path, name=raw.design.name, description=raw.design.description, source=raw.design.source,
                    A=A, B=B, C=C, K_E=K_E, requested_poles=requested, delta=delta, epsilon=float(bounds.epsilon),
                    upsilon=upsilon, switching_law=raw.switching.law, phi_bl=phi_bl, fuzzy_law=raw.fuzzy.law,
                    fuzzy=fuzzy, u_max=u_max, raw=raw,
                    state_names=_names(path, "[plant] states", raw.plant.states, n, "x"),
                    state_units=_units(path, "[plant] state_units", raw.plant.state_units, n),
                    input_names=_names(path, "[plant] inputs", raw.plant.inputs, m, "u"),
                    input_units=_units(path, "[plant] input_units", raw.plant.input_units, m),
                    reaching=reaching, T_s=T_s, sliding_method=method, Q=Q, tracking_mode=tracking[0],
                    C_y=tracking[1], K_m=tracking[2], model_poles=tracking[3], x_op=x_op, u_op=u_op)
    unstable = [p for p in design.sliding_poles() if not p.real < 0]
    if method == "C" and unstable:
        raise _fail(path, "[sliding] C", f"the sliding motion has eigenvalue {unstable[0]:.6g}, not in the open left "
                    "half plane")
    return design
