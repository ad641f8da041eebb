"""The command line starts fast: building its parser (every `fsmc-harness` call, `--help`, a bad option) imports
none of the heavy packages (numpy, scipy, pandas, fmpy, matplotlib, pydantic); the commands import what they need
when they run. Each check runs in a fresh interpreter, so that what this test process imported does not count."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("numpy", "scipy", "pandas", "fmpy", "matplotlib", "pydantic")


def imported_after(code: str) -> dict:
    """Run `code` in a fresh interpreter (the checkout first on sys.path); return {'heavy': the HEAVY packages in
    sys.modules afterwards, 'out': what the code put in the name `out`}."""
    script = (f"import sys, json\nsys.path.insert(0, {str(ROOT)!r})\nout = None\n{code}\n"
              f"print(json.dumps({{'heavy': [m for m in {HEAVY!r} if m in sys.modules], 'out': out}}))")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def test_parser_and_every_help_import_no_heavy_package() -> None:
    """The parser, the top-level help and the help of every command but `study` (whose --variants list comes from
    harness.study.space, imported when that help is printed)."""
    result = imported_after(
        "from harness.cli.main import build_parser\n"
        "parser = build_parser()\n"
        "parser.format_help()\n"
        "sub = next(a for a in parser._actions if a.dest == 'command')\n"
        "out = sorted(sub.choices)\n"
        "for name, command in sub.choices.items():\n"
        "    command.format_usage()\n"
        "    if name != 'study':\n"
        "        command.format_help()\n")
    assert result["heavy"] == []
    assert {"run", "sweep", "validate", "design", "study", "list", "linearize"} <= set(result["out"])


@pytest.mark.parametrize("argv, code", [(["validate", "--jobs", "0"], 2), (["run", "--controler", "smc"], 2),
                                        (["study", "--runs", "0"], 2), (["--help"], 0)])
def test_bad_option_exits_before_any_heavy_import(argv: list[str], code: int) -> None:
    """An option argparse rejects (and --help) exits with its code having imported none of HEAVY."""
    result = imported_after(
        "from harness.cli.main import main\n"
        "import contextlib, io\n"
        "with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        f"        main({argv!r})\n"
        "    except SystemExit as exc:\n"
        "        out = exc.code\n")
    assert result == {"heavy": [], "out": code}


def test_study_variants_come_from_the_study_space() -> None:
    """--variants is not read when the parser is built, but its default and its help are still every variant of
    harness.study.space.VARIANTS (a new variant needs no change in cli/)."""
    from harness.cli.main import build_parser
    from harness.study import space

    parser = build_parser()
    assert parser.parse_args(["study"]).variants == ",".join(space.VARIANTS)
    assert parser.parse_args(["study", "--variants", "smc"]).variants == "smc"
    sub = next(a for a in parser._actions if a.dest == "command")
    text = " ".join(sub.choices["study"].format_help().split())
    assert "comma-separated subset of " + ", ".join(space.VARIANTS) in text
