"""The matching conditions (3) checked on a physical model: A(p), B(p) from expressions, p in a box.

At every vertex of the parameter box (and at seeded random interior points, since A(p), B(p) need not be
monotone in p), with Delta A = A(p) - A(p_nom) and Delta B = B(p) - B(p_nom):

    D = B^+ Delta A   (3a holds iff the residual Delta A - B D is 0: Delta A in the range of B)
    E = B^+ Delta B   (3b holds iff Delta B - B E is 0 and E is diagonal)

so delta_i = max_j,p |D_ji| and epsilon = max_j,p |E_jj| are the smallest bounds that (3) accepts, and the
unmatched part is the largest residual, relative to the size of Delta A (or Delta B).
"""
from __future__ import annotations

import ast
import itertools
import math
import operator
from dataclasses import dataclass

import numpy as np

from harness.errors import InputError
from harness.design.schema import Uncertainty

_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_FUNCTIONS = {"sqrt": math.sqrt, "exp": math.exp, "log": math.log, "abs": abs}
#: Random interior points checked besides the vertices.
INTERIOR_POINTS = 256
#: Vertices are enumerated up to this many parameters (2^12 = 4096 points).
MAX_VERTEX_PARAMETERS = 12


def _evaluate(node: ast.AST, values: dict[str, float]) -> float:
    if isinstance(node, ast.Expression):
        return _evaluate(node.body, values)
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Name):
        if node.id not in values:
            raise KeyError(node.id)
        return values[node.id]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _evaluate(node.operand, values)
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        return _BINARY[type(node.op)](_evaluate(node.left, values), _evaluate(node.right, values))
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCTIONS \
            and len(node.args) == 1 and not node.keywords:
        return float(_FUNCTIONS[node.func.id](_evaluate(node.args[0], values)))
    raise ValueError(f"'{ast.unparse(node)}' is not allowed (numbers, parameter names, + - * / **, "
                     f"{', '.join(_FUNCTIONS)})")


@dataclass
class MatchingReport:
    """What the matching check found over the parameter box."""

    points: int
    delta: np.ndarray          # smallest delta_i that (3a) accepts
    epsilon: float             # smallest epsilon that (3b) accepts
    E_range: tuple[float, float]  # smallest and largest E_jj seen (1 + E_jj <= 0 would reverse the input)
    unmatched_A: float         # max |Delta A - B D| / max |Delta A| (0: matched)
    unmatched_B: float         # max |Delta B - B E| / max |Delta B|, with E's off-diagonal counted as unmatched
    worst_A_entry: tuple[int, int]  # (i, k), 1-based, of the largest unmatched Delta A entry
    nominal_A: np.ndarray
    nominal_B: np.ndarray


class UncertainModel:
    """A(p), B(p) from the [uncertainty] table of a design file."""

    def __init__(self, table: Uncertainty, source: str, n: int, m: int) -> None:
        self.table, self.source = table, source
        self.names = list(table.parameters)
        if not self.names:
            raise InputError(f"{source}: [uncertainty] parameters: give at least one uncertain parameter")
        for key, shape in (("A", (n, n)), ("B", (n, m))):
            rows = getattr(table, key)
            if len(rows) != shape[0] or any(len(r) != shape[1] for r in rows):
                raise InputError(f"{source}: [uncertainty] {key}: must be {shape[0]} x {shape[1]} expressions")
        self._trees = {}
        for key in ("A", "B"):
            trees = []
            for i, row in enumerate(getattr(table, key)):
                parsed = []
                for k, text in enumerate(row):
                    try:
                        parsed.append(ast.parse(text, mode="eval"))
                    except SyntaxError:
                        raise InputError(f"{source}: [uncertainty] {key}[{i + 1},{k + 1}] = {text!r}: not an "
                                         "expression") from None
                trees.append(parsed)
            self._trees[key] = trees
        missing = [p for p in self.names if p not in table.nominal]
        if missing:
            raise InputError(f"{source}: [uncertainty] nominal: no nominal value for '{missing[0]}'")

    def matrices(self, values: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """A(p), B(p) at the given parameter values (the nominal ones for any not given)."""
        merged = {**self.table.nominal, **values}
        out = []
        for key in ("A", "B"):
            rows = []
            for i, row in enumerate(self._trees[key]):
                entries = []
                for k, tree in enumerate(row):
                    try:
                        entries.append(_evaluate(tree, merged))
                    except KeyError as exc:
                        raise InputError(f"{self.source}: [uncertainty] {key}[{i + 1},{k + 1}]: unknown parameter "
                                         f"{exc.args[0]!r}") from None
                    except (ValueError, ZeroDivisionError, OverflowError) as exc:
                        raise InputError(f"{self.source}: [uncertainty] {key}[{i + 1},{k + 1}]: {exc}") from None
                rows.append(entries)
            out.append(np.array(rows, dtype=float))
        return out[0], out[1]

    def points(self, seed: int = 2001) -> list[dict[str, float]]:
        """The vertices of the box (up to MAX_VERTEX_PARAMETERS parameters) and seeded interior points."""
        ranges = [self.table.parameters[p] for p in self.names]
        pts = []
        if len(self.names) <= MAX_VERTEX_PARAMETERS:
            pts = [dict(zip(self.names, corner)) for corner in itertools.product(*ranges)]
        rng = np.random.default_rng(seed)
        for _ in range(INTERIOR_POINTS):
            pts.append({p: float(rng.uniform(lo, hi)) for p, (lo, hi) in zip(self.names, ranges)})
        return pts

    def check(self) -> MatchingReport:
        """The matching conditions (3) over the box: derived delta, epsilon and the unmatched residuals."""
        A0, B0 = self.matrices({})
        pinv = np.linalg.pinv(B0)
        n, m = B0.shape
        delta, epsilon = np.zeros(n), 0.0
        e_low, e_high = math.inf, -math.inf
        worst_a, worst_b, worst_entry = 0.0, 0.0, (1, 1)
        scale_a = scale_b = 0.0
        pts = self.points()
        for point in pts:
            A, B = self.matrices(point)
            dA, dB = A - A0, B - B0
            D, E = pinv @ dA, pinv @ dB
            residual_a = dA - B0 @ D
            E_diag = np.diag(np.diag(E))
            residual_b = dB - B0 @ E_diag  # off-diagonal E is not allowed by (3b)
            delta = np.maximum(delta, np.abs(D).max(axis=0))
            epsilon = max(epsilon, float(np.abs(np.diag(E)).max()))
            e_low, e_high = min(e_low, float(np.diag(E).min())), max(e_high, float(np.diag(E).max()))
            scale_a, scale_b = max(scale_a, np.abs(dA).max()), max(scale_b, np.abs(dB).max())
            if np.abs(residual_a).max() > worst_a:
                worst_a = float(np.abs(residual_a).max())
                flat = int(np.abs(residual_a).argmax())
                worst_entry = (flat // n + 1, flat % n + 1)
            worst_b = max(worst_b, float(np.abs(residual_b).max()))
        return MatchingReport(points=len(pts), delta=delta, epsilon=epsilon, E_range=(e_low, e_high),
                              unmatched_A=worst_a / scale_a if scale_a else 0.0,
                              unmatched_B=worst_b / scale_b if scale_b else 0.0, worst_A_entry=worst_entry,
                              nominal_A=A0, nominal_B=B0)
