"""Where the harness finds its files: the project's data, the FMUs (dist/), the build output and the paper's text.

One place resolves every path, so the harness works from any working directory, in a checkout and installed:

* the project's data (designs/, reference_data/, fmu_src/, native/, bench/, build_fmu.py): in a checkout (the
  package's parent holds fmu_src/codegen.py, e.g. `pip install -e .`), the checkout itself; in an installed package
  (`pip install .` or the wheel), the copy of the same tree the wheel build put inside the package, harness/_data/
  (setup.py: build_py stages it). ROOT names that root in either mode, so ROOT / "designs" is the example designs;
* the package's own data: harness/scenarios/, harness/systems/, harness/contracts/ (package data in both modes);
* the FMUs: the folder given by `--dist DIR` (the CLI sets FSMC_DIST from it before loading anything that reads
  it), else the environment variable FSMC_DIST, else ROOT/dist (installed: the prebuilt FMUs the wheel ships);
* the build output (generated sources, libraries, the native batch runner): $FSMC_BUILD_DIR, else .build/ of the
  checkout (never build/, which is setuptools' own), else, installed, the user's cache folder;
* the paper's text (a Markdown transcription the user holds; never shipped): `--paper FILE`, else FSMC_PAPER;
* a file a user names (a scenario, design, wiring file): `input_file` takes a path, or the name of a shipped one.
"""
from __future__ import annotations

import os
from pathlib import Path

from harness.errors import InputError

#: The package's own folder: its data folders (scenarios/, systems/, contracts/) live here.
PACKAGE = Path(__file__).resolve().parent
#: The folder inside an installed package holding the project's data tree (a copy of the checkout's folders).
DATA_NAME = "_data"
#: A file that only the project's root has: its presence next to the package means "a checkout".
MARKER = Path("fmu_src") / "codegen.py"


def locate_root(package: Path = PACKAGE) -> tuple[Path, bool]:
    """(the project root, whether it is an installed package's data copy) for a package folder: its parent when
    that holds fmu_src/codegen.py (a checkout), else package/_data when that holds it (installed), else the
    parent (a checkout missing files: the commands then name what is missing)."""
    if (package.parent / MARKER).is_file():
        return package.parent, False
    if (package / DATA_NAME / MARKER).is_file():
        return package / DATA_NAME, True
    return package.parent, False


#: The project root (the checkout, or the installed package's data copy) and which of the two it is.
ROOT, INSTALLED = locate_root()
#: The paper scenarios, the systems (wiring files) and the interface contracts shipped with the package.
SCENARIOS_DIR = PACKAGE / "scenarios"
SYSTEMS_DIR = PACKAGE / "systems"
CONTRACTS_DIR = PACKAGE / "contracts"
#: The example design files (Section II) and their scenarios.
DESIGNS_DIR = ROOT / "designs"
DESIGN_SCENARIOS_DIR = DESIGNS_DIR / "scenarios"
#: The reference data: paper values, claims, parameter sets, the oracles and their traces.
REFERENCE_DIR = ROOT / "reference_data"
PARAMETER_SETS_FILE = REFERENCE_DIR / "parameter_sets.toml"
#: The FMU sources, templates and code generator; the native batch runner's source; the builder.
FMU_SRC = ROOT / "fmu_src"
NATIVE_DIR = ROOT / "native"
BUILDER = ROOT / "build_fmu.py"
#: The documentation (a checkout only: the wheel does not ship docs/).
DOCS_DIR = ROOT / "docs"
#: Environment variable naming the folder with fsmc.fmu and hydraulic_axis.fmu.
DIST_ENV = "FSMC_DIST"
#: Environment variable naming the user's copy of the paper's text (for checking quotes).
PAPER_ENV = "FSMC_PAPER"
#: Environment variable naming the folder for the build output.
BUILD_ENV = "FSMC_BUILD_DIR"
DEFAULT_DIST = ROOT / "dist"
#: The runner library inside the installed package (the wheel build compiles it when it can).
SHIPPED_RUNNER = ROOT / "lib" / "batch_runner.so"


def dist_dir() -> Path:
    """The FMU folder: $FSMC_DIST if set (relative paths taken from the working directory), else ROOT/dist."""
    value = os.environ.get(DIST_ENV, "").strip()
    return Path(value).expanduser().resolve() if value else DEFAULT_DIST


def build_dir() -> Path:
    """The folder for the build output: $FSMC_BUILD_DIR, else ROOT/.build in a checkout, else (installed) the
    user's cache folder ($XDG_CACHE_HOME or ~/.cache)/fsmc-harness."""
    value = os.environ.get(BUILD_ENV, "").strip()
    if value:
        return Path(value).expanduser().resolve()
    if not INSTALLED:
        return ROOT / ".build"
    cache = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(cache).expanduser() if cache else Path.home() / ".cache") / "fsmc-harness"


def runner_library() -> Path:
    """The native batch runner's library: the one the installed package ships if it has one, else
    build_dir()/lib/batch_runner.so (built on first use)."""
    if INSTALLED and SHIPPED_RUNNER.is_file() and not os.environ.get(BUILD_ENV, "").strip():
        return SHIPPED_RUNNER
    return build_dir() / "lib" / "batch_runner.so"


def paper_file(option: str | Path | None = None) -> Path | None:
    """The paper's text named by the option, else by $FSMC_PAPER, else None (quote checks are then skipped)."""
    value = str(option) if option else os.environ.get(PAPER_ENV, "").strip()
    return Path(value).expanduser().resolve() if value else None


def is_path(value: str | Path) -> bool:
    """Whether a value a user gave names a file by path rather than a shipped file by name: a Path, or a string
    with a folder separator, a leading '~' or '.', or ending in .toml."""
    if isinstance(value, Path):
        return True
    text = str(value)
    return "/" in text or "\\" in text or text.startswith(("~", ".")) or text.endswith(".toml")


def shipped_names(folder: Path) -> list[str]:
    """The names of the TOML files shipped in a folder (their stems), sorted."""
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def input_file(value: str | Path, shipped: Path, kind: str, base: Path | None = None, where: str = "") -> Path:
    """The file a user names: a path (relative to `base`, the folder of the file that names it, else to the
    working directory; '~' expanded), or the name of a file shipped in `shipped` (shipped/<name>.toml). InputError
    (one line: `where` first, then what is wrong) if a path names no readable file or a name no shipped file."""
    prefix = f"{where}: " if where else ""
    if not is_path(value):
        path = shipped / f"{value}.toml"
        if not path.is_file():
            known = ", ".join(shipped_names(shipped)) or "none"
            raise InputError(f"{prefix}unknown {kind} '{value}' (not a path, and not a shipped {kind}; shipped: "
                             f"{known})")
        return path
    path = Path(value).expanduser()
    if not path.is_absolute() and base is not None:
        path = base / path
    if not path.exists():
        raise InputError(f"{prefix}{kind} file {value}: no such file" + (f" (looked in {base})" if base else ""))
    if not path.is_file():
        raise InputError(f"{prefix}{kind} file {value}: not a file")
    if not os.access(path, os.R_OK):
        raise InputError(f"{prefix}{kind} file {value}: cannot be read (permission denied)")
    return path.resolve()


#: The FMU folder as resolved when the harness was imported (the default of every `dist` argument).
DIST = dist_dir()
