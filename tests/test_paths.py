"""harness/paths.py, the one resolver of the harness's files, in both of its modes: a checkout (the package's parent
holds fmu_src/codegen.py) and an installed package (the project's data tree copied into harness/_data), and the
resolution of a file a user names (a path, relative to the file that names it, or a shipped name)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from harness import paths
from harness.errors import InputError

ROOT = Path(__file__).resolve().parent.parent


def test_this_checkout_is_found_as_a_checkout() -> None:
    assert paths.ROOT == ROOT and paths.INSTALLED is False
    assert paths.DESIGNS_DIR == ROOT / "designs" and paths.REFERENCE_DIR == ROOT / "reference_data"
    assert paths.FMU_SRC == ROOT / "fmu_src" and paths.BUILDER == ROOT / "build_fmu.py"
    assert paths.DEFAULT_DIST == ROOT / "dist"


def test_locate_root_in_each_layout(tmp_path: Path) -> None:
    checkout = tmp_path / "checkout"
    (checkout / "harness").mkdir(parents=True)
    (checkout / "fmu_src").mkdir()
    (checkout / "fmu_src" / "codegen.py").write_text("")
    assert paths.locate_root(checkout / "harness") == (checkout, False)

    site = tmp_path / "site-packages"
    data = site / "harness" / "_data"
    (data / "fmu_src").mkdir(parents=True)
    (data / "fmu_src" / "codegen.py").write_text("")
    assert paths.locate_root(site / "harness") == (data, True)

    bare = tmp_path / "bare"
    (bare / "harness").mkdir(parents=True)
    assert paths.locate_root(bare / "harness") == (bare, False)


def test_the_build_output_is_never_in_setuptools_build_folder(monkeypatch: pytest.MonkeyPatch,
                                                              tmp_path: Path) -> None:
    monkeypatch.delenv(paths.BUILD_ENV, raising=False)
    assert paths.build_dir() == ROOT / ".build"
    assert paths.runner_library() == ROOT / ".build" / "lib" / "batch_runner.so"
    monkeypatch.setenv(paths.BUILD_ENV, str(tmp_path / "b"))
    assert paths.build_dir() == tmp_path / "b"
    assert paths.runner_library() == tmp_path / "b" / "lib" / "batch_runner.so"


def test_an_installed_layout_resolves_into_the_package(tmp_path: Path) -> None:
    """The harness package copied into a folder of its own with a data tree in harness/_data (what the wheel
    installs), imported from another working directory: every path comes from inside the package."""
    site = tmp_path / "site"
    shutil.copytree(ROOT / "harness", site / "harness", ignore=shutil.ignore_patterns("__pycache__"))
    data = site / "harness" / "_data"
    for tree in ("fmu_src", "designs"):
        shutil.copytree(ROOT / tree, data / tree, ignore=shutil.ignore_patterns("__pycache__"))
    (data / "lib").mkdir()
    (data / "lib" / "batch_runner.so").write_bytes(b"")
    code = ("import json; from harness import paths; print(json.dumps({'root': str(paths.ROOT), 'installed': "
            "paths.INSTALLED, 'designs': str(paths.DESIGNS_DIR), 'dist': str(paths.DEFAULT_DIST), 'build': "
            "str(paths.build_dir()), 'runner': str(paths.runner_library()), 'scenarios': str(paths.SCENARIOS_DIR), "
            "'design': str(paths.input_file('excavator', paths.DESIGNS_DIR, 'design'))}))")
    env = {k: v for k, v in os.environ.items() if not k.startswith("FSMC_")}
    env.update(PYTHONPATH=str(site), XDG_CACHE_HOME=str(tmp_path / "cache"))
    work = tmp_path / "work"
    work.mkdir()
    proc = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["root"] == str(data) and got["installed"] is True
    assert got["designs"] == str(data / "designs") and got["dist"] == str(data / "dist")
    assert got["scenarios"] == str(site / "harness" / "scenarios")
    assert got["build"] == str(tmp_path / "cache" / "fsmc-harness")
    assert got["runner"] == str(data / "lib" / "batch_runner.so")
    assert got["design"] == str(data / "designs" / "excavator.toml")


def test_input_file_takes_a_shipped_name_or_a_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert paths.input_file("free_motion", paths.SCENARIOS_DIR, "scenario") == paths.SCENARIOS_DIR / "free_motion.toml"
    own = tmp_path / "sub" / "mine.toml"
    own.parent.mkdir()
    own.write_text("")
    assert paths.input_file("sub/mine.toml", paths.SCENARIOS_DIR, "scenario", base=tmp_path) == own
    assert paths.input_file(str(own), paths.SCENARIOS_DIR, "scenario", base=ROOT) == own  # absolute: base unused
    monkeypatch.chdir(tmp_path)
    assert paths.input_file("sub/mine.toml", paths.SCENARIOS_DIR, "scenario") == own
    assert paths.input_file(Path("sub") / "mine.toml", paths.SCENARIOS_DIR, "scenario") == own


@pytest.mark.parametrize("value, base, expected", [
    ("no_such_scenario", None, "unknown scenario 'no_such_scenario' (not a path, and not a shipped scenario; "
                               "shipped: digging,"),
    ("missing.toml", None, "scenario file missing.toml: no such file"),
    ("../gone/x.toml", "BASE", "scenario file ../gone/x.toml: no such file (looked in"),
    ("sub", "BASE", "unknown scenario 'sub'"),  # no separator, no .toml: a name, even with a folder of that name
    ("./sub", "BASE", "scenario file ./sub: not a file"),
])
def test_input_file_names_what_is_wrong_in_one_line(tmp_path: Path, value: str, base: str | None,
                                                     expected: str) -> None:
    (tmp_path / "sub").mkdir()
    with pytest.raises(InputError) as info:
        paths.input_file(value, paths.SCENARIOS_DIR, "scenario", base=tmp_path if base else None, where="f.toml")
    message = str(info.value)
    assert message.startswith("f.toml: ") and expected in message and "\n" not in message, message


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads every file")
def test_input_file_rejects_an_unreadable_file(tmp_path: Path) -> None:
    path = tmp_path / "secret.toml"
    path.write_text("")
    path.chmod(0)
    with pytest.raises(InputError, match="cannot be read"):
        paths.input_file(str(path), paths.SCENARIOS_DIR, "scenario")
