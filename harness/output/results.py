"""Writing results without ever leaving a half-written file or destroying an earlier good one, and reading them
back.

Every file is written to a temporary name in the destination folder and renamed into place. A run that did not
complete is written as <name>.incomplete.csv with its error in <name>.incomplete.json, next to (never over) the
last complete <name>.csv.

JSON: every JSON file is strict JSON (RFC 8259: no NaN or Infinity tokens, and no strings standing for numbers).
A value that is not a finite number is written as null. In a run's `metrics`, the only non-finite value a
complete run has is +infinity, for settling_time ("never settled": the run ended with a segment outside the
settling band) and reaching_time ("never reached": |s| never fell into its band); such a metric is null and its
name is listed under `never_reached`. read_run_json() turns those nulls back into float("inf"); any other null
metric reads as NaN.

CSV: each CSV has a sidecar <name>.csv-metadata.json next to it in the W3C CSV on the Web layout ("Metadata
Vocabulary for Tabular Data"): one entry per column, in order, with its name ("titles" = the header cell), its
unit ("schema:unitText", "-" for dimensionless, "" for unknown) and a description. In CSV cells, a metric that
never settled / never reached is written as `inf` (what pandas and numpy write and read back as infinity).
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

from harness.simulation.excavator import RunResult


def atomic_write(path: Path, write: Callable[[IO[str]], None]) -> None:
    """Write a text file through a temporary file in the same folder, then rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8", newline="") as stream:
            write(stream)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_figure(fig: object, path: Path, dpi: int) -> None:
    """Render a matplotlib figure to PNG at `dpi`, close it, and write the bytes atomically (temporary file in the
    same folder, then rename): a failed render leaves an earlier figure in place."""
    import io

    import matplotlib.pyplot as plt  # here: the CSV and JSON writers do not need matplotlib

    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format="png", dpi=dpi)  # type: ignore[attr-defined]
    finally:
        plt.close(fig)  # type: ignore[arg-type]
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(buffer.getvalue())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


#: Metrics that are +infinity when the event they time never happens within the run, and what that means.
UNBOUNDED_METRICS = {"settling_time": "never settled", "reaching_time": "never reached"}


def _jsonable(value: object) -> object:
    """value with numpy scalars made Python scalars and every non-finite float replaced by None (JSON null)."""
    if hasattr(value, "item") and not isinstance(value, (list, dict, str)):
        value = value.item()  # numpy scalars
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def write_json(path: Path, data: dict) -> None:
    """Atomically write a strict JSON document: non-finite floats (inf, -inf, NaN) become null."""
    atomic_write(path, lambda f: json.dump(_jsonable(data), f, indent=2, sort_keys=False, allow_nan=False))


def metrics_document(metrics: dict[str, float]) -> dict:
    """The `metrics` and `never_reached` entries of a run's JSON: metrics with +inf as null, and the names of the
    metrics that are +inf (see the module docstring)."""
    return {"metrics": dict(metrics),
            "never_reached": [k for k, v in metrics.items() if isinstance(v, float) and v == math.inf]}


def read_metrics(document: dict) -> dict[str, float]:
    """The metrics of a run's JSON document as floats: null is +inf for a metric listed in `never_reached`, NaN
    for any other."""
    never = set(document.get("never_reached", []))
    return {k: (math.inf if k in never else math.nan) if v is None else float(v)
            for k, v in document.get("metrics", {}).items()}


def read_run_json(path: Path) -> dict:
    """A run's JSON as written by write_run, with `metrics` decoded by read_metrics."""
    document = json.loads(Path(path).read_text(encoding="utf-8"))
    document["metrics"] = read_metrics(document)
    return document


def csv_metadata_path(csv_path: Path) -> Path:
    """The sidecar of a CSV file: <name>.csv-metadata.json (the CSV on the Web naming convention)."""
    return csv_path.with_name(csv_path.name + "-metadata.json")


def write_csv_metadata(csv_path: Path, columns: list[str], units: dict[str, str],
                       descriptions: dict[str, str] | None = None, title: str = "") -> None:
    """Write the sidecar of csv_path: every column in order with its unit and description (see the module
    docstring)."""
    descriptions = descriptions or {}
    write_json(csv_metadata_path(csv_path), {
        "@context": "http://www.w3.org/ns/csvw",
        "url": csv_path.name,
        "dc:title": title or csv_path.stem,
        "tableSchema": {"columns": [
            {"name": c, "titles": c, "schema:unitText": units.get(c, ""),
             **({"dc:description": descriptions[c]} if c in descriptions else {})} for c in columns]},
    })


def read_csv_units(csv_path: Path) -> dict[str, str]:
    """Column name -> unit, from the sidecar of csv_path."""
    document = json.loads(csv_metadata_path(csv_path).read_text(encoding="utf-8"))
    return {c["name"]: c["schema:unitText"] for c in document["tableSchema"]["columns"]}


def write_frame_csv(path: Path, frame) -> None:
    """Atomically write a numeric DataFrame as CSV: a header of the column names, then 10 significant digits per
    value (numpy's savetxt, several times faster than pandas' float formatting)."""
    import numpy as np

    atomic_write(path, lambda f: np.savetxt(f, frame.to_numpy(dtype=float), fmt="%.10g", delimiter=",",
                                            header=",".join(frame.columns), comments=""))


def run_stem(result: RunResult) -> str:
    """File stem of a run: <scenario>_<controller>."""
    return f"{result.scenario}_{result.controller}"


def write_run(out_dir: Path, result: RunResult, metrics: dict | None = None, stem: str | None = None,
              extra: dict | None = None) -> Path:
    """Write a run's CSV (time first, one column per signal) and its metadata JSON (units, parameters, status,
    metrics, and the `extra` entries, e.g. the parameter set and --set overrides); return the CSV path. An
    incomplete run goes to <stem>.incomplete.*."""
    stem = stem or run_stem(result)
    suffix = "" if result.complete else ".incomplete"
    csv_path = out_dir / f"{stem}{suffix}.csv"
    units = result.frame.attrs.get("units", {})
    write_frame_csv(csv_path, result.frame)
    write_csv_metadata(csv_path, list(result.frame.columns), units,
                       title=f"{result.scenario} / {result.controller}: one row per communication point")
    write_json(out_dir / f"{stem}{suffix}.json", {
        "scenario": result.scenario, "controller": result.controller, "complete": result.complete,
        "error": result.error, "rows": len(result.frame), "units": units,
        "plant_params": result.plant_params, "controller_params": result.controller_params,
        **metrics_document(metrics or {}), **(extra or {}),
    })
    return csv_path
