"""Load reference_data/claims.toml and evaluate its predicates on per-run metrics, without eval().

A predicate is a Python-syntax expression parsed with `ast` and interpreted by a small tree walker that allows
only: int/float literals; the names smc, fsmc, sweep used as `<name>.<attribute>`; + - * / and unary - +;
comparisons (< <= > >= == !=, chained); and / or / not; calls abs(x), min(a, b, ...), max(a, b, ...).
Anything else (other names, subscripts, strings, lambdas, keyword arguments, ...) is rejected when the claims
file is loaded, with an error naming the claim id and the field.

Metrics passed to evaluate_claims: {scenario: {"smc": {metric: value}, "fsmc": {...}, "sweep": {...}}}.
`sweep` entries are the aggregates of sweep_aggregates() over the FSMC runs of the scenario's [sweep].
"""
from __future__ import annotations

import ast
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from harness.paths import ROOT

DEFAULT_CLAIMS = ROOT / "reference_data" / "claims.toml"

METRICS: tuple[str, ...] = (
    "settling_time", "overshoot", "steady_state_error", "iae", "rms_error", "reaching_time", "max_abs_u",
    "u_total_variation", "u_hf_power_fraction", "s_sign_changes",
)
SWEEP_AGGREGATES: tuple[str, ...] = ("min", "max", "mean", "median", "p95")
SWEEP_EXTRAS: tuple[str, ...] = ("n_runs", "n_failed")
RUN_NAMESPACES: tuple[str, ...] = ("smc", "fsmc")
FUNCTIONS = {"abs": abs, "min": min, "max": max}
_ID = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")

HOLDS, FAILS, NOT_EVALUATED = "holds", "fails", "not evaluated"


class ClaimsFileError(ValueError):
    """The claims file is malformed; the message names the claim id (or index) and the field."""


class PredicateError(ValueError):
    """A predicate uses syntax or names outside the allowed language."""


class MetricUnavailable(LookupError):
    """A metric a predicate needs is missing or NaN (the claim is then not evaluated)."""


def allowed_attributes(namespace: str) -> frozenset[str]:
    """Attribute names valid after `smc.` / `fsmc.` (METRICS) or `sweep.` (<metric>_<agg> and SWEEP_EXTRAS)."""
    if namespace in RUN_NAMESPACES:
        return frozenset(METRICS)
    if namespace == "sweep":
        return frozenset([f"{m}_{a}" for m in METRICS for a in SWEEP_AGGREGATES] + list(SWEEP_EXTRAS))
    raise KeyError(namespace)


_BINOPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b}
_CMPSYM = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
_CMPOPS = {ast.Lt: lambda a, b: a < b, ast.LtE: lambda a, b: a <= b, ast.Gt: lambda a, b: a > b,
           ast.GtE: lambda a, b: a >= b, ast.Eq: lambda a, b: a == b, ast.NotEq: lambda a, b: a != b}


def _check(node: ast.AST) -> None:
    """Raise PredicateError if node is outside the allowed language (see module docstring)."""
    if isinstance(node, ast.Expression):
        _check(node.body)
    elif isinstance(node, ast.BoolOp):
        for v in node.values:
            _check(v)
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd, ast.Not)):
        _check(node.operand)
    elif isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        _check(node.left)
        _check(node.right)
    elif isinstance(node, ast.Compare):
        if not all(type(op) in _CMPOPS for op in node.ops):
            raise PredicateError(f"comparison operator not allowed in {ast.unparse(node)!r}")
        for v in [node.left, *node.comparators]:
            _check(v)
    elif isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            raise PredicateError(f"only abs(), min(), max() may be called: {ast.unparse(node)!r}")
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise PredicateError(f"keyword or starred arguments not allowed: {ast.unparse(node)!r}")
        if (node.func.id == "abs" and len(node.args) != 1) or not node.args:
            raise PredicateError(f"wrong number of arguments: {ast.unparse(node)!r}")
        for a in node.args:
            _check(a)
    elif isinstance(node, ast.Attribute):
        if not isinstance(node.value, ast.Name) or node.value.id not in (*RUN_NAMESPACES, "sweep"):
            raise PredicateError(f"attributes only on smc, fsmc, sweep: {ast.unparse(node)!r}")
        if node.attr not in allowed_attributes(node.value.id):
            raise PredicateError(f"unknown metric {ast.unparse(node)!r}")
    elif isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise PredicateError(f"only int/float literals allowed, got {node.value!r}")
    elif isinstance(node, ast.Name):
        raise PredicateError(f"bare name {node.id!r} not allowed (use smc.<metric>, fsmc.<metric>, sweep.<agg>)")
    else:
        raise PredicateError(f"syntax not allowed: {type(node).__name__} in {ast.unparse(node)!r}")


