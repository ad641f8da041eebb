"""Scenario files (TOML under harness/scenarios/): what to run, and the reference and load signals they define.

A scenario fixes the duration, the plant's communication step, the controller's sample period (an integer
multiple of the plant step), the reference x_ref(t) (with v_ref = a_ref = 0), the external force F_ext(t), start
values for either FMU, and optionally a robustness sweep. Every problem is reported as InputError naming the file
and the field.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
#: The scenarios `python -m harness validate` runs for both controllers.
PAPER_SCENARIOS = ("free_motion", "digging", "free_motion_10ms", "digging_10ms", "free_motion_fine")


@dataclass(frozen=True)
class Sweep:
    """A robustness sweep: each run draws every listed plant parameter uniformly in nominal*(1 +- variation)."""

    runs: int
    seed: int
    variation: float
    parameters: tuple[str, ...]


@dataclass(frozen=True)
class Scenario:
    """One parsed scenario file."""

    name: str
    title: str
    source: str
    interpretation: str
    path: Path
    duration: float
    plant_step: float
    controller_period: float
    reference: dict
    load: dict
    plant: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    sweep: Sweep | None = None

    @property
    def n_steps(self) -> int:
        """Number of plant communication steps."""
        return int(round(self.duration / self.plant_step))

    @property
    def ratio(self) -> int:
        """Controller sample period in plant steps."""
        return int(round(self.controller_period / self.plant_step))

    def times(self) -> np.ndarray:
        """Communication points t_k = k*h, k = 0..n_steps."""
        return np.arange(self.n_steps + 1) * self.plant_step

    def reference_signals(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x_ref, v_ref, a_ref at the given times. Steps and square edges carry no derivative (v_ref = a_ref = 0)."""
        ref = self.reference
        if ref["kind"] == "step":
            x_ref = np.full_like(times, float(ref["final"]))
        else:
            half = float(ref["period"]) / 2.0
            first, second = (ref["high"], ref["low"]) if ref.get("start_high", True) else (ref["low"], ref["high"])
            phase = np.floor(times / half + 1e-9).astype(np.int64) % 2
            x_ref = np.where(phase == 0, float(first), float(second))
        return x_ref, np.zeros_like(times), np.zeros_like(times)

    def load_signal(self, times: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """F_ext at the given times: 0, or the digging force while the reference is at its high level."""
        if self.load["kind"] == "none":
            return np.zeros_like(times)
        return np.where(x_ref == float(self.reference["high"]), float(self.load["force"]), 0.0)


def _number(table: dict, key: str, where: str, positive: bool = True) -> float:
    if key not in table:
        raise InputError(f"{where}: missing field '{key}'")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: field '{key}' = {value!r} is not a finite number")
    if positive and value <= 0:
        raise InputError(f"{where}: field '{key}' = {value!r} must be > 0")
    return float(value)


def _start_values(table: object, where: str) -> dict:
    if not isinstance(table, dict):
        raise InputError(f"{where}: must be a table of start values")
    for key, value in table.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{where}: field '{key}' = {value!r} is not a number")
    return dict(table)


def parse_scenario(path: Path) -> Scenario:
    """Parse and check one scenario file."""
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    head = raw.get("scenario")
    if not isinstance(head, dict):
        raise InputError(f"{path}: missing [scenario] table")
    where = f"{path} [scenario]"
    for key in ("name", "title", "source"):
        if not isinstance(head.get(key), str):
            raise InputError(f"{where}: missing text field '{key}'")
    duration = _number(head, "duration", where)
    plant_step = _number(head, "plant_step", where)
    period = _number(head, "controller_period", where)
    ratio = period / plant_step
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise InputError(f"{where}: controller_period = {period} is not an integer multiple of plant_step = {plant_step}")
    reference = raw.get("reference", {})
    kind = reference.get("kind")
    if kind == "step":
        _number(reference, "final", f"{path} [reference]", positive=False)
    elif kind == "square":
        for key in ("low", "high"):
            _number(reference, key, f"{path} [reference]", positive=False)
        _number(reference, "period", f"{path} [reference]")
    else:
        raise InputError(f"{path} [reference]: field 'kind' = {kind!r} must be 'step' or 'square'")
    load = raw.get("load", {"kind": "none"})
    if load.get("kind") == "cutting_stroke":
        if kind != "square":
            raise InputError(f"{path} [load]: kind 'cutting_stroke' needs a square reference")
        _number(load, "force", f"{path} [load]", positive=False)
    elif load.get("kind") != "none":
        raise InputError(f"{path} [load]: field 'kind' = {load.get('kind')!r} must be 'none' or 'cutting_stroke'")
    sweep = None
    if "sweep" in raw:
        s = raw["sweep"]
        params = s.get("parameters")
        if not (isinstance(params, list) and params and all(isinstance(p, str) for p in params)):
            raise InputError(f"{path} [sweep]: field 'parameters' must be a non-empty list of plant parameter names")
        variation = _number(s, "variation", f"{path} [sweep]")
        if variation >= 1:
            raise InputError(f"{path} [sweep]: field 'variation' = {variation} must be < 1")
        sweep = Sweep(runs=int(_number(s, "runs", f"{path} [sweep]")), seed=int(_number(s, "seed", f"{path} [sweep]",
                      positive=False)), variation=variation, parameters=tuple(params))
    return Scenario(
        name=head["name"], title=head["title"], source=head["source"], interpretation=head.get("interpretation", ""),
        path=path, duration=duration, plant_step=plant_step, controller_period=period, reference=reference,
        load=load, plant=_start_values(raw.get("plant", {}), f"{path} [plant]"),
        controller=_start_values(raw.get("controller", {}), f"{path} [controller]"), sweep=sweep,
    )


def available() -> list[str]:
    """Names of the scenario files shipped in harness/scenarios/."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A scenario by name (harness/scenarios/<name>.toml) or by path to a TOML file."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = SCENARIO_DIR / f"{name_or_path}.toml"
        if not path.is_file():
            raise InputError(f"unknown scenario '{name_or_path}'; available: {', '.join(available())}")
    return parse_scenario(path)
