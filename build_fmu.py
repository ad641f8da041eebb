#!/usr/bin/env python3
"""Build the project's Co-Simulation FMUs into dist/: FMI 2.0 (dist/<id>.fmu) and FMI 3.0 (dist/fmi3/<id>.fmu).

For each model folder under fmu_src/ (fsmc, hydraulic_axis, axis_sensors), build_model() generates from its
model.toml the FMI 2.0 and the FMI 3.0 modelDescription.xml, the C tables model_vars.h (one for both versions) and
sources/buildDescription.xml, compiles the shared core (fmu_src/common/fmu_core.c), the glue of each FMI version
(fmu_glue.c, fmu3_glue.c) and the model's physics for every target platform:

    linux64  the native C compiler           -> binaries/linux64/<id>.so  (FMI 3.0: binaries/x86_64-linux/)
    win64    MinGW-w64, static C runtime     -> binaries/win64/<id>.dll   (FMI 3.0: binaries/x86_64-windows/)

and zips each FMU with its sources/ (so that a tool can rebuild it elsewhere). win64 is built whenever the cross
compiler (x86_64-w64-mingw32-gcc, or $MINGW_CC) is on PATH; otherwise build_fmu.py says on stderr that it was
skipped and builds linux64 only.

    python build_fmu.py                 # every FMU (the models and every design in designs/) into dist/ and
                                        # dist/fmi3/, then the SSP and the container
    python build_fmu.py --design designs/NAME.toml   # one design: dist/NAME.fmu, dist/NAME_plant.fmu (+ fmi3/)
    python build_fmu.py --sanitize      # ASan + UBSan instrumented linux64 libraries into .build/sanitize/ (tests)
    python build_fmu.py --model fsmc    # one model of fmu_src/ (repeatable; with --design: those too)

Intermediate files (generated sources, the libraries, the native batch runner) go to --build-dir, by default
harness.paths.build_dir(): .build/ of the checkout (never build/, which is setuptools' own: a `pip install .` of a
built checkout must not pick them up). `fsmc-harness build` (installed or not) runs this same code.

A design file (Section II: any linear plant with n states and m inputs) instantiates the templates
fmu_src/design_controller/ and fmu_src/design_plant/ with its sizes, name and matrices (see harness/design/).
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
import tomllib
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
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
render_model_description_fmi3 = _codegen.render_model_description_fmi3
render_build_description, source_files = _codegen.render_build_description, _codegen.source_files

MODELS = ("fsmc", "hydraulic_axis", "axis_sensors")
DESIGNS = ROOT / "designs"
#: The design templates: (folder under fmu_src/, suffix of the identifier after the design's name).
DESIGN_TEMPLATES = (("design_controller", ""), ("design_plant", "_plant"))
FMI_VERSIONS = (2, 3)
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
SANITIZE_FLAGS = ["-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
COMMON = SRC / "common"
COMMON_HEADERS = (COMMON / "fmu_glue.h", COMMON / "fmu_core.h")
SDK_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
MINGW = "x86_64-w64-mingw32-gcc"


class BuildError(RuntimeError):
    """A build step failed; the message says which and why."""


@dataclass(frozen=True)
class Platform:
    """One target platform: how to compile for it and where its binary goes in an FMU of each FMI version."""

    name: str
    compiler: tuple[str, ...]
    flags: tuple[str, ...]
    suffix: str
    fmi_dirs: dict[int, str]

    def binary(self, identifier: str, fmi_version: int) -> str:
        """The archive path of the binary in an FMU of the given FMI version."""
        return f"binaries/{self.fmi_dirs[fmi_version]}/{identifier}{self.suffix}"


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


def find_cross_compiler() -> list[str] | None:
    """The MinGW-w64 compiler command ($MINGW_CC, else x86_64-w64-mingw32-gcc), or None if it is not on PATH."""
    command = shlex.split(os.environ.get("MINGW_CC", MINGW))
    return command if command and shutil.which(command[0]) else None


def linux64() -> Platform:
    """The native Linux x86-64 target (the flags are those every linux64 FMU has been built with)."""
    return Platform("linux64", tuple(find_compiler()), ("-fPIC",), ".so", {2: "linux64", 3: "x86_64-linux"})


def win64(compiler: list[str]) -> Platform:
    """The Windows x86-64 target: a DLL that imports only Windows system DLLs and msvcrt (libgcc and the MinGW
    support code linked statically); only the dllexport-ed FMI functions are exported."""
    return Platform("win64", tuple(compiler), ("-static", "-static-libgcc", "-Wl,--no-insert-timestamp"), ".dll",
                    {2: "win64", 3: "x86_64-windows"})


def platforms(log=sys.stderr) -> list[Platform]:
    """Every platform that can be built here; says on log when win64 is skipped."""
    found = [linux64()]
    cross = find_cross_compiler()
    if cross is None:
        print(f"build_fmu.py: win64 skipped: the cross compiler {os.environ.get('MINGW_CC', MINGW)} is not on PATH "
              "(Debian: apt-get install gcc-mingw-w64-x86-64)", file=log)
    else:
        found.append(win64(cross))
    return found


@dataclass
class Generated:
    """The generated files of one model and the source files of each FMI version's FMU."""

    identifier: str
    gen_dir: Path
    sources: dict[int, list[Path]]

    def description(self, fmi_version: int) -> Path:
        return self.gen_dir / f"fmi{fmi_version}" / "modelDescription.xml"

    def build_description(self, fmi_version: int) -> Path:
        return self.gen_dir / f"fmi{fmi_version}" / "buildDescription.xml"