def parse_predicate(text: str) -> ast.Expression:
    """Parse and validate a predicate; return its AST. Raises PredicateError."""
    if not isinstance(text, str) or not text.strip():
        raise PredicateError("predicate must be a non-empty string")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise PredicateError(f"syntax error: {exc.msg}") from None
    _check(tree)
    return tree


def referenced_metrics(text: str) -> set[str]:
    """Dotted names ('fsmc.settling_time', 'sweep.iae_max', ...) a predicate reads."""
    return {ast.unparse(n) for n in ast.walk(parse_predicate(text)) if isinstance(n, ast.Attribute)}


@dataclass(frozen=True)
class Term:
    """One comparison inside a predicate with the values of both sides."""

    text: str
    left: float
    right: float
    holds: bool


def _value(node: ast.AST, env: Mapping[str, Mapping[str, float]], terms: list[Term]) -> float | bool:
    if isinstance(node, ast.Expression):
        return _value(node.body, env, terms)
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Attribute):
        name = ast.unparse(node)
        ns = env.get(node.value.id)  # type: ignore[union-attr]
        if ns is None or node.attr not in ns or ns[node.attr] is None:
            raise MetricUnavailable(f"{name} is missing")
        val = float(ns[node.attr])
        if math.isnan(val):
            raise MetricUnavailable(f"{name} is NaN")
        return val
    if isinstance(node, ast.UnaryOp):
        v = _value(node.operand, env, terms)
        return (not v) if isinstance(node.op, ast.Not) else (-v if isinstance(node.op, ast.USub) else +v)
    if isinstance(node, ast.BinOp):
        a, b = _value(node.left, env, terms), _value(node.right, env, terms)
        if isinstance(node.op, ast.Div) and b == 0:
            raise MetricUnavailable(f"division by zero in {ast.unparse(node)!r}")
        return _BINOPS[type(node.op)](a, b)
    if isinstance(node, ast.Call):
        return FUNCTIONS[node.func.id](*[_value(a, env, terms) for a in node.args])  # type: ignore[union-attr]
    if isinstance(node, ast.BoolOp):  # all operands evaluated so that every term is reported
        vals = [bool(_value(v, env, terms)) for v in node.values]
        return all(vals) if isinstance(node.op, ast.And) else any(vals)
    if isinstance(node, ast.Compare):
        sides = [node.left, *node.comparators]
        vals = [_value(s, env, terms) for s in sides]
        ok = True
        for i, op in enumerate(node.ops):
            h = bool(_CMPOPS[type(op)](vals[i], vals[i + 1]))
            text = f"{ast.unparse(sides[i])} {_CMPSYM[type(op)]} {ast.unparse(sides[i + 1])}"
            terms.append(Term(text=text, left=float(vals[i]), right=float(vals[i + 1]), holds=h))
            ok = ok and h
        return ok
    raise PredicateError(f"unexpected node {type(node).__name__}")  # unreachable after _check


def evaluate_predicate(text: str, env: Mapping[str, Mapping[str, float]]) -> tuple[bool, list[Term]]:
    """Evaluate a predicate on env = {"smc": {...}, "fsmc": {...}, "sweep": {...}}; return (holds, terms).

    Raises PredicateError for disallowed syntax, MetricUnavailable for a missing/NaN metric or x/0.
    """
    tree = parse_predicate(text)
    terms: list[Term] = []
    return bool(_value(tree, env, terms)), terms


@dataclass(frozen=True)
class Clause:
    """One operand of a predicate's top-level `and` (the whole predicate if it has none), evaluated."""

    text: str
    holds: bool
    terms: tuple[Term, ...]


def top_level_clauses(text: str) -> list[ast.expr]:
    """The operands of the predicate's top-level `and` (nested and/or/not stay inside their clause); the whole
    expression as one clause if its top level is not an `and`."""
    body = parse_predicate(text).body
    if isinstance(body, ast.BoolOp) and isinstance(body.op, ast.And):
        return list(body.values)
    return [body]


def evaluate_clauses(text: str, env: Mapping[str, Mapping[str, float]]) -> list[Clause]:
    """Each top-level clause of a predicate evaluated on its own: the predicate holds iff every clause holds, so
    the failing clauses are exactly why it fails. Raises like evaluate_predicate."""
    out = []
    for node in top_level_clauses(text):
        terms: list[Term] = []
        holds = bool(_value(node, env, terms))
        out.append(Clause(text=ast.unparse(node), holds=holds, terms=tuple(terms)))
    return out


