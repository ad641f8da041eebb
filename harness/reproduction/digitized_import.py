"""`fsmc-harness digitized import`: a WebPlotDigitizer export into the digitized-trace format of
reference_data/digitized/README.md, checked by reference_data/digitized_loader.py before it is written.

Accepted exports (x = time, y = the signal, both as calibrated in WebPlotDigitizer):

* CSV of one dataset ("Download .CSV" in View Data): one `x,y` pair per line, no header (a header line of
  non-numbers is skipped);
* CSV of all datasets ("Export all data"): a first line of dataset names over two columns each, a second line
  `X,Y,X,Y,...`, then the pairs (shorter datasets leave their cells empty); `--dataset NAME` picks one when
  there are several;
* the JSON project file (`wpd.json`, or the `.tar` project holding it): the calibrated `value` of each point of
  the dataset named by `--dataset` (optional when the project has one dataset); the tool version is taken from
  the project's `version`.

The output is written only if the loader accepts it (and no other file of the output folder defines the same
trace); an existing output file is kept unless --force is given.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import tarfile
import tempfile
from datetime import date
from pathlib import Path

from harness.reproduction.oracle_checks import REFERENCE, _reference_module
from harness.errors import InputError

DEFAULT_TOOL = "WebPlotDigitizer"
#: Units of the x axis (time) accepted, with their factor to seconds.
TIME_UNITS = {"s": 1.0, "ms": 1e-3}


def _loader():
    return _reference_module("digitized_loader.py")


def _number(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value


def read_csv_export(path: Path, dataset: str | None) -> tuple[list[tuple[float, float]], str]:
    """(x, y) pairs and the dataset's name ('' for a one-dataset CSV) from a WebPlotDigitizer CSV export."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    rows = [[cell.strip() for cell in row] for row in csv.reader(io.StringIO(text)) if any(c.strip() for c in row)]
    if not rows:
        raise InputError(f"{path}: empty file, expected x,y pairs")
    header: list[str] = []
    while rows and any(c and _number(c) is None for c in rows[0]):
        header.append(rows.pop(0))
    if len(header) > 2:
        raise InputError(f"{path}: {len(header)} header lines; a WebPlotDigitizer CSV has none (one dataset) or two "
                         "(dataset names, then X,Y)")
    width = max(len(r) for r in rows) if rows else 0
    if width % 2 or width == 0:
        raise InputError(f"{path}: rows have {width} columns; expected x,y pairs (2 columns per dataset)")
    names = [""] * (width // 2)
    if len(header) == 2:
        names = [header[0][2 * i] if 2 * i < len(header[0]) else "" for i in range(width // 2)]
    if len(names) > 1:
        if dataset is None:
            raise InputError(f"{path}: {len(names)} datasets ({', '.join(names)}); choose one with --dataset NAME")
        if dataset not in names:
            raise InputError(f"{path}: no dataset '{dataset}'; the export has: {', '.join(names)}")
        column = 2 * names.index(dataset)
    else:
        if dataset is not None and dataset != names[0]:
            raise InputError(f"{path}: no dataset '{dataset}'; the export has one"
                             + (f", '{names[0]}'" if names[0] else " without a name"))
        column = 0
    pairs = []
    first = len(header) + 1
    for lineno, row in enumerate(rows, start=first):
        cells = (row + [""] * width)[column:column + 2]
        if not cells[0] and not cells[1]:
            continue  # a shorter dataset of a multi-dataset export
        x, y = _number(cells[0]), _number(cells[1])
        if x is None or y is None or not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(f"{path}: data row {lineno}: {cells[0]!r}, {cells[1]!r} is not a pair of finite numbers")
        pairs.append((x, y))
    return pairs, names[column // 2]


def _project_json(path: Path) -> dict:
    try:
        if tarfile.is_tarfile(path):
            with tarfile.open(path) as archive:
                member = next((m for m in archive.getmembers() if m.name.endswith("wpd.json")), None)
                if member is None:
                    raise InputError(f"{path}: a .tar without wpd.json is not a WebPlotDigitizer project")
                return json.loads(archive.extractfile(member).read().decode("utf-8"))
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tarfile.TarError) as exc:
        raise InputError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON: {exc}") from None


def read_json_project(path: Path, dataset: str | None) -> tuple[list[tuple[float, float]], str, str | None]:
    """(x, y) pairs, the dataset's name and the tool version ('WebPlotDigitizer 4.6', or None) from a
    WebPlotDigitizer project: the calibrated `value` of each point of the chosen dataset of `datasetColl`."""
    project = _project_json(path)
    datasets = project.get("datasetColl") if isinstance(project, dict) else None
    if not isinstance(datasets, list) or not datasets:
        raise InputError(f"{path}: no datasetColl: not a WebPlotDigitizer project file")
    names = [str(d.get("name", "")) for d in datasets if isinstance(d, dict)]
    if dataset is None:
        if len(datasets) > 1:
            raise InputError(f"{path}: {len(datasets)} datasets ({', '.join(names)}); choose one with --dataset NAME")
        chosen = datasets[0]
    elif dataset in names:
        chosen = datasets[names.index(dataset)]
    else:
        raise InputError(f"{path}: no dataset '{dataset}'; the project has: {', '.join(names)}")
    axes = {a.get("name"): a for a in project.get("axesColl", []) if isinstance(a, dict)}
    axis = axes.get(chosen.get("axesName"))
    if axis is not None and (axis.get("type") not in (None, "XYAxes") or axis.get("isLogX") or axis.get("isLogY")):
        raise InputError(f"{path}: dataset '{chosen.get('name')}' uses axes '{axis.get('name')}' of type "
                         f"{axis.get('type')} (log: {axis.get('isLogX')}/{axis.get('isLogY')}); only linear XY axes "
                         "give time and value directly")
    pairs = []
    for i, point in enumerate(chosen.get("data", []), start=1):
        value = point.get("value") if isinstance(point, dict) else None
        if not (isinstance(value, list) and len(value) >= 2 and all(isinstance(v, (int, float)) and
                                                                    not isinstance(v, bool) for v in value[:2])):
            raise InputError(f"{path}: dataset '{chosen.get('name')}' point {i}: no calibrated value [x, y] "
                             "(calibrate the axes in WebPlotDigitizer first)")
        pairs.append((float(value[0]), float(value[1])))
    version = project.get("version")
    tool = (f"{DEFAULT_TOOL} {'.'.join(str(v) for v in version)}" if isinstance(version, list) and version
            else None)
    return pairs, str(chosen.get("name", "")), tool


def _check_arguments(figure: str, panel: str, signal: str, unit: str) -> None:
    loader = _loader()
    if figure not in loader.FIGURES:
        raise InputError(f"--figure {figure!r}: not one of {', '.join(loader.FIGURES)}")
    if signal not in loader.SIGNAL_UNITS:
        raise InputError(f"--signal {signal!r}: not one of {', '.join(loader.SIGNAL_UNITS)}")
    if unit not in loader.SIGNAL_UNITS[signal]:
        raise InputError(f"--unit {unit!r}: not a unit of {signal} ({', '.join(loader.SIGNAL_UNITS[signal])})")
    if not loader._PANEL.match(panel):
        raise InputError(f"--panel {panel!r}: use 1-40 letters, digits, spaces and _ ( ) -")


def default_output(figure: str, panel: str, signal: str) -> Path:
    """reference_data/digitized/<figure>_<panel>_<signal>.csv, e.g. fig4_position_x.csv."""
    name = re.sub(r"[^a-z0-9]+", "_", f"{figure.replace('. ', '')}_{panel}_{signal}".lower()).strip("_")
    return REFERENCE / "digitized" / f"{name}.csv"


def import_export(file: Path, figure: str, panel: str, signal: str, unit: str, dataset: str | None = None,
                  out: Path | None = None, tool: str | None = None, time_unit: str = "s",
                  force: bool = False) -> tuple[Path, int]:
    """Convert one WebPlotDigitizer export (CSV or JSON project, by content) into the digitized format, check it
    with the loader, and write it; return (the file written, the number of points)."""
    file = Path(file)
    _check_arguments(figure, panel, signal, unit)
    if time_unit not in TIME_UNITS:
        raise InputError(f"--time-unit {time_unit!r}: not one of {', '.join(TIME_UNITS)}")
    if not file.is_file():
        raise InputError(f"{file}: no such file")
    head = file.read_bytes()[:512].lstrip()
    if head.startswith(b"{") or tarfile.is_tarfile(file):
        pairs, name, project_tool = read_json_project(file, dataset)
        kind = "JSON project"
    else:
        (pairs, name), project_tool = read_csv_export(file, dataset), None
        kind = "CSV export"
    if len(pairs) < 2:
        raise InputError(f"{file}: {len(pairs)} point(s); a trace needs at least 2")
    tool = tool or project_tool or DEFAULT_TOOL
    if "," in tool or "\n" in tool:
        raise InputError(f"--tool {tool!r}: no commas or line breaks")
    out = Path(out) if out is not None else default_output(figure, panel, signal)
    if out.exists() and not force:
        raise InputError(f"{out}: exists; give --force to replace it or --out FILE for another file")
    factor = TIME_UNITS[time_unit]
    lines = [f"# imported by fsmc-harness digitized import from {file.name} (WebPlotDigitizer {kind}"
             + (f", dataset '{name}'" if name else "") + f") on {date.today().isoformat()}",
             "# x axis: time in " + time_unit + "; y axis: " + f"{signal} in {unit}",
             ",".join(_loader().COLUMNS)]
    for x, y in pairs:
        fields = {"figure": figure, "panel": panel, "signal": signal, "unit": unit, "time": repr(x * factor),
                  "value": repr(y), "digitizing_tool": tool}
        lines.append(",".join(fields[c] for c in _loader().COLUMNS))
    out.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8", newline="") as stream:
            stream.write("\n".join(lines) + "\n")
        loader = _loader()
        try:
            traces = loader.load_digitized(tmp)
            strict = out.parent.resolve() == (REFERENCE / "digitized").resolve()
            for other in sorted(out.parent.glob("*.csv")):
                if other.resolve() != out.resolve():
                    try:
                        clash = set(traces) & set(loader.load_digitized(other))
                    except loader.DigitizedFormatError:
                        if strict:  # reference_data/digitized/ holds only traces: load_directory would fail
                            raise
                        continue  # another folder may hold other CSV files (e.g. the export itself)
                    if clash:
                        raise loader.DigitizedFormatError(f"trace {sorted(clash)[0]} is already defined in {other}")
        except loader.DigitizedFormatError as exc:
            raise InputError(f"{file}: the imported trace fails the format check: "
                             f"{str(exc).replace(tmp, str(out))}") from None
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return out, len(pairs)
