"""The design-file skeleton that `fsmc-harness linearize` writes, and its per-entry report.

The skeleton has [design] (name from the FMU, placeholders for the description and the source), [plant] A, B and
the names and units of the states and inputs from the FMU, the operating point as an [operating_point] table
(x, u: the controller then works on the deviations from it) and as a comment naming each value, and [sliding], [bounds], [switching], [fuzzy], [limits] with
placeholder strings where numbers belong, which the schema refuses (one line naming the key) until they are
filled. With --vary, [bounds] delta and epsilon are the smallest that the matching check accepts and the
unmatched part of the variation is a comment.
"""
from __future__ import annotations

import json
import re

import numpy as np

from harness.design.linearize import Result

FILL = "FILL IN"


def _number(value: float) -> str:
    return repr(float(value)) if value != 0 else "0.0"


def _matrix(matrix: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(_number(v) for v in row) + "]" for row in matrix) + "]"


def _strings(items: list[str]) -> str:
    return json.dumps(items)


def _placeholder(what: str) -> str:
    return json.dumps([f"{FILL}: {what}"])


def design_name(result: Result, model_name: str) -> str:
    """A valid design name from the FMU's model name."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", model_name) or "plant"
    return name if name[0].isalpha() or name[0] == "_" else f"plant_{name}"[:64]


def command_line(result: Result) -> str:
    """The command that wrote the skeleton (for its header)."""
    req = result.request
    parts = [f"fsmc-harness linearize {req.fmu.name}", f"--states {','.join(req.states)}",
             f"--inputs {','.join(req.inputs)}"]
    parts += [f"--at {k}={v!r}" for k, v in req.at.items()]
    parts += [f"--vary {k}={lo!r}..{hi!r}" for k, (lo, hi) in req.vary.items()]
    return " ".join(parts)


def render(result: Result, model_name: str) -> str:
    """The skeleton's TOML text."""
    lin, req = result.nominal, result.request
    n, m = lin.A.shape[0], lin.B.shape[1]
    op_states = ", ".join(f"{s} = {float(v)!r}{' ' + u if u else ''}" for s, v, u in
                          zip(req.states, lin.x_op, result.state_units))
    op_inputs = ", ".join(f"{s} = {float(v)!r}{' ' + u if u else ''}" for s, v, u in
                          zip(req.inputs, lin.u_op, result.input_units))
    lines = [
        f"# Written by `{command_line(result)}`.",
        f"# [plant] A, B: the FMU's dx/dt = f(x, u) linearized about the operating point below ({lin.method}).",
        "# Operating point (the [operating_point] table at the end; the design is about the deviations from it):",
        f"#   states {op_states}",
        f"#   inputs {op_inputs}",
    ]
    if result.held_inputs:
        lines.append("#   other inputs held at " + ", ".join(f"{k} = {v!r}" for k, v in result.held_inputs.items()))
    if result.parameters:
        lines.append("#   parameters " + ", ".join(f"{k} = {v!r}" for k, v in result.parameters.items()))
    lines.append("# Error estimates (Richardson) of A and B, entry by entry:")
    lines += [f"#   A_error[{i + 1}] = {_matrix(lin.A_error[i:i + 1])[1:-1]}" for i in range(n)]
    lines += [f"#   B_error[{i + 1}] = {_matrix(lin.B_error[i:i + 1])[1:-1]}" for i in range(n)]
    lines += [f"# {note}" for note in kink_notes(result)]
    report = result.matching
    if report is not None:
        lines += [f"# --vary: the matching check (3) at the {report.points} vertices of "
                  + ", ".join(f"{k} in [{lo!r}, {hi!r}]" for k, (lo, hi) in req.vary.items())
                  + f": delta and epsilon below; unmatched part of Delta A {report.unmatched_A:.3g} (largest at "
                  f"A[{report.worst_A_entry[0]},{report.worst_A_entry[1]}]), of Delta B {report.unmatched_B:.3g} "
                  "(relative; 0 = matched)."]
    lines.append("# Every \"FILL IN\" string is refused by `fsmc-harness design` until it is replaced by numbers.")
    delta = (json.dumps([float(d) for d in report.delta]) if report is not None
             else _placeholder(f"{n} bounds delta_i >= 0 of (3a)"))
    epsilon = _number(report.epsilon) if report is not None else json.dumps(f"{FILL}: 0 <= epsilon < 1 of (3b)")
    lines += [
        "",
        "[design]",
        f"name = {json.dumps(design_name(result, model_name))}",
        f"description = {json.dumps(FILL + ': one sentence: what plant, what the controller does')}",
        f"source = {json.dumps('Plant: linearization of ' + req.fmu.name + ' by fsmc-harness linearize. ' + FILL + ': the citation of every number, our choices said so')}",
        "",
        "[plant]",
        f"A = {_matrix(lin.A)}",
        f"B = {_matrix(lin.B)}",
        f"states = {_strings(req.states)}",
        f"state_units = {_strings(result.state_units)}",
        f"inputs = {_strings(req.inputs)}",
        f"input_units = {_strings(result.input_units)}",
        "",
        "[sliding]",
        f"poles = {_placeholder(f'{n - m} poles of the sliding motion, in the open left half plane')}",
        "",
        "[bounds]",
        f"delta = {delta}",
        f"epsilon = {epsilon}",
        f"upsilon = {_placeholder(f'{m} bounds upsilon_j >= 0 of (3c)')}",
        "",
        "[switching]",
        'law = "robust"',
        f"phi_bl = {_placeholder(f'{m} boundary-layer widths >= 0 of (15)')}",
        "",
        "[fuzzy]",
        'law = "none"',
        "",
        "[limits]",
        f"u_max = {_placeholder(f'{m} saturation levels > 0')}",
        "",
        "[operating_point]",
        f"x = {json.dumps([float(v) for v in lin.x_op])}",
        f"u = {json.dumps([float(v) for v in lin.u_op])}",
        "",
    ]
    return "\n".join(lines)


