"""The FMU builder for the harness: build_fmu.py of the project root, loaded by path.

build_fmu.py is the one implementation of the build (code generation, compilation, packaging). In a checkout it is
the checkout's own (`python build_fmu.py` runs it as a script); in an installed package it is the copy inside the
package's data tree (harness.paths.ROOT), next to the FMU sources it builds. `fsmc-harness build`, the on-demand
build of a checkout's missing FMUs and of the native batch runner all call it through `load()`.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from harness import paths
from harness.errors import HarnessError, InputError

MODULE_NAME = "build_fmu"


def load() -> ModuleType:
    """The build_fmu module of the project root (the one already imported, if any; else loaded by path)."""
    module = sys.modules.get(MODULE_NAME)
    if module is not None:
        return module
    if not paths.BUILDER.is_file():
        raise HarnessError(f"the FMU builder {paths.BUILDER} is missing (a broken checkout or installation)")
    spec = importlib.util.spec_from_file_location(MODULE_NAME, paths.BUILDER)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[MODULE_NAME] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(MODULE_NAME, None)
        raise
    return module


def compiler() -> list[str]:
    """The C compiler command; InputError (one line, exit 2) if there is none: building needs one."""
    builder = load()
    try:
        return builder.find_compiler()
    except builder.BuildError as exc:
        raise InputError(str(exc)) from None


def build(out: Path, designs: list[Path] | None = None) -> list[Path]:
    """Build into `out`: every FMU (the models, the shipped designs, the SSP, the container and the native runner)
    when designs is None, else the two FMUs (FMI 2.0 and 3.0) of each design file. The compiler is checked first
    (InputError without one, nothing written); a failed compilation is a HarnessError with the compiler's output."""
    builder = load()
    compiler()
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: not a folder")
    for design in designs or []:
        builder.design_models(design)  # every design file checked before anything is written
    try:
        if designs:
            return builder.build(out, paths.build_dir(), designs=designs, models=())
        return builder.build(out, paths.build_dir())
    except builder.ModelDefinitionError as exc:
        raise InputError(str(exc)) from None
    except builder.BuildError as exc:
        raise HarnessError(f"building the FMUs failed: {exc}") from None
