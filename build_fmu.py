#!/usr/bin/env python3
"""Build the project's FMI 2.0 Co-Simulation FMUs into dist/.

For each model folder under fmu_src/ (fsmc, hydraulic_axis): generate modelDescription.xml and model_vars.h from
model.toml, compile the shared glue (fmu_src/common) and the model's physics into binaries/linux64/<id>.so, and
zip both together with sources/ (so that `fmpy compile` can rebuild the FMU elsewhere) into dist/<id>.fmu.

    python build_fmu.py                 # both FMUs into dist/
    python build_fmu.py --sanitize      # ASan + UBSan instrumented libraries into build/sanitize/ (tests only)
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent
SRC = ROOT / "fmu_src"


def _load_codegen():
    """fmu_src/codegen.py, loaded by path (fmu_src/ is not put on sys.path, so nothing there shadows a package)."""
    spec = importlib.util.spec_from_file_location("fmu_codegen", SRC / "codegen.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


_codegen = sys.modules.get("fmu_codegen") or _load_codegen()
ModelDefinitionError = _codegen.ModelDefinitionError
load_model, model_guid = _codegen.load_model, _codegen.model_guid
render_c_header, render_model_description = _codegen.render_c_header, _codegen.render_model_description

MODELS = ("fsmc", "hydraulic_axis")
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
SANITIZE_FLAGS = ["-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
SDK_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")


class BuildError(RuntimeError):
    """A build step failed; the message says which and why."""


def find_compiler() -> list[str]:
    """The C compiler command: $CC if set, else the first of cc, gcc, clang on PATH."""
    if os.environ.get("CC"):
        command = shlex.split(os.environ["CC"])
        if shutil.which(command[0]):
            return command
        raise BuildError(f"the compiler named by CC={os.environ['CC']!r} was not found on PATH")
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return [name]
    raise BuildError("no C compiler found (looked for $CC, cc, gcc, clang): install one, e.g. `apt-get install gcc`")


def generate(model_name: str, gen_dir: Path) -> tuple[str, list[Path]]:
    """Write modelDescription.xml and model_vars.h for one model; return its identifier and its source files."""
    model = load_model(SRC / model_name / "model.toml")
    guid = model_guid(model)
    gen_dir.mkdir(parents=True, exist_ok=True)
    (gen_dir / "modelDescription.xml").write_text(render_model_description(model, guid), encoding="utf-8")
    (gen_dir / "model_vars.h").write_text(render_c_header(model, guid), encoding="utf-8")
    sources = [SRC / "common" / "fmu_glue.c", SRC / "common" / "fmu_glue.h", SRC / model_name / "model.c",
               gen_dir / "model_vars.h", *[SRC / "include" / h for h in SDK_HEADERS]]
    return model.identifier, sources


def compile_library(compiler: list[str], sources: list[Path], output: Path, extra_flags: list[str]) -> None:
    """Compile the C sources of one FMU into a shared library that needs nothing beyond libc and libm."""
    output.parent.mkdir(parents=True, exist_ok=True)
    include_dirs = sorted({str(p.parent) for p in sources})
    c_files = [str(p) for p in sources if p.suffix == ".c"]
    command = [*compiler, *CFLAGS, *extra_flags, "-shared", *[f"-I{d}" for d in include_dirs], *c_files,
               "-o", str(output), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"compiling {output.name} failed:\n$ {' '.join(command)}\n{result.stdout}{result.stderr}")


def package(identifier: str, gen_dir: Path, sources: list[Path], library: Path, fmu_path: Path) -> None:
    """Zip modelDescription.xml, sources/ and binaries/linux64/ into fmu_path, atomically."""
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp_name = tempfile.mkstemp(prefix=f".{identifier}.", suffix=".fmu.tmp", dir=fmu_path.parent)
    os.close(handle)
    try:
        with zipfile.ZipFile(tmp_name, "w", zipfile.ZIP_DEFLATED) as fmu:
            fmu.write(gen_dir / "modelDescription.xml", "modelDescription.xml")
            for src in sources:
                fmu.write(src, f"sources/{src.name}")
            fmu.write(library, f"binaries/linux64/{identifier}.so")
        os.chmod(tmp_name, 0o644)
        os.replace(tmp_name, fmu_path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def build(dist: Path, build_dir: Path, sanitize: bool = False) -> list[Path]:
    """Build every model; return the FMU paths (or, with sanitize, the instrumented library paths)."""
    compiler = find_compiler()
    products = []
    for model_name in MODELS:
        gen_dir = build_dir / "gen" / model_name
        identifier, sources = generate(model_name, gen_dir)
        if sanitize:
            library = build_dir / "sanitize" / f"{identifier}.so"
            compile_library(compiler, sources, library, SANITIZE_FLAGS)
            products.append(library)
            continue
        library = build_dir / "lib" / f"{identifier}.so"
        compile_library(compiler, sources, library, [])
        fmu_path = dist / f"{identifier}.fmu"
        package(identifier, gen_dir, sources, library, fmu_path)
        products.append(fmu_path)
    if not sanitize:  # the closed loop as SSP and container FMU; loaded by path
        loop = __import__("runpy").run_path(str(SRC / "loop_packaging.py"))
        products += [loop["build_ssp"](dist), loop["build_container"](dist)]
    return products


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dist", type=Path, default=ROOT / "dist", help="output folder for the FMUs")
    parser.add_argument("--build-dir", type=Path, default=ROOT / "build", help="folder for intermediate files")
    parser.add_argument("--sanitize", action="store_true", help="build ASan/UBSan libraries for the C tests instead")
    args = parser.parse_args(argv)
    try:
        products = build(args.dist, args.build_dir, sanitize=args.sanitize)
    except (BuildError, ModelDefinitionError) as exc:
        print(f"build_fmu.py: error: {exc}", file=sys.stderr)
        return 2
    for product in products:
        print(f"built {product.relative_to(ROOT) if product.is_relative_to(ROOT) else product}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