def kink_notes(result: Result) -> list[str]:
    """One sentence per entry with a kink: its one-sided slopes differ, the entry is their mean."""
    lin, req = result.nominal, result.request
    notes = []
    for key, kink, matrix, names in (("A", lin.A_kink, lin.A, req.states), ("B", lin.B_kink, lin.B, req.inputs)):
        for i, j in zip(*np.nonzero(kink)):
            notes.append(f"{key}[{i + 1},{j + 1}] (d der({req.states[i]})/d {names[j]}): a kink, the one-sided "
                         f"slopes differ by {kink[i, j]:.3g} ({kink[i, j] / abs(matrix[i, j]):.2g} relative); the "
                         "entry is their mean")
    return notes


def entry_table(result: Result) -> str:
    """Every entry of A and B with its error estimate, one a line."""
    lin, req = result.nominal, result.request
    rows = [f"linearization of {req.fmu.name} ({lin.method}):"]
    for key, matrix, error, names in (("A", lin.A, lin.A_error, req.states), ("B", lin.B, lin.B_error, req.inputs)):
        for i, j in np.ndindex(matrix.shape):
            rows.append(f"  {key}[{i + 1},{j + 1}] = d der({req.states[i]})/d {names[j]} = {matrix[i, j]:.10g}"
                        f"   (error estimate {error[i, j]:.2g})")
    rows += [f"  note: {note}" for note in kink_notes(result)]
    if result.matching is not None:
        r = result.matching
        rows.append(f"  --vary: {r.points} vertices; delta = {[float(d) for d in r.delta]}, epsilon = {r.epsilon:.6g}, "
                    f"unmatched Delta A {r.unmatched_A:.3g}, Delta B {r.unmatched_B:.3g}")
    return "\n".join(rows) + "\n"
