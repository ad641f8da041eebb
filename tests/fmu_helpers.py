"""Small shared helper for the FMU tests: load an FMU of dist/ by name through fmpy, set and get by variable name,
and record every message the FMU logs.

    with FMUInstance("fsmc") as fmu:
        fmu.initialize({"fuzzy_mode": 2})
        fmu.set(x=0.1, x_ref=0.07)
        u = fmu.get("u")
        fmu.do_step(1e-3)
"""
from __future__ import annotations

import sys

import atexit
import ctypes
import functools
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.model_description import ModelDescription

ROOT = Path(__file__).resolve().parents[1]
DIST = ROOT / "dist"
BUILD = ROOT / ".build"  # the project's build output (harness.paths.build_dir of a checkout)
SRC = ROOT / "fmu_src"
DESIGNS = ROOT / "designs"


def _design_fmu_names() -> tuple[str, ...]:
    """NAME and NAME_plant for every design file in designs/ (its [design] name)."""
    import tomllib

    names = []
    for path in sorted(DESIGNS.glob("*.toml")):
        name = tomllib.loads(path.read_text(encoding="utf-8")).get("design", {}).get("name")
        if isinstance(name, str):
            names += [name, f"{name}_plant"]
    return tuple(names)


DESIGN_FMU_NAMES = _design_fmu_names()
FMU_NAMES = ("fsmc", "hydraulic_axis", "axis_sensors", "load_frequency_area")
ALL_FMU_NAMES = (*FMU_NAMES, *DESIGN_FMU_NAMES)

FMI2_OK, FMI2_WARNING, FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL = range(5)

_libc = ctypes.CDLL(None)
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.calloc.restype = ctypes.c_void_p
_libc.free.argtypes = [ctypes.c_void_p]
_libc.free.restype = None

_extract_lock = threading.Lock()


def fmu_path(name: str) -> Path:
    """Path of dist/<name>.fmu."""
    return DIST / f"{name}.fmu"


@functools.lru_cache(maxsize=None)
def model_description(name: str) -> ModelDescription:
    """The parsed modelDescription.xml of dist/<name>.fmu (cached)."""
    return read_model_description(str(fmu_path(name)))


def unzip_dir(name: str) -> str:
    """A folder holding dist/<name>.fmu extracted (once per process, removed at exit)."""
    with _extract_lock:
        return _unzip_dir_locked(name)


@functools.lru_cache(maxsize=None)
def _unzip_dir_locked(name: str) -> str:
    target = tempfile.mkdtemp(prefix=f"fmu_{name}_")
    atexit.register(shutil.rmtree, target, True)
    return extract(str(fmu_path(name)), unzipdir=target)


def start_values(name: str) -> dict[str, float]:
    """Start values of every parameter and input, from the FMU's modelDescription.xml."""
    return {v.name: (int(v.start) if v.type == "Integer" else float(v.start))
            for v in model_description(name).modelVariables if v.start is not None}


@dataclass(frozen=True)
class LogRecord:
    """One message the FMU passed to the logger callback."""

    instance: str
    status: int
    category: str
    message: str


