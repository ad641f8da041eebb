"""Validate and load traces digitized from the paper's figures (format: reference_data/digitized/README.md).

The project ships NO digitized data. This loader exists so that such data, if someone digitizes the figures
from a copy of the paper, is checked before harness/analysis/compare.py uses it.

A file is a CSV (lines starting with '#' are comments) with exactly the columns
    figure, panel, signal, unit, time, value, digitizing_tool
one row per digitized point. load_digitized(path) returns one DigitizedTrace per (figure, panel, signal), with
values converted to SI and points sorted by time (stable, so a vertical edge digitized as two points at the
same time keeps its order).
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

COLUMNS: tuple[str, ...] = ("figure", "panel", "signal", "unit", "time", "value", "digitizing_tool")

# Figures with time responses and what the paper says they show (Sections III-C and III-D).
FIGURES: dict[str, dict[str, str]] = {
    "Fig. 3": {"scenario": "free_motion", "controller": "smc", "kind": "simulation"},
    "Fig. 4": {"scenario": "free_motion", "controller": "fsmc", "kind": "simulation"},
    "Fig. 5": {"scenario": "digging", "controller": "smc", "kind": "simulation"},
    "Fig. 6": {"scenario": "digging", "controller": "fsmc", "kind": "simulation"},
    "Fig. 7": {"scenario": "free_motion_10ms", "controller": "smc", "kind": "experiment"},
    "Fig. 8": {"scenario": "free_motion_10ms", "controller": "fsmc", "kind": "experiment"},
    "Fig. 9": {"scenario": "digging_10ms", "controller": "fsmc", "kind": "field trial"},
}

# signal name (harness column) -> {accepted unit: factor to SI}
SIGNAL_UNITS: dict[str, dict[str, float]] = {
    "x": {"m": 1.0, "mm": 1e-3},
    "x_ref": {"m": 1.0, "mm": 1e-3},
    "e": {"m": 1.0, "mm": 1e-3},
    "v": {"m/s": 1.0, "mm/s": 1e-3},
    "u": {"V": 1.0, "mV": 1e-3},
    "p_L": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5},
    "F_ext": {"N": 1.0, "kN": 1e3},
    "s": {"m/s2": 1.0},
}
SI_UNIT: dict[str, str] = {"x": "m", "x_ref": "m", "e": "m", "v": "m/s", "u": "V", "p_L": "Pa", "F_ext": "N",
                           "s": "m/s2"}
_PANEL = re.compile(r"^[A-Za-z0-9_()\- ]{1,40}$")


class DigitizedFormatError(ValueError):
    """A digitized-trace file violates the format; the message names the file, line and column."""


@dataclass(frozen=True)
class DigitizedTrace:
    """One digitized curve, in SI units, sorted by time."""

    figure: str
    panel: str
    signal: str
    unit: str  # SI unit after conversion
    time: np.ndarray  # s
    value: np.ndarray
    digitizing_tool: str
    source: str  # file the trace came from

    @property
    def scenario(self) -> str:
        """Harness scenario the figure corresponds to (FIGURES)."""
        return FIGURES[self.figure]["scenario"]

    @property
    def controller(self) -> str:
        """'smc' or 'fsmc' (FIGURES)."""
        return FIGURES[self.figure]["controller"]


def _float(text: str, where: str) -> float:
    try:
        val = float(text)
    except ValueError:
        raise DigitizedFormatError(f"{where}: not a number: {text!r}") from None
    if not math.isfinite(val):
        raise DigitizedFormatError(f"{where}: not finite: {text!r}")
    return val


def load_digitized(path: str | Path) -> dict[tuple[str, str, str], DigitizedTrace]:
    """Validate one digitized CSV and return {(figure, panel, signal): DigitizedTrace}.

    Checks: exact column set; figure in FIGURES; non-empty panel of [A-Za-z0-9_()- ], at most 40 characters;
    signal in SIGNAL_UNITS with one of its accepted units, the same unit and the same tool throughout a trace;
    time and value finite, time >= 0 (seconds); at least 2 points per trace; non-empty digitizing_tool.
    """
    path = Path(path)
    points: dict[tuple[str, str, str], list[tuple[float, float]]] = {}
    meta: dict[tuple[str, str, str], tuple[str, str]] = {}
    with open(path, encoding="utf-8", newline="") as fh:
        lines = [(i + 1, ln) for i, ln in enumerate(fh) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise DigitizedFormatError(f"{path}: no header line")
    reader = csv.reader([ln for _, ln in lines])
    rows = list(reader)
    header = [h.strip() for h in rows[0]]
    if sorted(header) != sorted(COLUMNS) or len(header) != len(COLUMNS):
        raise DigitizedFormatError(f"{path}:{lines[0][0]}: columns must be exactly {', '.join(COLUMNS)}; "
                                   f"got {', '.join(header)}")
    col = {name: header.index(name) for name in COLUMNS}
    if len(rows) < 2:
        raise DigitizedFormatError(f"{path}: no data rows")
    for (lineno, _), row in zip(lines[1:], rows[1:]):
        where = f"{path}:{lineno}"
        if len(row) != len(COLUMNS):
            raise DigitizedFormatError(f"{where}: expected {len(COLUMNS)} fields, got {len(row)}")
        f = {name: row[col[name]].strip() for name in COLUMNS}
        if f["figure"] not in FIGURES:
            raise DigitizedFormatError(f"{where}: column figure: {f['figure']!r} is not one of {', '.join(FIGURES)}")
        if not _PANEL.match(f["panel"]):
            raise DigitizedFormatError(f"{where}: column panel: {f['panel']!r} is empty or has other characters")
        if f["signal"] not in SIGNAL_UNITS:
            raise DigitizedFormatError(f"{where}: column signal: {f['signal']!r} is not one of "
                                       f"{', '.join(SIGNAL_UNITS)}")
        if f["unit"] not in SIGNAL_UNITS[f["signal"]]:
            raise DigitizedFormatError(f"{where}: column unit: {f['unit']!r} is not a unit of {f['signal']} "
                                       f"({', '.join(SIGNAL_UNITS[f['signal']])})")
        if not f["digitizing_tool"]:
            raise DigitizedFormatError(f"{where}: column digitizing_tool is empty")
        t = _float(f["time"], f"{where}: column time")
        if t < 0.0:
            raise DigitizedFormatError(f"{where}: column time: negative time {t}")
        v = _float(f["value"], f"{where}: column value")
        key = (f["figure"], f["panel"], f["signal"])
        if key in meta and meta[key] != (f["unit"], f["digitizing_tool"]):
            raise DigitizedFormatError(f"{where}: trace {key}: unit or digitizing_tool differs from its first row "
                                       f"{meta[key]}")
        meta.setdefault(key, (f["unit"], f["digitizing_tool"]))
        points.setdefault(key, []).append((t, v * SIGNAL_UNITS[f["signal"]][f["unit"]]))
    traces: dict[tuple[str, str, str], DigitizedTrace] = {}
    for key, pts in points.items():
        if len(pts) < 2:
            raise DigitizedFormatError(f"{path}: trace {key} has fewer than 2 points")
        arr = np.array(pts)
        order = np.argsort(arr[:, 0], kind="stable")
        traces[key] = DigitizedTrace(figure=key[0], panel=key[1], signal=key[2], unit=SI_UNIT[key[2]],
                                     time=arr[order, 0], value=arr[order, 1], digitizing_tool=meta[key][1],
                                     source=str(path))
    return traces


def load_directory(directory: str | Path) -> dict[tuple[str, str, str], DigitizedTrace]:
    """load_digitized for every *.csv in directory (none shipped: returns {}); a trace defined twice is an error."""
    out: dict[tuple[str, str, str], DigitizedTrace] = {}
    for p in sorted(Path(directory).glob("*.csv")):
        for key, tr in load_digitized(p).items():
            if key in out:
                raise DigitizedFormatError(f"{p}: trace {key} already defined in {out[key].source}")
            out[key] = tr
    return out