def generate(model_toml: Path, model_sources: list[Path], gen_dir: Path, sizes: dict[str, int] | None = None,
             overrides: dict | None = None) -> Generated:
    """Write both modelDescription.xml, both buildDescription.xml and model_vars.h for one model (a template
    instantiated with sizes and overrides, for a design). model_sources are the files named in model.toml's
    sources (the model's own, or shared helpers of fmu_src/common/); a header next to a source goes with it."""
    model = load_model(model_toml, sizes=sizes, overrides=overrides)
    guid = model_guid(model)
    by_name = {p.name: p for p in model_sources}
    missing = [name for name in model.sources if name not in by_name]
    if missing:
        raise BuildError(f"{model_toml}: sources {missing} are listed in [model] but were not given to build_model")
    header = gen_dir / "model_vars.h"
    gen_dir.mkdir(parents=True, exist_ok=True)
    header.write_text(render_c_header(model, guid), encoding="utf-8")
    renderers = {2: render_model_description, 3: render_model_description_fmi3}
    sources = {}
    for version in FMI_VERSIONS:
        (gen_dir / f"fmi{version}").mkdir(exist_ok=True)
        (gen_dir / f"fmi{version}" / "modelDescription.xml").write_text(renderers[version](model, guid),
                                                                        encoding="utf-8")
        (gen_dir / f"fmi{version}" / "buildDescription.xml").write_text(render_build_description(model, version),
                                                                        encoding="utf-8")
        c_files = [by_name.get(name) or COMMON / name for name in source_files(model, version)]
        companions = [p.with_suffix(".h") for p in c_files
                      if p.with_suffix(".h").is_file() and p.with_suffix(".h") not in COMMON_HEADERS]
        sources[version] = [*c_files, *companions, *COMMON_HEADERS, header,
                            *[SRC / "include" / h for h in SDK_HEADERS[version]]]
    return Generated(model.identifier, gen_dir, sources)


def compile_library(compiler: list[str], sources: list[Path], output: Path, extra_flags: list[str]) -> None:
    """Compile the C sources of one FMU into a shared library that needs nothing beyond the C runtime and libm."""
    output.parent.mkdir(parents=True, exist_ok=True)
    include_dirs = sorted({str(p.parent) for p in sources})
    c_files = [str(p) for p in sources if p.suffix == ".c"]
    command = [*compiler, *CFLAGS, *extra_flags, "-shared", *[f"-I{d}" for d in include_dirs], *c_files,
               "-o", str(output), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"compiling {output.name} failed:\n$ {' '.join(command)}\n{result.stdout}{result.stderr}")