class FMUInstance:
    """One FMI 2.0 Co-Simulation instance of dist/<name>.fmu, with named access and a recording logger."""

    def __init__(self, name: str, instance_name: str | None = None, logging_on: bool = False) -> None:
        self.name = name
        self.md = model_description(name)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[LogRecord] = []
        self.time = 0.0
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip_dir(name),
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=instance_name or name)
        # the ctypes callback objects must outlive the instance: keep them on self
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
        self._freed = False
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=logging_on)

    def _log(self, env: Any, instance: bytes | None, status: int, category: bytes | None,
             message: bytes | None) -> None:
        def text(raw: bytes | None) -> str:
            return raw.decode("utf-8", "replace") if raw is not None else ""
        self.messages.append(LogRecord(text(instance), int(status), text(category), text(message)))

    # ------------------------------------------------------------------------------------------ lifecycle

    def initialize(self, values: Mapping[str, float] | None = None, start_time: float = 0.0,
                   stop_time: float | None = None) -> "FMUInstance":
        """setupExperiment, enterInitializationMode, set the given start values, exitInitializationMode."""
        self.slave.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.slave.enterInitializationMode()
        if values:
            self.set(**values)
        self.slave.exitInitializationMode()
        self.time = start_time
        return self

    def do_step(self, h: float) -> None:
        """One fmi2DoStep of size h from the current time."""
        self.slave.doStep(self.time, h)
        self.time = self.time + h

    def free(self) -> None:
        """Free the instance (once)."""
        if not self._freed:
            self._freed = True
            self.slave.freeInstance()

    def __enter__(self) -> "FMUInstance":
        return self

    def __exit__(self, *exc: object) -> None:
        self.free()

    # ------------------------------------------------------------------------------------------ values

    def vr(self, name: str) -> int:
        """The value reference of a variable."""
        return self.variables[name].valueReference

    def set(self, **values: float) -> None:
        """Set variables by name (Real and Integer, in one call per type)."""
        reals = [(self.vr(n), float(v)) for n, v in values.items() if self.variables[n].type == "Real"]
        ints = [(self.vr(n), int(v)) for n, v in values.items() if self.variables[n].type == "Integer"]
        if reals:
            self.slave.setReal([r for r, _ in reals], [v for _, v in reals])
        if ints:
            self.slave.setInteger([r for r, _ in ints], [v for _, v in ints])

    def get(self, name: str) -> float:
        """One variable's value."""
        var = self.variables[name]
        if var.type == "Integer":
            return self.slave.getInteger([var.valueReference])[0]
        return self.slave.getReal([var.valueReference])[0]

    def get_many(self, names: Iterable[str]) -> list[float]:
        """Several Real variables' values, in one fmi2GetReal call."""
        return self.slave.getReal([self.vr(n) for n in names])

    def errors(self) -> list[LogRecord]:
        """Logged messages with status fmi2Error or worse."""
        return [m for m in self.messages if m.status >= FMI2_ERROR]


#: free_motion_fine (1.5 s at 10 us: 150,000 steps of the Python master) is run for FINE_SECONDS by the tests that
#: compare two runs of it step by step (bit for bit): every controller and law has reached the surface, slid and
#: settled by 0.71 s (settling times 0.59 s to 0.71 s, reaching 0.1 ms to 8 ms), so the shorter run still passes
#: through every phase of the step and ends in its steady state; the full 1.5 s run stays in validate.
FINE_SECONDS = 1.0


def shortened(scenario):
    """The scenario as the step-by-step comparisons run it: free_motion_fine cut to FINE_SECONDS, others as
    they are."""
    import dataclasses

    return dataclasses.replace(scenario, duration=FINE_SECONDS) if scenario.name == "free_motion_fine" else scenario


def load_packaging() -> "ModuleType":
    """fmu_src/loop_packaging.py (the SSP and container builders), loaded by path under its own module name."""
    import importlib.util
    from types import ModuleType  # noqa: F401

    if "fsmc_packaging" in sys.modules:
        return sys.modules["fsmc_packaging"]
    spec = importlib.util.spec_from_file_location("fsmc_packaging", ROOT / "fmu_src" / "loop_packaging.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["fsmc_packaging"] = module
    spec.loader.exec_module(module)
    return module

class Slave:
    """One FMI 2.0 co-simulation instance through fmpy's FMU2Slave, addressed by variable name."""

    def __init__(self, fmu: Path, instance_name: str) -> None:
        md = read_model_description(str(fmu))
        self.unzipdir = extract(str(fmu))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.variables = {v.name: v for v in md.modelVariables}
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)

    def set(self, **values: float) -> None:
        """Set variables by name (Integer variables are rounded to int)."""
        for name, value in values.items():
            variable = self.variables[name]
            if variable.type == "Integer":
                self.fmu.setInteger([variable.valueReference], [int(value)])
            else:
                self.fmu.setReal([variable.valueReference], [float(value)])

    def get(self, *names: str) -> list[float]:
        """Real variables by name."""
        return list(self.fmu.getReal([self.variables[n].valueReference for n in names]))

    def initialize(self) -> None:
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)
