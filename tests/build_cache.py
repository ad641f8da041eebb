"""The test suite's build cache: every variant of the FMUs and of the C test programs that a test builds (a mutant
controller or plant, the ASan/UBSan libraries of `build_fmu.py --sanitize`, a libFuzzer target, a cross-compiled
Windows program) is built once for a given set of sources and build options, and shared by every test, test file
and pytest-xdist worker that asks for it.

    folder = cached("sanitize", key(files=build_inputs(), options=[compiler]), lambda out: build_into(out))

An entry is the folder .build/test_cache/<name>-<key>/, where key is a hash of the content of the source files and
of the options (compiler identity, flags, ...). It is built once under a file lock (fcntl.flock on
.build/test_cache/<name>-<key>.lock): the first process that asks builds it into a temporary folder and renames it
into place when the build has returned; a process that asks meanwhile waits on the lock and then reuses the
folder. A changed source or option gives another key, so a stale entry is never used; the older entries of the
same name are removed when a new one is stored. `make clean` (rm -rf build) empties the cache.
"""
from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Callable, Iterable, Iterator

from fmu_helpers import BUILD  # tests/ is on sys.path (tests/conftest.py)

ROOT = Path(__file__).resolve().parents[1]
#: In the tests' build output folder (fmu_helpers.BUILD: .build/ of the checkout), next to .build/c_tests/.
CACHE = BUILD / "test_cache"
COMPLETE = ".complete"


@contextlib.contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """An exclusive lock on `path` (created if missing) for the duration of the block; blocks until it is free."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+b") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def build_inputs() -> list[Path]:
    """Every file an FMU is built from: fmu_src/**, designs/*.toml, harness/design/*.py, native/* and build_fmu.py
    (what `python build_fmu.py` reads)."""
    trees = [(ROOT / "fmu_src").rglob("*"), (ROOT / "designs").glob("*.toml"),
             (ROOT / "harness" / "design").glob("*.py"), (ROOT / "native").glob("*")]
    files = [p for tree in trees for p in tree if p.is_file() and "__pycache__" not in p.parts]
    return sorted(files) + [ROOT / "build_fmu.py"]


def c_test_sources() -> list[Path]:
    """The C sources and headers of tests/c/ (the robustness programs, the fuzz targets and their helpers)."""
    return sorted(p for p in (ROOT / "tests" / "c").iterdir() if p.suffix in (".c", ".h"))


@functools.lru_cache(maxsize=None)
def tool_identity(command: tuple[str, ...]) -> str:
    """The first line of `<command> --version` (the compiler's name and version), or the command itself."""
    try:
        result = subprocess.run([*command, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return " ".join(command)
    return (result.stdout.splitlines() or [" ".join(command)])[0]


def key(files: Iterable[Path] = (), options: Iterable[object] = ()) -> str:
    """A hash of the content (and the path) of each file and of the options, in order: 16 hex digits."""
    digest = hashlib.sha256()
    for path in files:
        path = Path(path)
        name = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
        digest.update(f"file {name}\n".encode())
        digest.update(path.read_bytes())
    for option in options:
        digest.update(f"option {option!r}\n".encode())
    return digest.hexdigest()[:16]


def cached(name: str, entry_key: str, build: Callable[[Path], None]) -> Path:
    """The folder .build/test_cache/<name>-<entry_key>/, filled by build(folder) the first time it is asked for
    (once across processes: under a file lock, built into a temporary folder that is renamed into place only when
    build has returned; an exception leaves no entry). A failed build is retried by the next caller."""
    final = CACHE / f"{name}-{entry_key}"
    if (final / COMPLETE).is_file():
        return final
    with file_lock(CACHE / f"{name}-{entry_key}.lock"):
        if (final / COMPLETE).is_file():
            return final
        staging = CACHE / f".{name}-{entry_key}.{os.getpid()}.tmp"
        shutil.rmtree(staging, ignore_errors=True)
        shutil.rmtree(final, ignore_errors=True)
        staging.mkdir(parents=True)
        try:
            build(staging)
            (staging / COMPLETE).write_text(f"{name} {entry_key}\n")
            os.rename(staging, final)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    _prune(name, keep=final)
    return final


def _prune(name: str, keep: Path) -> None:
    """Remove the other entries of `name` (built from older sources or options), skipping any being built."""
    pattern = re.compile(rf"{re.escape(name)}-[0-9a-f]{{16}}")
    for other in CACHE.iterdir():
        if other == keep or not other.is_dir() or not pattern.fullmatch(other.name):
            continue
        try:
            with open(other.with_name(other.name + ".lock"), "a+b") as handle:
                fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                shutil.rmtree(other, ignore_errors=True)
        except OSError:  # locked by a build in progress
            continue