def package(fmu_path: Path, entries: dict[str, Path]) -> None:
    """Zip the files of entries (archive name -> file) into fmu_path, atomically."""
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp_name = tempfile.mkstemp(prefix=f".{fmu_path.stem}.", suffix=".fmu.tmp", dir=fmu_path.parent)
    os.close(handle)
    try:
        with zipfile.ZipFile(tmp_name, "w", zipfile.ZIP_DEFLATED) as fmu:
            for name, path in entries.items():
                fmu.write(path, name)
        os.chmod(tmp_name, 0o644)
        os.replace(tmp_name, fmu_path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def fmu_path(dist: Path, identifier: str, fmi_version: int) -> Path:
    """Where the FMU of a model and FMI version goes: dist/<id>.fmu (FMI 2.0), dist/fmi3/<id>.fmu (FMI 3.0)."""
    return dist / f"{identifier}.fmu" if fmi_version == 2 else dist / f"fmi{fmi_version}" / f"{identifier}.fmu"


def build_model(model_toml: Path, sources: list[Path], dist: Path, build_dir: Path,
                targets: list[Platform] | None = None, sizes: dict[str, int] | None = None,
                overrides: dict | None = None, gen_name: str | None = None) -> list[Path]:
    """Build one model, described by its model.toml and its C sources (those model.toml's sources names), for
    every target platform and both FMI versions; return the FMU paths (FMI 2.0 first). sizes and overrides
    instantiate a template (a design); gen_name names its folder under <build_dir>/gen/ (default: the model folder)."""
    targets = platforms() if targets is None else targets
    gen = generate(model_toml, sources, build_dir / "gen" / (gen_name or model_toml.parent.name), sizes, overrides)
    products = []
    for version in FMI_VERSIONS:
        entries = {"modelDescription.xml": gen.description(version)}
        for target in targets:
            library = build_dir / "lib" / target.name / f"fmi{version}" / f"{gen.identifier}{target.suffix}"
            compile_library(list(target.compiler), gen.sources[version], library, list(target.flags))
            entries[target.binary(gen.identifier, version)] = library
        entries.update({f"sources/{src.name}": src for src in gen.sources[version]})
        entries["sources/buildDescription.xml"] = gen.build_description(version)
        path = fmu_path(dist, gen.identifier, version)
        package(path, entries)
        products.append(path)
    return products


def build_sanitized(model_toml: Path, sources: list[Path], build_dir: Path, sizes: dict[str, int] | None = None,
                    overrides: dict | None = None, gen_name: str | None = None) -> list[Path]:
    """ASan + UBSan instrumented linux64 libraries of one model: <build_dir>/sanitize/<id>.so (FMI 2.0) and
    <build_dir>/sanitize/fmi3/<id>.so (FMI 3.0)."""
    gen = generate(model_toml, sources, build_dir / "gen" / (gen_name or model_toml.parent.name), sizes, overrides)
    products = []
    for version in FMI_VERSIONS:
        folder = build_dir / "sanitize" / ("" if version == 2 else f"fmi{version}")
        library = folder / f"{gen.identifier}.so"
        compile_library(find_compiler(), gen.sources[version], library, ["-fPIC", *SANITIZE_FLAGS])
        products.append(library)
    return products


def model_inputs(model_name: str, sizes: dict[str, int] | None = None) -> tuple[Path, list[Path]]:
    """model.toml of fmu_src/<model_name>/ (a template: with its sizes) and the files its sources names: the
    model's own, in its folder, or shared helpers in fmu_src/common/."""
    model_toml = SRC / model_name / "model.toml"
    return model_toml, [SRC / model_name / name if (SRC / model_name / name).is_file() else COMMON / name
                        for name in load_model(model_toml, sizes=sizes).sources]


RUNNER_SOURCE = ROOT / "native" / "batch_runner.c"


def build_runner(compiler: list[str], output: Path) -> Path:
    """Compile the native batch runner (native/batch_runner.c, loaded by harness/simulation/native.py) into a shared library
    that needs only libc, libm and libdl: it loads the FMUs' own libraries at run time, links no model code."""
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = output.with_name(f".{output.name}.{os.getpid()}.tmp")
    command = [*compiler, *CFLAGS, "-fPIC", "-shared", f"-I{SRC / 'include'}", str(RUNNER_SOURCE), "-o", str(tmp),
               "-ldl", "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BuildError(f"compiling {output.name} failed:\n$ {' '.join(command)}\n{result.stdout}{result.stderr}")
    os.replace(tmp, output)
    return output


def design_models(design_file: Path) -> list[tuple[str, str, dict[str, int], dict]]:
    """The two FMUs of a design file: (template folder, identifier, sizes, codegen overrides) for each. The design
    is loaded and checked by harness.design (a bad file raises InputError naming the file and key)."""
    sys.path.insert(0, str(ROOT))
    from harness.design import load_design

    from harness.design import naming

    design = load_design(design_file)
    sizes = {"n": design.n, "m": design.m}
    starts = {"design_controller": design.controller_parameters(), "design_plant": design.plant_parameters()}
    out = []
    for template, suffix in DESIGN_TEMPLATES:
        identifier = design.name + suffix
        description = (f"{design.description} ({'controller' if not suffix else 'plant'} FMU of design "
                       f"'{design.name}', n = {design.n}, m = {design.m}; generated from {design_file.name})")
        # the state- and input-indexed arrays carry the design's names and units per element (harness.design.naming)
        variables = tomllib.loads((SRC / template / "model.toml").read_text(encoding="utf-8"))["variable"]
        signals = {v["name"]: v["description"] for v in variables
                   if v["name"] in naming.STATE_SIGNALS + naming.INPUT_SIGNALS}
        out.append((template, identifier, sizes, {"identifier": identifier, "description": description,
                                                  "starts": starts[template],
                                                  "elements": naming.element_overrides(design, signals)}))
    return out


def shipped_designs() -> list[Path]:
    """The design files in designs/."""
    return sorted(DESIGNS.glob("*.toml")) if DESIGNS.is_dir() else []


def build(dist: Path, build_dir: Path, sanitize: bool = False, designs: list[Path] | None = None,
          models: tuple[str, ...] = MODELS) -> list[Path]:
    """Build every model and the FMUs of each design (default: every file in designs/), both FMI versions and
    every platform; return the FMU paths (or, with sanitize, the instrumented library paths)."""
    jobs: list[tuple[str, str, dict | None, dict | None]] = [(m, m, None, None) for m in models]
    for design_file in shipped_designs() if designs is None else designs:
        jobs += design_models(Path(design_file))
    targets = None if sanitize else platforms()

    def build_job(job: tuple[str, str, dict | None, dict | None]) -> list[Path]:
        model_name, gen_name, sizes, overrides = job
        model_toml, sources = model_inputs(model_name, sizes)
        if sanitize:
            return build_sanitized(model_toml, sources, build_dir, sizes, overrides, gen_name)
        return build_model(model_toml, sources, dist, build_dir, targets, sizes, overrides, gen_name)

    # one model or design per thread, as many as cores: each writes only its own gen/, lib/ and dist/ files, and the
    # compilers run in parallel; the products are listed in the order of the jobs, whatever order they finish in
    products = []
    with ThreadPoolExecutor(max_workers=max(1, min(len(jobs), os.cpu_count() or 1))) as pool:
        for built in pool.map(build_job, jobs):
            products += built
    # the closed loop as SSP and container FMU (FMI 2.0; loaded by path), once both of its FMUs are in dist
    if not sanitize and "fsmc" in models and fmu_path(dist, "hydraulic_axis", 2).is_file():
        loop = __import__("runpy").run_path(str(SRC / "loop_packaging.py"))
        products += [loop["build_ssp"](dist), loop["build_container"](dist)]
        products.append(build_runner(find_compiler(), build_dir / "lib" / "batch_runner.so"))
    return products


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dist", type=Path, default=ROOT / "dist", help="output folder for the FMUs")
    parser.add_argument("--build-dir", type=Path, default=None,
                        help="folder for intermediate files (default: .build/ of the checkout, or $FSMC_BUILD_DIR)")
    parser.add_argument("--sanitize", action="store_true", help="build ASan/UBSan libraries for the C tests instead")
    parser.add_argument("--design", action="append", metavar="FILE",
                        help="build only the controller and plant FMUs of this design file (a path, or the name of "
                             "a design in designs/; repeatable)")
    parser.add_argument("--model", action="append", choices=MODELS,
                        help="build only this model of fmu_src/ (repeatable; with --design, those designs too)")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from harness import paths
    from harness.errors import InputError

    try:
        build_dir = args.build_dir if args.build_dir is not None else paths.build_dir()
        if args.design or args.model:
            args.design = [paths.input_file(d, DESIGNS, "design") for d in args.design or []]
            products = build(args.dist, build_dir, sanitize=args.sanitize, designs=args.design,
                             models=tuple(args.model or ()))
        else:
            products = build(args.dist, build_dir, sanitize=args.sanitize)
    except (BuildError, ModelDefinitionError, InputError) as exc:
        print(f"build_fmu.py: error: {exc}", file=sys.stderr)
        return 2
    for product in products:
        print(f"built {product.relative_to(ROOT) if product.is_relative_to(ROOT) else product}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
