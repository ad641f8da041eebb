"""Loading one FMU with fmpy and talking to it by variable name.

A thin layer over fmpy's read_model_description / extract / FMU2Slave (FMI 2.0) or FMU3Slave (FMI 3.0, chosen
from the FMU's fmiVersion): it records the FMU's log messages, turns failed FMI calls into FmuCallError carrying
those messages, sets start values by name with type and range checks done by the FMU itself, and hands the master
loop lean ctypes entry points (no argument conversion) with the FMI 2.0 signatures for both versions.

Variables are named as in FMI 2.0 for both versions: an element of an FMI 3.0 array variable by its FMI 2.0 name
(`x[2]`, `A[1,3]`), mapped to the array and the element's offset by harness.simulation.fmi3_elements, which also turns
element-addressed gets and sets into whole-array FMI 3.0 calls.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import zipfile
import zlib
from collections.abc import Callable, Mapping
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.model_description import ModelDescription
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave
import fmpy

from harness.errors import FmuCallError, InputError
from harness.simulation.fmi3_elements import ArrayAccess, element_table, has_arrays

#: Environment variable that selects the FMI version of the FMUs the harness loads: "2" (default) or "3". Set by the
#: CLI's --fmi option; an environment variable so that the sweep's worker processes inherit the choice.
FMI_VERSION_ENV = "HARNESS_FMI_VERSION"

STATUS_LABELS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: FMI status codes at or above this value are failures (fmi2Discard, fmi2Error, fmi2Fatal).
FIRST_FAILING_STATUS = 2


#: FMI 3.0 function -> (its FMI 2.0 equivalent used by the master loop, argument adapter); see Fmu.fast.
FMI3_FAST = {"fmi2GetReal": "fmi3GetFloat64", "fmi2SetReal": "fmi3SetFloat64", "fmi2DoStep": "fmi3DoStep"}


def use_fmi_version(version: int) -> None:
    """Make every Fmu opened from now on (in this process and in the processes it starts) load the FMI 3.0 twin
    dist/fmi3/<name>.fmu of a requested dist/<name>.fmu (version 3), or the FMU as named (version 2)."""
    if version not in (2, 3):
        raise InputError(f"FMI version {version} is not 2 or 3")
    os.environ[FMI_VERSION_ENV] = str(version)


def twin_path(path: Path, version: int) -> Path:
    """The file of a dist/<name>.fmu for an FMI version: the file itself (2) or its twin dist/fmi3/<name>.fmu (3)."""
    path = Path(path)
    return path.parent / "fmi3" / path.name if version == 3 else path


def versioned_path(path: Path) -> Path:
    """The FMU file to load for a requested dist/<name>.fmu under the FMI version chosen by use_fmi_version."""
    return twin_path(path, 3 if os.environ.get(FMI_VERSION_ENV) == "3" else 2)


def _one_line(text: str) -> str:
    """Collapse a message onto one line."""
    return " ".join(text.split())


def read_fmu_description(path: Path) -> ModelDescription:
    """fmpy's model description of an FMI 2.0 Co-Simulation FMU, after checking that the file is one: a readable
    zip archive with a parseable modelDescription.xml, a Co-Simulation interface, and the binary of its
    modelIdentifier for this platform. Any problem is one InputError line naming the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"FMU not found: {path} (build it with `python build_fmu.py`, or name its folder with "
                         "--dist DIR or FSMC_DIST)")
    if not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not an FMU: not a zip archive")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            broken = archive.testzip()
    except (OSError, zipfile.BadZipFile, EOFError, zlib.error, NotImplementedError) as exc:
        raise InputError(f"{path}: not a readable FMU: corrupt or truncated zip archive ({exc})") from None
    if broken is not None:
        raise InputError(f"{path}: not a readable FMU: {broken} in the archive is corrupt (CRC mismatch)")
    if "modelDescription.xml" not in names:
        raise InputError(f"{path}: not an FMU: the archive has no modelDescription.xml")
    try:
        description = read_model_description(str(path))
    except Exception as exc:  # lxml and fmpy raise exceptions of their own types
        raise InputError(f"{path}: modelDescription.xml is not a valid FMI model description: "
                         f"{_one_line(str(exc))}") from None
    if description.fmiVersion not in ("2.0", "3.0"):
        raise InputError(f"{path}: FMI version {description.fmiVersion} is not supported (FMI 2.0 and 3.0 only)")
    if description.coSimulation is None:
        raise InputError(f"{path}: not a Co-Simulation FMU (no <CoSimulation> in modelDescription.xml)")
    identifier = description.coSimulation.modelIdentifier
    platform = fmpy.platform if description.fmiVersion == "2.0" else fmpy.platform_tuple
    binary = f"binaries/{platform}/{identifier}{fmpy.sharedLibraryExtension}"
    if binary not in names:
        present = sorted(n for n in names if n.startswith("binaries/") and not n.endswith("/"))
        raise InputError(f"{path}: no binary for this platform: modelIdentifier '{identifier}' needs {binary}; the "
                         f"archive holds {', '.join(present) or 'no binaries'}")
    return description