# ------------------------------------------------------------------------------------------------ claims file
@dataclass(frozen=True)
class Claim:
    """One [[claim]] of claims.toml."""

    id: str
    quote: str
    section: str
    figures: tuple[str, ...]
    evidence: str
    scenarios: tuple[str, ...]
    rationale: str
    predicate: str | None
    testable: bool = True
    not_testable_reason: str = ""
    study: str | None = None  # evaluated from this study table (harness/study/claim.py) instead of a predicate


_REQUIRED_STR = ("id", "quote", "section", "evidence", "rationale")


def _claim_from_table(i: int, tab: object, known_scenarios: frozenset[str] | None) -> Claim:
    label = f"claim #{i + 1}"
    if not isinstance(tab, dict):
        raise ClaimsFileError(f"{label}: must be a table")
    if isinstance(tab.get("id"), str):
        label = f"claim {tab['id']!r}"

    def need_str(key: str) -> str:
        val = tab.get(key)
        if not isinstance(val, str) or not val.strip():
            raise ClaimsFileError(f"{label}: field '{key}' must be a non-empty string")
        return val

    for key in _REQUIRED_STR:
        need_str(key)
    if not _ID.match(tab["id"]):
        raise ClaimsFileError(f"{label}: field 'id' must match {_ID.pattern}")
    known = {"id", "quote", "section", "figures", "evidence", "scenarios", "rationale", "predicate", "testable",
             "not_testable_reason", "study"}
    extra = set(tab) - known
    if extra:
        raise ClaimsFileError(f"{label}: unknown field(s) {', '.join(sorted(extra))}")
    for key in ("figures", "scenarios"):
        val = tab.get(key)
        if not isinstance(val, list) or not all(isinstance(v, str) and v for v in val):
            raise ClaimsFileError(f"{label}: field '{key}' must be a list of non-empty strings")
    testable = tab.get("testable", True)
    if not isinstance(testable, bool):
        raise ClaimsFileError(f"{label}: field 'testable' must be true or false")
    predicate = tab.get("predicate")
    study = tab.get("study")
    if study is not None:
        if not isinstance(study, str) or not study.strip() or not testable or predicate is not None:
            raise ClaimsFileError(f"{label}: field 'study' (the study table that evaluates the claim) needs "
                                  "testable = true and no predicate")
    elif testable:
        if predicate is None:
            raise ClaimsFileError(f"{label}: field 'predicate' is required when testable")
        try:
            parse_predicate(predicate)
        except PredicateError as exc:
            raise ClaimsFileError(f"{label}: field 'predicate': {exc}") from None
        if not tab["scenarios"]:
            raise ClaimsFileError(f"{label}: field 'scenarios' must not be empty for a testable claim")
    else:
        if predicate is not None:
            raise ClaimsFileError(f"{label}: field 'predicate' must be absent when testable = false")
        if not isinstance(tab.get("not_testable_reason"), str) or not tab["not_testable_reason"].strip():
            raise ClaimsFileError(f"{label}: field 'not_testable_reason' is required when testable = false")
    if known_scenarios is not None:
        unknown = [s for s in tab["scenarios"] if s not in known_scenarios]
        if unknown:
            raise ClaimsFileError(f"{label}: field 'scenarios': unknown scenario(s) {', '.join(unknown)}")
    return Claim(id=tab["id"], quote=tab["quote"], section=tab["section"], figures=tuple(tab["figures"]),
                 evidence=tab["evidence"], scenarios=tuple(tab["scenarios"]), rationale=tab["rationale"],
                 predicate=predicate, testable=testable, not_testable_reason=tab.get("not_testable_reason", ""),
                 study=study)


