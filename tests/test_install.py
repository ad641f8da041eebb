"""The installed tool: the sdist and the wheel built from a clean copy of the tree, installed into a fresh virtual
environment, give an `fsmc-harness` that works from a folder that is not the checkout.

The clean copy is every file git tracks or would track (`git ls-files --cached --others --exclude-standard`: no
build output, no .venv), as in a fresh clone, plus the built dist/ (the prebuilt FMUs the wheel ships; the session
set-up of conftest.py builds them if they are missing or stale). The sdist is built from that copy and the wheel
from the unpacked sdist, the route of `python -m build`, by setuptools' PEP 517 hooks without build isolation (the
pinned setuptools of requirements.txt: offline). The fresh environment has no pip and no packages of its own: the
wheel is installed into it with `pip --python ENV/bin/python install --no-index --no-deps`, and the harness's
dependencies are reached through a .pth file naming this interpreter's site-packages, which comes after the
environment's own, so `harness` can only come from the wheel (the test checks that it does).
"""
from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
import tarfile
import time
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DIST = ROOT / "dist"
HOOK = "import sys; from setuptools import build_meta as b; print(b.{hook}(sys.argv[1]))"
TIMINGS: dict[str, float] = {}


def clean_copy(target: Path) -> Path:
    """The tree as a fresh clone has it (tracked and not-ignored files of the working tree), plus the built dist/."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, check=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = ROOT / name
        if source.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)
    shutil.copytree(DIST, target / "dist")
    return target


def hook(name: str, source: Path, out: Path) -> tuple[Path, str]:
    """Run a PEP 517 hook of setuptools in `source`; return the artifact and the hook's whole output."""
    out.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([sys.executable, "-c", HOOK.format(hook=name), str(out)], cwd=source,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return out / proc.stdout.strip().splitlines()[-1], proc.stdout + proc.stderr


def site_dirs() -> list[str]:
    """This interpreter's site-packages (where the harness's dependencies are installed)."""
    found = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *site.getsitepackages()]
    return list(dict.fromkeys(d for d in found if Path(d).is_dir()))


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The sdist and wheel built from a clean copy, the wheel installed into a fresh environment."""
    base = tmp_path_factory.mktemp("install")
    start = time.perf_counter()
    copy = clean_copy(base / "clone")
    sdist, sdist_log = hook("build_sdist", copy, base / "sdist")
    with tarfile.open(sdist) as archive:
        archive.extractall(base / "unpacked", filter="data")
    unpacked = base / "unpacked" / sdist.name.removesuffix(".tar.gz")
    wheel, wheel_log = hook("build_wheel", unpacked, base / "wheel")
    TIMINGS["sdist + wheel build"] = time.perf_counter() - start

    start = time.perf_counter()
    env = base / "env"
    venv.EnvBuilder(with_pip=False).create(env)
    purelib = Path(subprocess.run([str(env / "bin" / "python"), "-c",
                                   "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  capture_output=True, text=True, check=True).stdout.strip())
    (purelib / "_fsmc_test_dependencies.pth").write_text("\n".join(site_dirs()) + "\n")
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(env / "bin" / "python"), "install",
                           "--quiet", "--no-index", "--no-deps", str(wheel)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    TIMINGS["install"] = time.perf_counter() - start
    work = base / "work"
    work.mkdir()
    return {"sdist": sdist, "wheel": wheel, "logs": sdist_log + wheel_log, "env": env, "work": work,
            "purelib": purelib, "base": base}


def harness_command(installed: dict, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """`fsmc-harness ARGS` of the fresh environment, run in its work folder (not the checkout), with no FSMC_*
    variable set and the build output in a scratch cache folder."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("FSMC_") and k != "PYTHONPATH"}
    env["XDG_CACHE_HOME"] = str(installed["base"] / "cache")
    return subprocess.run([str(installed["env"] / "bin" / "fsmc-harness"), *args], cwd=installed["work"], env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_the_wheel_holds_the_package_and_its_data_only(installed: dict) -> None:
    with zipfile.ZipFile(installed["wheel"]) as wheel:
        names = wheel.namelist()
        top = {n.split("/")[0] for n in names}
        assert top == {"harness", installed["wheel"].name.split("-")[0] + "-" +
                       installed["wheel"].name.split("-")[1] + ".dist-info"}, top  # no batch_runner.so, linux64/
        data = "harness/_data/"
        for name in ("build_fmu.py", "fmu_src/codegen.py", "fmu_src/design_controller/model.toml",
                     "native/batch_runner.c", "bench/bench_fmu.c", "designs/excavator.toml",
                     "designs/scenarios/two_input_step.toml", "reference_data/parameter_sets.toml",
                     "reference_data/design_oracle.py", "reference_data/oracle.py", "reference_data/claims.toml",
                     "dist/fsmc.fmu", "dist/fmi3/fsmc.fmu", "dist/excavator_axis.ssp", "dist/fsmc_axis_loop.fmu"):
            assert data + name in names, name
        for name in ("scenarios/free_motion.toml", "systems/excavator_axis.toml", "systems/excavator_axis_sensed.toml",
                     "contracts/interfaces.toml"):
            assert "harness/" + name in names, name
        with zipfile.ZipFile(wheel.open(data + "dist/fsmc.fmu")) as fmu:
            binaries = set(fmu.namelist())
        with zipfile.ZipFile(wheel.open(data + "dist/fmi3/fsmc.fmu")) as fmu:
            binaries3 = set(fmu.namelist())
    assert "binaries/linux64/fsmc.so" in binaries and "binaries/x86_64-linux/fsmc.so" in binaries3
    with zipfile.ZipFile(DIST / "fsmc.fmu") as fmu:  # win64 where the checkout's build had MinGW-w64
        if "binaries/win64/fsmc.dll" in fmu.namelist():
            assert "binaries/win64/fsmc.dll" in binaries and "binaries/x86_64-windows/fsmc.dll" in binaries3
    with tarfile.open(installed["sdist"]) as sdist:
        members = {m.name.split("/", 1)[1] for m in sdist.getmembers() if "/" in m.name}
    assert {"setup.py", "build_fmu.py", "dist/fsmc.fmu", "designs/excavator.toml", "fmu_src/codegen.py"} <= members


def test_the_build_prints_no_warning_box(installed: dict) -> None:
    logs = installed["logs"]
    for box in ("would be ignored", "********", "########", "Please be careful"):
        assert box not in logs, f"{box!r} in the build output"


def test_harness_comes_from_the_wheel(installed: dict) -> None:
    proc = subprocess.run([str(installed["env"] / "bin" / "python"), "-c",
                           "import harness, harness.paths as p; print(harness.__file__); print(p.INSTALLED)"],
                          cwd=installed["work"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    location, flag = proc.stdout.split()
    assert Path(location).is_relative_to(installed["purelib"]) and flag == "True"


def test_list_from_another_folder(installed: dict) -> None:
    proc = harness_command(installed, "list", timeout=120)
    assert proc.returncode == 0, proc.stderr
    for name in ("free_motion", "digging_10ms", "two_input_step", "excavator_linear_step", "two_mass_drive",
                 "excavator_axis_sensed", "boundary_layer", "(installed package)"):
        assert name in proc.stdout, name


def test_run_a_paper_scenario_from_another_folder(installed: dict) -> None:
    start = time.perf_counter()
    proc = harness_command(installed, "run", "free_motion", "--out", "out")
    TIMINGS["run free_motion"] = time.perf_counter() - start
    assert proc.returncode == 0, proc.stderr
    assert (installed["work"] / "out" / "free_motion_literal_fsmc.csv").is_file()
    assert "settling_time" in proc.stdout


def test_build_and_run_a_design_of_the_users(installed: dict) -> None:
    """A design file and its scenario in a folder of the user's (the scenario names the design by a path relative
    to itself), built with `fsmc-harness build --design` and run with `run-design --dist`."""
    own = installed["work"] / "mine"
    own.mkdir()
    design = (ROOT / "designs" / "two_input.toml").read_text().replace('name = "two_input"', 'name = "my_arm"')
    assert 'name = "my_arm"' in design
    (own / "arm.toml").write_text(design)
    scenario = (ROOT / "designs" / "scenarios" / "two_input_step.toml").read_text()
    scenario = scenario.replace('design = "two_input"', 'design = "arm.toml"')
    assert 'design = "arm.toml"' in scenario
    (own / "step.toml").write_text(scenario)

    start = time.perf_counter()
    proc = harness_command(installed, "build", "--design", "mine/arm.toml", "--out", "fmus")
    TIMINGS["build --design"] = time.perf_counter() - start
    assert proc.returncode == 0, proc.stderr
    fmus = installed["work"] / "fmus"
    for name in ("my_arm.fmu", "my_arm_plant.fmu", "fmi3/my_arm.fmu", "fmi3/my_arm_plant.fmu"):
        assert (fmus / name).is_file(), name

    proc = harness_command(installed, "run-design", "mine/step.toml", "--dist", "fmus", "--out", "out")
    assert proc.returncode == 0, proc.stderr
    assert (installed["work"] / "out" / "design_runs" / "two_input_step_design.csv").is_file()
    proc = harness_command(installed, "run-design", "mine/step.toml", "--out", "out2")  # not in the shipped FMUs
    assert proc.returncode == 2 and "my_arm.fmu is missing" in proc.stderr and len(proc.stderr.splitlines()) == 1
    assert not (installed["work"] / "out2").exists()


def test_installed_commands_refuse_to_write_into_the_package(installed: dict) -> None:
    proc = harness_command(installed, "schema", "--write", timeout=120)
    assert proc.returncode == 2 and "installed package" in proc.stderr and len(proc.stderr.splitlines()) == 1


def test_report_timings(installed: dict, capsys: pytest.CaptureFixture[str]) -> None:
    """Not a check: prints how long each stage took (pytest -s shows it)."""
    with capsys.disabled():
        print("\n" + "; ".join(f"{k}: {v:.1f} s" for k, v in TIMINGS.items()))
    assert tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["fsmc-harness"]
