"""Packaging of fsmc-harness: the metadata is in pyproject.toml; this file only adds the project's data to the wheel.

An installed harness needs more than its Python code: the example designs and their scenarios, the reference data
and oracles, the FMU sources, templates and code generator, build_fmu.py, the native runner's and the benchmark's C
sources, and the prebuilt FMUs. They live at the project root of a checkout (designs/, reference_data/, fmu_src/,
native/, bench/, dist/), where harness/paths.py finds them. The wheel build (build_py below) copies that tree into
the package as harness/_data/, laid out as in the checkout, where harness/paths.py finds it when installed:

* the folders of DATA_TREES and the files of DATA_FILES, as they are;
* the prebuilt FMUs of dist/ (FMI 2.0 dist/*.fmu and FMI 3.0 dist/fmi3/*.fmu with whatever binaries they were
  built with: linux64, and win64 where MinGW-w64 was there; the SSP and the container FMU). dist/ must hold every
  FMU, none older than its sources; otherwise the build runs build_fmu.py (which needs a C compiler and the
  harness's dependencies: available with `pip install --no-build-isolation .`), and fails with one message if it
  cannot. FSMC_WHEEL_WITHOUT_FMUS=1 builds a wheel without FMUs (then `fsmc-harness build --out DIR` makes them);
* the native batch runner lib/batch_runner.so, compiled from native/batch_runner.c when a C compiler is there
  (otherwise the installed harness compiles it on first use into the user's cache folder).

The sdist carries the same tree plus dist/ when it is there (sdist below), so that a wheel built from it has the FMUs.
An editable install (`pip install -e .`) copies nothing: the package then runs from the checkout.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py as _build_py
from setuptools.command.sdist import sdist as _sdist

HERE = Path(__file__).resolve().parent
DATA_TREES = ("fmu_src", "native", "bench", "designs", "reference_data")
DATA_FILES = ("build_fmu.py",)
#: The models build_fmu.py builds besides the designs (build_fmu.MODELS), and the closed-loop products.
MODELS = ("fsmc", "hydraulic_axis", "axis_sensors", "load_frequency_area")
LOOP_PRODUCTS = ("excavator_axis.ssp", "fsmc_axis_loop.fmu")
IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo")
NO_FMUS_ENV = "FSMC_WHEEL_WITHOUT_FMUS"


class PackagingError(RuntimeError):
    """The wheel cannot be built as asked; the message says why and what to do."""


def expected_fmus(root: Path, dist: Path | None = None) -> list[Path]:
    """Every product `python build_fmu.py` writes into dist/ (default root/dist): each model's and design's FMU in
    both FMI versions, the SSP and the container."""
    names = list(MODELS)
    for design in sorted((root / "designs").glob("*.toml")):
        name = tomllib.loads(design.read_text(encoding="utf-8"))["design"]["name"]
        names += [name, f"{name}_plant"]
    dist = root / "dist" if dist is None else dist
    return ([dist / f"{n}.fmu" for n in names] + [dist / "fmi3" / f"{n}.fmu" for n in names]
            + [dist / p for p in LOOP_PRODUCTS])


def sources(root: Path) -> list[Path]:
    """The files the FMUs are built from (as tests/conftest.py counts them)."""
    trees = [(root / "fmu_src").rglob("*"), (root / "designs").glob("*.toml"), (root / "harness" / "design").glob("*.py")]
    return [p for tree in trees for p in tree if p.is_file() and "__pycache__" not in p.parts] + [root / "build_fmu.py"]


def fmus_ready(root: Path, dist: Path | None = None) -> str:
    """'' if dist (default root/dist) holds every FMU and none is older than its sources, else what is wrong."""
    dist = root / "dist" if dist is None else dist
    expected = expected_fmus(root, dist)
    missing = [p for p in expected if not p.is_file()]
    if missing:
        return f"dist/{missing[0].relative_to(dist)} is missing"
    newest = max(p.stat().st_mtime for p in sources(root))
    stale = [p for p in expected if p.stat().st_mtime < newest]
    return f"dist/{stale[0].relative_to(dist)} is older than its sources" if stale else ""


def load_builder(root: Path):
    """build_fmu.py of the tree, loaded by path (at import it needs only the standard library)."""
    spec = importlib.util.spec_from_file_location("build_fmu", root / "build_fmu.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("build_fmu", module)
    spec.loader.exec_module(module)
    return module


def stage_fmus(root: Path, target: Path) -> None:
    """Copy the prebuilt FMUs into target (the package's _data/dist), building them first if dist/ is not ready."""
    if os.environ.get(NO_FMUS_ENV, "").strip() == "1":
        return
    problem = fmus_ready(root)
    with tempfile.TemporaryDirectory(prefix="fsmc-wheel-") as work:
        dist = root / "dist"
        if problem:  # build them here, into a scratch folder (the tree's own dist/ is left as it is)
            dist = Path(work) / "dist"
            result = subprocess.run([sys.executable, str(root / "build_fmu.py"), "--dist", str(dist),
                                     "--build-dir", str(Path(work) / "build")], capture_output=True, text=True,
                                    cwd=root)
            if result.returncode != 0 or fmus_ready(root, dist):
                reason = (result.stderr.strip().splitlines() or ["build_fmu.py failed"])[-1]
                raise PackagingError(f"the wheel ships the prebuilt FMUs, but {problem} and building them here "
                                     f"failed ({reason}). Run `make build` (or `python build_fmu.py`) in the "
                                     f"checkout first, or set {NO_FMUS_ENV}=1 for a wheel without FMUs")
        for path in expected_fmus(root, dist):
            destination = target / path.relative_to(dist)
            destination.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, destination)


def stage_runner(root: Path, target: Path) -> None:
    """Compile the native batch runner into target/lib/batch_runner.so if a C compiler is there (else skip)."""
    builder = load_builder(root)
    try:
        builder.build_runner(builder.find_compiler(), target / "lib" / "batch_runner.so")
    except builder.BuildError:
        return


def stage(root: Path, target: Path) -> None:
    """Write the project's data tree into target (harness/_data of the wheel's build folder)."""
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    for tree in DATA_TREES:
        shutil.copytree(root / tree, target / tree, ignore=IGNORE)
    for name in DATA_FILES:
        shutil.copy2(root / name, target / name)
    stage_fmus(root, target / "dist")
    stage_runner(root, target)


class build_py(_build_py):
    """build_py that also stages the project's data tree as harness/_data (not for an editable install)."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        try:
            stage(HERE, Path(self.build_lib) / "harness" / "_data")
        except PackagingError as exc:
            raise SystemExit(f"error: {exc}") from None


class sdist(_sdist):
    """sdist that also carries the prebuilt FMUs of dist/ when they are there (a wheel built from it needs them)."""

    def make_release_tree(self, base_dir: str, files: list[str]) -> None:
        super().make_release_tree(base_dir, files)
        if not fmus_ready(HERE):
            for path in expected_fmus(HERE):
                destination = Path(base_dir) / path.relative_to(HERE)
                destination.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, destination)


setup(cmdclass={"build_py": build_py, "sdist": sdist})