def load_claims(path: str | Path = DEFAULT_CLAIMS, known_scenarios: Iterable[str] | None = None) -> list[Claim]:
    """Read and validate a claims file; `known_scenarios` (e.g. the stems of harness/scenarios/*.toml), when
    given, restricts the scenario names. Raises ClaimsFileError naming the claim and field."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ClaimsFileError(f"{path}: not valid TOML: {exc}") from None
    if data.get("schema_version") != 1:
        raise ClaimsFileError(f"{path}: field 'schema_version' must be 1")
    tables = data.get("claim")
    if not isinstance(tables, list) or not tables:
        raise ClaimsFileError(f"{path}: no [[claim]] tables")
    ks = frozenset(known_scenarios) if known_scenarios is not None else None
    claims = [_claim_from_table(i, t, ks) for i, t in enumerate(tables)]
    seen: set[str] = set()
    for c in claims:
        if c.id in seen:
            raise ClaimsFileError(f"claim {c.id!r}: field 'id' is not unique")
        seen.add(c.id)
    return claims


# ------------------------------------------------------------------------------------------------ evaluation
@dataclass(frozen=True)
class ClaimResult:
    """Outcome of one claim on one scenario: status HOLDS / FAILS / NOT_EVALUATED (then `reason` says why)."""

    claim_id: str
    scenario: str
    status: str
    holds: bool | None
    predicate: str | None
    terms: tuple[Term, ...] = field(default_factory=tuple)
    reason: str = ""


def evaluate_claim(claim: Claim, scenario: str,
                   metrics: Mapping[str, Mapping[str, Mapping[str, float]]]) -> ClaimResult:
    """Evaluate one claim on one scenario; metrics = {scenario: {"smc"|"fsmc"|"sweep": {name: value}}}."""
    if not claim.testable:
        return ClaimResult(claim.id, scenario, NOT_EVALUATED, None, None, (),
                           f"not testable: {claim.not_testable_reason}")
    if claim.study is not None:
        return ClaimResult(claim.id, scenario, NOT_EVALUATED, None, None, (),
                           f"evaluated from the study table {claim.study}, not from run metrics")
    if scenario not in metrics:
        return ClaimResult(claim.id, scenario, NOT_EVALUATED, None, claim.predicate, (),
                           f"scenario {scenario} was not run")
    try:
        ok, terms = evaluate_predicate(claim.predicate or "", metrics[scenario])
    except MetricUnavailable as exc:
        return ClaimResult(claim.id, scenario, NOT_EVALUATED, None, claim.predicate, (), str(exc))
    return ClaimResult(claim.id, scenario, HOLDS if ok else FAILS, ok, claim.predicate, tuple(terms))


def evaluate_claims(claims: Sequence[Claim],
                    metrics: Mapping[str, Mapping[str, Mapping[str, float]]]) -> list[ClaimResult]:
    """evaluate_claim for every claim and each of its scenarios (a claim without scenarios gives one
    not-evaluated row with scenario '-')."""
    out: list[ClaimResult] = []
    for c in claims:
        for sc in c.scenarios or ("-",):
            out.append(evaluate_claim(c, sc, metrics))
    return out


def _percentile(vals: np.ndarray, q: float) -> float:
    """numpy.percentile (linear method) that stays +-inf instead of NaN when the neighbours are infinite."""
    v = np.sort(vals)
    pos = q / 100.0 * (len(v) - 1)
    lo, hi = int(math.floor(pos)), int(math.ceil(pos))
    if lo == hi or v[lo] == v[hi]:
        return float(v[lo])
    if math.isinf(v[lo]) or math.isinf(v[hi]):
        return float(v[hi]) if math.isinf(v[hi]) else float(v[lo])
    return float(v[lo] + (pos - lo) * (v[hi] - v[lo]))


def sweep_aggregates(runs: Sequence[Mapping[str, float]], n_failed: int = 0) -> dict[str, float]:
    """Aggregates of per-run metric dicts of a sweep: <metric>_min/_max/_mean/_median/_p95 for every metric in
    METRICS present in all runs (p95: numpy.percentile, linear), plus n_runs = len(runs) and n_failed.
    NaN values propagate; +inf values give +inf max/mean/p95."""
    out: dict[str, float] = {"n_runs": float(len(runs)), "n_failed": float(n_failed)}
    if not runs:
        return out
    for m in METRICS:
        if not all(m in r for r in runs):
            continue
        vals = np.array([float(r[m]) for r in runs])
        if np.any(np.isnan(vals)):
            for a in SWEEP_AGGREGATES:
                out[f"{m}_{a}"] = math.nan
            continue
        out[f"{m}_min"] = float(np.min(vals))
        out[f"{m}_max"] = float(np.max(vals))
        out[f"{m}_mean"] = float(np.mean(vals))
        out[f"{m}_median"] = _percentile(vals, 50.0)
        out[f"{m}_p95"] = _percentile(vals, 95.0)
    return out


def format_results(results: Sequence[ClaimResult]) -> str:
    """Plain-text table: status, claim id, scenario, then the terms (left op right) or the reason."""
    lines = []
    for r in results:
        detail = r.reason if r.status == NOT_EVALUATED else "; ".join(
            f"{t.text}: {t.left:.4g} vs {t.right:.4g} {'ok' if t.holds else 'NO'}" for t in r.terms)
        lines.append(f"{r.status:13s}  {r.claim_id:38s}  {r.scenario:18s}  {detail}")
    return "\n".join(lines)
