"""Every kind of bad input, fed to the command line as a user would (a subprocess in a foreign working
directory): each gives exit code 2, exactly one line on stderr, no traceback, and nothing written."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from harness import paths
from harness.cli import common as cli

ROOT = Path(__file__).resolve().parent.parent
DIST = ROOT / "dist"
GOOD = (ROOT / "harness" / "scenarios" / "free_motion.toml").read_text()
SWEEPING = (ROOT / "harness" / "scenarios" / "digging.toml").read_text()


def rezip(source: Path, target: Path, change) -> Path:
    """Copy an FMU, passing each (name, bytes) member through change(name, data) -> (name, data) or None (drop)."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            kept = change(item.filename, zin.read(item))
            if kept is not None:
                zout.writestr(kept[0], kept[1])
    return target


def _xml(edit):
    return lambda name, data: (name, edit(data.decode()).encode()) if name == "modelDescription.xml" else (name, data)


FMU_DEFECTS = {
    "not a zip": (lambda d: (d / "fsmc.fmu").write_bytes(b"just text, no archive"), "not a zip archive"),
    "truncated": (lambda d: (d / "fsmc.fmu").write_bytes((DIST / "fsmc.fmu").read_bytes()[:5000]),
                  "not a zip archive"),
    "truncated tail": (lambda d: (d / "fsmc.fmu").write_bytes((DIST / "fsmc.fmu").read_bytes()[:-300]),
                       "not a zip archive"),
    "no modelDescription.xml": (lambda d: rezip(DIST / "fsmc.fmu", d / "fsmc.fmu", lambda n, b: None
                                                if n == "modelDescription.xml" else (n, b)), "no modelDescription.xml"),
    "modelDescription.xml not XML": (lambda d: rezip(DIST / "fsmc.fmu", d / "fsmc.fmu", _xml(lambda t: "<fmi")),
                                     "not a valid FMI model description"),
    "wrong modelIdentifier": (lambda d: rezip(DIST / "fsmc.fmu", d / "fsmc.fmu", _xml(
        lambda t: t.replace('modelIdentifier="fsmc"', 'modelIdentifier="fsmc_other"'))),
        "modelIdentifier 'fsmc_other' needs binaries/linux64/fsmc_other.so"),
    "wrong GUID": (lambda d: rezip(DIST / "fsmc.fmu", d / "fsmc.fmu", _xml(
        lambda t: re.sub(r'guid="\{[^}]*\}"', 'guid="{00000000-0000-0000-0000-000000000000}"', t))),
        "fmi2Instantiate refused the FMU"),
    "no binary for this platform": (lambda d: rezip(DIST / "fsmc.fmu", d / "fsmc.fmu", lambda n, b: (
        n.replace("binaries/linux64/", "binaries/win64/").replace(".so", ".dll"), b)), "no binary for this platform"),
    "binary not a library": (lambda d: rezip(DIST / "fsmc.fmu", d / "fsmc.fmu", lambda n, b: (
        n, b"\x7fELF garbage" if n.endswith(".so") else b)), "cannot be loaded"),
    "missing FMU in --dist": (lambda d: (d / "fsmc.fmu").unlink(), "FMU not found"),
}


def scenario(tmp_path: Path, text: str) -> str:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return str(path)


