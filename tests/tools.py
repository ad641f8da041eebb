"""What a test needs from the machine, in one place: a tool on PATH, an importable package, a runtime, the paper's
text.

A missing need skips the test with its reason on a developer's machine and fails it under CI (the environment
variable CI is "true", as .ci/run runs): there, tests/c/install_tools.sh, requirements.txt and FSMC_PAPER must have
provided it, and a skip would hide that they did not.

    from tools import missing, require_tool, require_module, require_paper

    cmake = require_tool("cmake", "fmpy.build.build_platform_binary runs it")   # its path
    distributed = require_module("distributed", "the dask cluster of the batch tests")
    paper = require_paper()                                                     # Path of $FSMC_PAPER
    if not runtimes_found:
        missing("gcc's ASan/UBSan runtimes are not installed")
"""
from __future__ import annotations

import importlib
import os
import shutil
from pathlib import Path
from types import ModuleType
from typing import NoReturn

import pytest

from harness.paths import paper_file


def in_ci() -> bool:
    """True when the environment variable CI is "true" (also "1" or "yes", any case), as under .ci/run."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


def missing(reason: str) -> NoReturn:
    """A needed tool, package or file is missing: pytest.fail under CI, pytest.skip elsewhere, with the reason.

    Callable in a test, in a fixture and at module level (a module-level call under CI is a collection error)."""
    if in_ci():
        pytest.fail(f"CI=true and a needed tool, package or file is missing: {reason}", pytrace=False)
    pytest.skip(reason, allow_module_level=True)


def require_tool(name: str, reason: str) -> str:
    """The path of the program `name` on PATH; if there is none, missing() with what it is needed for."""
    path = shutil.which(name)
    if path is None:
        missing(f"{name} is not on PATH: {reason}")
    return path


def require_module(name: str, reason: str) -> ModuleType:
    """The Python module `name` imported; if it cannot be, missing() with the import error and what it is for."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        missing(f"the Python package {name} cannot be imported ({exc}): {reason}")


NO_PAPER = "no paper text: set FSMC_PAPER to a copy of the paper's text to check the quotes (.ci/run does)"


def require_paper() -> Path:
    """The user's copy of the paper's text ($FSMC_PAPER); missing() without one (the project does not ship it).

    FSMC_PAPER naming no file is the user's mistake, not a missing need: the test fails, also off CI."""
    paper = paper_file()
    if paper is None:
        missing(NO_PAPER)
    if not paper.is_file():
        pytest.fail(f"FSMC_PAPER={paper}: no such file", pytrace=False)
    return paper


def bash_block_commands(text: str) -> list[str]:
    """The command lines of the ```bash blocks of a Markdown text, in order (blank lines left out)."""
    import re

    blocks = re.findall(r"^```bash\n(.*?)^```", text, re.S | re.M)
    return [line.strip() for block in blocks for line in block.splitlines() if line.strip()]