class Fmu:
    """One instantiated FMI 2.0 or FMI 3.0 Co-Simulation FMU, addressed by variable name."""

    def __init__(self, path: Path, instance_name: str, versioned: bool = True) -> None:
        """Load `path` (versioned: the twin of the FMI version chosen by use_fmi_version; else the file as named)."""
        path = versioned_path(path) if versioned else Path(path)
        self.path = Path(path)
        self.model_description = read_fmu_description(self.path)
        self.identifier = self.model_description.coSimulation.modelIdentifier
        self.messages: list[str] = []
        self.fmi_version = 3 if self.model_description.fmiVersion.startswith("3") else 2
        table = element_table(self.model_description, self.path.name)
        #: FMI 2.0 name -> the variable (an FMI 3.0 array element: its array variable)
        self.variables = {name: e.variable for name, e in table.items()}
        self._keys = {name: e.key for name, e in table.items()}
        #: element-addressed access of an FMI 3.0 FMU with array variables; None otherwise (one value per reference)
        self._arrays = ArrayAccess(table) if self.fmi_version == 3 and has_arrays(table) else None
        try:
            self._unzip_dir = extract(str(path))
        except (OSError, zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, zlib.error) as exc:
            raise InputError(f"{self.path}: not a readable FMU: the archive cannot be extracted ({exc})") from None
        slave_type = FMU3Slave if self.fmi_version == 3 else FMU2Slave
        try:
            self.slave = slave_type(guid=self.model_description.guid, unzipDirectory=self._unzip_dir,
                                    modelIdentifier=self.identifier, instanceName=instance_name)
        except Exception as exc:  # fmpy raises plain Exception when the library cannot be loaded
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            raise InputError(f"{self.path}: the binary for {fmpy.platform} cannot be loaded: "
                             f"{_one_line(str(exc))}") from None
        try:
            if self.fmi_version == 3:
                self.slave.instantiate(logMessage=self._log3)
                # FMU2Slave's names for the scalar Real accessors, so that code written against it runs unchanged
                self.slave.setReal, self.slave.getReal = self.slave.setFloat64, self.slave.getFloat64
            else:
                self._callbacks = fmi2CallbackFunctions()
                self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
                self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
                self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
                self.slave.instantiate(callbacks=self._callbacks)
        except Exception:
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            reason = self.messages[-1] if self.messages else "the FMU logged nothing"
            raise InputError(f"{self.path}: fmi{self.fmi_version}Instantiate refused the FMU (GUID "
                             f"{self.model_description.guid}): {_one_line(reason)}") from None

    def _log(self, env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        self.messages.append(f"[{label}] {message.decode('utf-8', 'replace')}")

    def _log3(self, env: object, status: int, category: bytes, message: bytes) -> None:
        self._log(env, b"", status, category, message)

    def call(self, method: str, *args: object, **kwargs: object) -> object:
        """Call an FMU2Slave method; on failure raise FmuCallError with the FMU's recent log lines."""
        try:
            return getattr(self.slave, method)(*args, **kwargs)
        except FMICallException as exc:
            raise self.error(str(exc)) from None
        except Exception as exc:  # fmpy raises plain Exception for a failed instantiate
            raise self.error(f"{method} failed: {exc}") from None

    def error(self, what: str) -> FmuCallError:
        """An FmuCallError for this FMU, carrying the last log lines."""
        log = "\n  ".join(self.messages[-5:]) or "(the FMU logged nothing)"
        return FmuCallError(f"{self.path.name}: {what}\n  {log}")

    def vr(self, name: str) -> int:
        """The reference of a variable by FMI 2.0 name, as fast()'s entry points take it: its value reference; for
        an element of an FMI 3.0 array, the array's value reference + the element's row-major offset (the FMI 2.0
        value reference of the element). InputError naming the unknown variable."""
        if name not in self._keys:
            known = ", ".join(sorted(self._keys))
            raise InputError(f"unknown variable '{name}' of {self.path.name}; known variables: {known}")
        return self._keys[name]

    def set_values(self, values: Mapping[str, float | int]) -> None:
        """Set variables by name (Real or Integer as declared), one at a time in the given order; the FMU checks
        causality, ranges and finiteness. An element of an FMI 3.0 array is set by writing its whole array: the
        other elements keep the values last written (read-modify-write, see harness.simulation.fmi3_elements)."""
        for name, value in values.items():
            self.vr(name)
            var = self.variables[name]
            integer = var.type in ("Integer", "Int32")
            try:
                if integer and float(value) != int(value):
                    raise ValueError("not an integer")
                number = int(value) if integer else float(value)
            except (TypeError, ValueError) as exc:
                raise InputError(f"{self.path.name}: {name} = {value!r} is not a valid {var.type}: {exc}") from None
            if self.fmi_version == 3:
                setter = self.slave.setInt32 if integer else self.slave.setFloat64
            else:
                setter = self.slave.setInteger if integer else self.slave.setReal
            vr, numbers = (self._arrays.whole(name, number) if self._arrays is not None
                           else (var.valueReference, [number]))
            try:
                setter([vr], numbers)
            except FMICallException:
                raise InputError(f"{self.path.name} rejected {name} = {value!r}: "
                                 f"{self.messages[-1] if self.messages else 'no message'}") from None
            if self._arrays is not None:
                self._arrays.written(vr, numbers)

    def get_values(self, names: list[str]) -> list[float]:
        """The current values of Real variables by name (FmuCallError if the FMU refuses)."""
        keys = (ctypes.c_uint * len(names))(*[self.vr(n) for n in names])
        values = (ctypes.c_double * len(names))()
        if self.fast("fmi2GetReal")(self.handle, keys, ctypes.c_size_t(len(names)), values) >= FIRST_FAILING_STATUS:
            raise self.error(f"getting {', '.join(names)} failed")
        return list(values)

    def start_value(self, name: str) -> float:
        """The start value declared in the model description (of an array element: its own)."""
        self.vr(name)
        if self._arrays is not None:
            return self._arrays.start_value(name)
        return float(self.variables[name].start)

    def initialize(self, start_values: Mapping[str, float | int], start_time: float = 0.0) -> None:
        """Reset-free start of a run: set start values, then enter and exit initialization mode."""
        self.set_values(start_values)
        if self.fmi_version == 3:
            steps = [("enterInitializationMode", {"startTime": start_time}), ("exitInitializationMode", {})]
        else:
            self.call("setupExperiment", startTime=start_time)
            steps = [("enterInitializationMode", {}), ("exitInitializationMode", {})]
        for method, kwargs in steps:
            try:
                getattr(self.slave, method)(**kwargs)
            except Exception:  # the start values are inconsistent (e.g. x0 outside the stroke): bad input
                called = f"fmi{self.fmi_version}{method[0].upper()}{method[1:]}"
                reason = self.messages[-1] if self.messages else f"{called} failed"
                raise InputError(f"{self.path.name} rejected its start values: {_one_line(reason)}") from None

    def reset(self) -> None:
        """fmi2Reset: back to the instantiated state with the default start values."""
        self.messages.clear()
        self.call("reset")
        if self._arrays is not None:
            self._arrays.reset()

    def fast(self, function: str) -> Callable[..., int]:
        """A fresh entry point without argument conversions (about 3x cheaper per call than fmpy's): every argument
        must be a ctypes object of the C type (c_void_p handle, arrays, c_size_t, c_double, c_int).
        function is an FMI 2.0 name; on an FMI 3.0 FMU the FMI 3.0 equivalent is called with the FMI 2.0 arguments:
        fmi2GetReal/fmi2SetReal(c, vr, n, values) -> fmi3GetFloat64/fmi3SetFloat64(c, vr, n, values, n) (scalars;
        with array variables, vr holds the element references of vr() and the call reads or writes the whole
        arrays they touch, harness.simulation.fmi3_elements.ArrayAccess),
        fmi2DoStep(c, t, h, flag) -> fmi3DoStep(c, t, h, flag, &eventHandlingNeeded, &terminateSimulation,
        &earlyReturn, &lastSuccessfulTime), whose outputs this FMU always sets to false, false, false, t + h."""
        if self.fmi_version == 2:
            entry = self.slave.dll[function]
            entry.restype = ctypes.c_int
            entry.argtypes = None
            return entry
        if function not in FMI3_FAST:
            raise ValueError(f"no FMI 3.0 equivalent of {function} here; known: {', '.join(FMI3_FAST)}")
        entry = self.slave.dll[FMI3_FAST[function]]
        entry.restype = ctypes.c_int
        entry.argtypes = None
        if self._arrays is not None and function in ("fmi2GetReal", "fmi2SetReal"):
            translate = self._arrays.fast_get if function == "fmi2GetReal" else self._arrays.fast_set
            return translate(entry)
        if function == "fmi2DoStep":
            flags = [ctypes.c_bool() for _ in range(3)]
            last = ctypes.c_double()
            out = (*map(ctypes.byref, flags), ctypes.byref(last))
            return lambda c, t, h, no_rewind: entry(c, t, h, ctypes.c_bool(no_rewind.value), *out)
        return lambda c, vr, n, values: entry(c, vr, n, values, n)

    @property
    def component(self) -> ctypes.c_void_p:
        """The fmi2Component handle."""
        return self.slave.component

    @property
    def handle(self) -> ctypes.c_void_p:
        """The fmi2Component as a ctypes object, for the entry points of fast()."""
        return ctypes.c_void_p(self.slave.component)

    def close(self) -> None:
        """Free the instance and delete the extracted files."""
        try:
            self.slave.freeInstance()
        finally:
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