# (label, arguments with {s} = a scenario file made from the text given, text or None)
CASES = [
    ("unknown key", ["run", "{s}"], GOOD.replace("duration = 2.0", "durration = 3.0"), "unknown key 'durration'"),
    ("unknown key in [load]", ["run", "{s}"], GOOD.replace('kind = "none"', 'kind = "none"\nforce = 3400'),
     "[load] key 'force' does not apply"),
    ("misspelt table", ["run", "{s}"], GOOD.replace("[load]", "[lod]"), "did you mean 'load'"),
    ("x0 outside the stroke", ["run", "{s}"], GOOD.replace("x0 = 0.144", "x0 = 5.0"), "outside the stroke"),
    ("x0 below the stroke", ["run", "{s}"], GOOD.replace("x0 = 0.144", "x0 = -0.1"), "x0"),
    ("unknown plant parameter", ["run", "{s}"], GOOD.replace("x0 = 0.144", "x00 = 0.144"),
     "[plant] unknown parameter 'x00' of hydraulic_axis.fmu (did you mean 'x0'?)"),
    ("fuzzy_mode in the scenario", ["run", "{s}"], GOOD + "\nfuzzy_mode = 0\n", "fuzzy_mode is set by the controller"),
    ("not TOML", ["run", "{s}"], GOOD + "\n[[[", "not valid TOML"),
    ("not UTF-8", ["run", "{s}"], None, "not valid TOML"),
    ("sweep without [sweep]", ["sweep", "{s}", "--runs", "2"], GOOD, "no [sweep] table"),
    ("bad sweep table", ["sweep", "{s}"], SWEEPING.replace("runs = 100", "runs = 0"), "[sweep] key 'runs' = 0"),
    ("contradictory options", ["run", "free_motion", "--controller", "smc", "--set", "fuzzy_mode=1"], None,
     "contradicts --controller smc"),
    ("contradictory options fsmc", ["run", "free_motion", "--controller", "fsmc", "--set", "fuzzy_mode=0"], None,
     "contradicts --controller fsmc"),
    ("unknown parameter set", ["run", "free_motion", "--params", "bl"], None, "unknown parameter set 'bl'"),
    ("unknown --set name", ["run", "free_motion", "--set", "phi_b=3"], None, "unknown parameter 'phi_b'"),
    ("--set not a number", ["run", "free_motion", "--set", "M=abc"], None, "is not a number"),
    ("--set rejected by the FMU", ["run", "free_motion", "--set", "M=-3"], None, "rejected"),
    ("--set plant in a sweep", ["sweep", "digging", "--set", "M=30", "--runs", "2"], None, "not supported"),
    ("unknown scenario", ["run", "no_such_scenario"], None, "unknown scenario"),
    ("scenario is a folder", ["run", "{dir}.toml"], None, "not a file"),
    ("--jobs 0", ["validate", "--jobs", "0"], None, "argument --jobs: must be >= 1"),
    ("--runs 0 shows the sweep's usage", ["sweep", "digging", "--runs", "0"], None, "usage: fsmc-harness sweep"),
    ("--runs not a number", ["sweep", "digging", "--runs", "x"], None, "'x' is not an integer"),
    ("unknown option", ["run", "free_motion", "--controler", "smc"], None, "unrecognized arguments"),
    ("--dist not a folder", ["run", "free_motion", "--dist", "{dir}/nothing"], None, "not a folder"),
    ("accept: not an FMU", ["accept", "--controller", "{s}"], GOOD, "not a zip archive"),
    ("quotes without a paper", ["quotes"], None, "no paper text given"),
    ("quotes with a missing paper", ["quotes", "--paper", "{dir}/paper.md"], None, "cannot read"),
    ("digitized: unknown figure", ["digitized", "import", "{s}", "--figure", "Fig. 2", "--panel", "p", "--signal", "x",
                                   "--unit", "mm"], "0,1\n1,2\n", "--figure 'Fig. 2'"),
]


def cli_run(args: list[str], cwd: Path, env_extra: dict | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in (paths.DIST_ENV, paths.PAPER_ENV)}
    env.update(env_extra or {})
    command = [sys.executable, "-c", "import sys; from harness.cli.main import main; sys.argv[0] = 'fsmc-harness'; "
               "sys.exit(main())", *args]
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def assert_one_line_exit_2(proc: subprocess.CompletedProcess, message: str, out: Path) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
    assert proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1, proc.stderr
    assert message in proc.stderr, proc.stderr
    assert not out.exists(), sorted(out.rglob("*"))


@pytest.mark.parametrize("label, args, text, message", CASES, ids=[c[0] for c in CASES])
def test_bad_input(tmp_path: Path, label: str, args: list[str], text: str | None, message: str) -> None:
    work = tmp_path / "elsewhere"  # not the repository: the command must not depend on the working directory
    work.mkdir()
    path = tmp_path / "scenario.toml"
    if label == "not UTF-8":
        path.write_bytes(b"[scenario]\nname = \"\xff\xfe\"\n")
    elif text is not None:
        path.write_text(text)
    (tmp_path / "folder.toml").mkdir()
    args = [a.replace("{s}", str(path)).replace("{dir}.toml", str(tmp_path / "folder.toml"))
            .replace("{dir}", str(tmp_path)) for a in args]
    out = tmp_path / "out"
    if args[0] in ("run", "sweep", "validate"):
        args += ["--out", str(out)]
    assert_one_line_exit_2(cli_run(args, work), message, out)


