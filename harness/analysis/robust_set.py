"""The robustness set of a sweep: the nominal plant, the vertices of the parameter box, and the random draws.

The box of a sweep with parameters p_1..p_k is the product of the intervals [low_i, high_i] (for the paper's
scenarios nominal_i * (1 -+ variation)). Its two-level design in coded units c_i in {-1, +1} (c = -1: low, +1: high):

* k <= MAX_FULL_FACTORIAL (10): every vertex, the full factorial 2^k (`full_factorial`);
* otherwise a two-level fractional factorial of resolution IV (`fold_over_design`): the k columns 1..k of a
  Sylvester-Hadamard matrix H_N (N the smallest power of two > k; H_1 = [1], H_2N = [[H_N, H_N], [H_N, -H_N]]),
  which is a saturated resolution III Plackett-Burman design of N runs (Plackett and Burman, "The design of
  optimum multifactorial experiments", Biometrika 33(4), 1946), stacked with its fold-over -D (every sign
  reversed): 2N runs. The fold-over of a resolution III design has resolution IV (Box and Hunter, "The 2^(k-p)
  fractional factorial designs", Technometrics 3(3), 1961; Montgomery, Design and Analysis of Experiments,
  Sec. 8.6): a main-effect column [d; -d] has inner product d.(d_i d_j) - d.(d_i d_j) = 0 with every two-factor
  interaction column [d_i d_j; d_i d_j], and the main-effect columns are mutually orthogonal because the
  Hadamard columns are. tests/test_robust_set.py checks both for k = 11..40.

Vertices are corners of the parameter box as given: they are not filtered (the random draws of the paper's
sweeps are, by harness.analysis.sweep.draw_parameters).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Up to this many parameters every vertex of the box is run (2^k plants).
MAX_FULL_FACTORIAL = 10

#: The kinds of plant in a robustness set, in the order they are run.
KINDS = ("nominal", "vertex", "draw")


def full_factorial(k: int) -> np.ndarray:
    """All 2^k vertices in coded units (-1 low, +1 high), one row each; row r has c_i = +1 where bit i of r is 1."""
    rows = np.arange(2 ** k)[:, None]
    return np.where((rows >> np.arange(k)[None, :]) & 1, 1.0, -1.0)


def hadamard(order: int) -> np.ndarray:
    """The Sylvester-Hadamard matrix of the given order (a power of two)."""
    if order < 1 or order & (order - 1):
        raise ValueError(f"Sylvester-Hadamard order must be a power of two, got {order}")
    h = np.ones((1, 1))
    while h.shape[0] < order:
        h = np.block([[h, h], [h, -h]])
    return h


def fold_over_design(k: int) -> np.ndarray:
    """The resolution IV two-level design of the module docstring for k factors: 2N rows, k columns of +-1."""
    order = 1
    while order <= k:
        order *= 2
    d = hadamard(order)[:, 1:k + 1]
    return np.vstack([d, -d])


def box_design(k: int) -> np.ndarray:
    """The coded design of a k-parameter box: full factorial up to MAX_FULL_FACTORIAL, else fold_over_design."""
    return full_factorial(k) if k <= MAX_FULL_FACTORIAL else fold_over_design(k)


@dataclass(frozen=True)
class Plant:
    """One plant of a robustness set: its kind (nominal, vertex, draw), its index within the kind, the swept
    parameters' values (empty for the nominal plant) and, for a vertex, its coded corner (-1 low / +1 high)."""

    kind: str
    index: int
    params: dict[str, float]
    corner: tuple[int, ...] = field(default=())

    @property
    def label(self) -> str:
        """'nominal', 'vertex 5' or 'draw 12'."""
        return self.kind if self.kind == "nominal" else f"{self.kind} {self.index}"

    def describe(self, nominal: dict[str, float] | None = None) -> str:
        """The label with the parameters, e.g. 'vertex 1 (K_v=1.3e-05 (+30%))' (format_parameters)."""
        return f"{self.label} ({format_parameters(self.params, nominal)})" if self.params else self.label


def format_parameters(params: dict[str, float], nominal: dict[str, float] | None = None) -> str:
    """'K_v=1.3e-05 (+30%), M=70' : each value, with its change from nominal where a non-zero nominal is given."""
    parts = []
    for name, value in params.items():
        text = f"{name}={value:.6g}"
        if nominal and nominal.get(name):
            text += f" ({100 * (value / nominal[name] - 1):+.0f}%)"
        parts.append(text)
    return ", ".join(parts)


def vertex_plants(names: tuple[str, ...], low: dict[str, float], high: dict[str, float]) -> list[Plant]:
    """The vertices (or the fractional factorial) of the box [low, high] over the named parameters."""
    out = []
    for i, row in enumerate(box_design(len(names))):
        params = {n: float(high[n] if c > 0 else low[n]) for n, c in zip(names, row)}
        out.append(Plant("vertex", i, params, tuple(int(c) for c in row)))
    return out


def relative_box(names: tuple[str, ...], nominal: dict[str, float],
                 variation: float) -> tuple[dict[str, float], dict[str, float]]:
    """(low, high) of the box nominal * (1 -+ variation), ordered low <= high also for a negative nominal."""
    a = {n: nominal[n] * (1.0 - variation) for n in names}
    b = {n: nominal[n] * (1.0 + variation) for n in names}
    return {n: min(a[n], b[n]) for n in names}, {n: max(a[n], b[n]) for n in names}


def check_limits(names: tuple[str, ...], low: dict[str, float], high: dict[str, float],
                 limits: dict[str, tuple[float | None, float | None]], where: str) -> None:
    """Raise ValueError (one line) if a parameter is unknown to the FMU (not in `limits`) or its range leaves the
    FMU's declared min/max (`limits[name] = (min or None, max or None)`)."""
    for name in names:
        if name not in limits:
            raise ValueError(f"{where}: parameter '{name}' is not a variable of the plant FMU")
        lo, hi = limits[name]
        if lo is not None and low[name] < lo or hi is not None and high[name] > hi:
            raise ValueError(f"{where}: the range of '{name}' [{low[name]:.6g}, {high[name]:.6g}] leaves the plant "
                             f"FMU's min/max [{'-inf' if lo is None else f'{lo:g}'}, "
                             f"{'inf' if hi is None else f'{hi:g}'}]")
