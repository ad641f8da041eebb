"""Where the harness finds its files: the FMUs (dist/), the repository's reference data, and the paper's text.

One place resolves every path, so the harness works from any working directory:

* the FMUs: the folder given by `--dist DIR` (the CLI sets FSMC_DIST from it before loading anything that reads
  it), else the environment variable FSMC_DIST, else `dist/` of the checkout the package runs from;
* the paper's text (a Markdown transcription the user holds; never shipped): `--paper FILE`, else FSMC_PAPER.
"""
from __future__ import annotations

import os
from pathlib import Path

#: The package's own folder: its data folders (scenarios/, systems/, contracts/) live here.
PACKAGE = Path(__file__).resolve().parent
#: The checkout the package runs from (pip install -e . keeps it there).
ROOT = PACKAGE.parent
#: The paper scenarios, the systems (wiring files) and the interface contracts shipped with the package.
SCENARIOS_DIR = PACKAGE / "scenarios"
SYSTEMS_DIR = PACKAGE / "systems"
CONTRACTS_DIR = PACKAGE / "contracts"
#: Environment variable naming the folder with fsmc.fmu and hydraulic_axis.fmu.
DIST_ENV = "FSMC_DIST"
#: Environment variable naming the user's copy of the paper's text (for checking quotes).
PAPER_ENV = "FSMC_PAPER"
DEFAULT_DIST = ROOT / "dist"


def dist_dir() -> Path:
    """The FMU folder: $FSMC_DIST if set (relative paths taken from the working directory), else ROOT/dist."""
    value = os.environ.get(DIST_ENV, "").strip()
    return Path(value).expanduser().resolve() if value else DEFAULT_DIST


def paper_file(option: str | Path | None = None) -> Path | None:
    """The paper's text named by the option, else by $FSMC_PAPER, else None (quote checks are then skipped)."""
    value = str(option) if option else os.environ.get(PAPER_ENV, "").strip()
    return Path(value).expanduser().resolve() if value else None


#: The FMU folder as resolved when the harness was imported (the default of every `dist` argument).
DIST = dist_dir()