@pytest.mark.parametrize("defect", list(FMU_DEFECTS))
def test_unreadable_fmu(tmp_path: Path, defect: str) -> None:
    dist = tmp_path / "dist"
    dist.mkdir()
    for name in ("fsmc.fmu", "hydraulic_axis.fmu"):
        (dist / name).write_bytes((DIST / name).read_bytes())
    make, message = FMU_DEFECTS[defect]
    make(dist)
    out = tmp_path / "out"
    proc = cli_run(["run", "free_motion", "--dist", str(dist), "--out", str(out)], tmp_path)
    assert_one_line_exit_2(proc, message, out)
    proc = cli_run(["run", "free_motion", "--out", str(out)], tmp_path, {paths.DIST_ENV: str(dist)})  # same by env
    assert_one_line_exit_2(proc, message, out)


def test_missing_fmu_is_rebuilt_with_a_note(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """In the checkout's dist/ a missing FMU is built (saying so on stderr); elsewhere it is bad input.

    ensure_fmus calls build_fmu.build(dist, <checkout>/build): the full build (every model and design, both FMI
    versions, linux64 and win64) that `python build_fmu.py` makes before the suite and tests/conftest.py checks.
    Here the call is recorded (its arguments are asserted) and carried out for those of the two FMUs that
    ensure_fmus needs that are missing, linux64 only, in a scratch build folder: the note, the FMUs written where
    they were missing, the rebuild of one missing FMU and the bad input elsewhere are proved as before, without two
    more full builds (and without writing the checkout's build/ while other tests read it)."""
    import build_fmu

    full_build, calls = build_fmu.build, []

    def build_for_ensure_fmus(dist: Path, build_dir: Path, **options) -> list[Path]:
        calls.append((dist, build_dir, options))
        missing = tuple(m for m in ("fsmc", "hydraulic_axis") if not (dist / f"{m}.fmu").is_file())
        return full_build(dist, tmp_path / "build", models=missing, designs=[])

    monkeypatch.setattr(build_fmu, "build", build_for_ensure_fmus)
    monkeypatch.setattr(build_fmu, "platforms", lambda log=None: [build_fmu.linux64()])
    dist = tmp_path / "dist"
    monkeypatch.setattr(paths, "DEFAULT_DIST", dist)
    monkeypatch.delenv(paths.DIST_ENV, raising=False)
    assert cli.ensure_fmus(dist) == dist
    assert calls == [(dist, paths.build_dir(), {})]
    err = capsys.readouterr().err
    assert err.startswith("note: dist/fsmc.fmu, dist/hydraulic_axis.fmu missing: building") and err.count("\n") == 1
    assert (dist / "fsmc.fmu").is_file() and (dist / "hydraulic_axis.fmu").is_file()
    (dist / "fsmc.fmu").unlink()
    cli.ensure_fmus(dist)
    assert "note: dist/fsmc.fmu missing" in capsys.readouterr().err and (dist / "fsmc.fmu").is_file()
    assert len(calls) == 2
    other = tmp_path / "other"
    other.mkdir()
    with pytest.raises(cli.InputError, match="FMU not found"):
        cli.ensure_fmus(other)


def test_good_run_from_another_directory_with_dist_option(tmp_path: Path) -> None:
    """The same command that works: from a foreign directory, FMUs named by --dist, output in ./out."""
    proc = cli_run(["run", "free_motion_10ms", "--controller", "smc", "--params", "boundary_layer", "--dist",
                    str(DIST)], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "free_motion_10ms_boundary_layer_smc.csv").is_file()


@pytest.mark.parametrize("args", [["run", "free_motion_10ms", "--out", "{file}"],
                                  ["accept", "--controller", str(DIST / "fsmc.fmu"), "--junit", "{file}/x.xml"]])
def test_output_that_cannot_be_written_is_one_line(tmp_path: Path, args: list[str]) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("keep me")
    proc = cli_run([a.replace("{file}", str(blocker)) for a in args], tmp_path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert str(blocker) in proc.stderr and blocker.read_text() == "keep me"
