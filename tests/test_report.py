"""The rendered report of a real (small) validation: every Markdown table well-formed, the command that
reproduces every table, end stops stated from the runs; strict JSON and a unit sidecar for every CSV; the page
report.html in headless Chromium; one progress line per phase off a terminal."""
from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from harness.reproduction.report import PARAMETER_SETS_FILE, cell, run_command, sweep_command, table
from harness.output.results import csv_metadata_path, read_csv_units, read_run_json
from harness.inputs.scenarios import PAPER_SCENARIOS, load_scenario
from harness.reproduction.validate import VARIANTS

ROOT = Path(__file__).resolve().parent.parent
RUNS = 3
_UNESCAPED_PIPE = re.compile(r"(?<!\\)\|")
_SEPARATOR = re.compile(r"^\|(\s*:?-+:?\s*\|)+$")


def markdown_tables(text: str) -> list[list[str]]:
    """Every table of a Markdown text: maximal blocks of lines that start with '|' (after indentation)."""
    tables, current = [], []
    for line in text.splitlines() + [""]:
        if line.strip().startswith("|"):
            current.append(line.strip())
        elif current:
            tables.append(current)
            current = []
    return tables


def cell_counts(rows: list[str]) -> list[int]:
    """Cells per row, splitting at unescaped '|' as GitHub-flavoured Markdown does (also inside code spans)."""
    return [len(_UNESCAPED_PIPE.split(row.strip().strip("|").replace("\\\\", ""))) for row in rows]


def check_table(rows: list[str]) -> None:
    """A table has a header, a separator with one dash cell per header cell, and equal cell counts per row."""
    assert len(rows) >= 2 and _SEPARATOR.match(rows[1]), rows[:2]
    counts = cell_counts(rows)
    assert len(set(counts)) == 1, [(n, row[:120]) for n, row in zip(counts, rows) if n != counts[0]]


def test_the_table_check_catches_an_unescaped_pipe() -> None:
    broken = ["| check | numbers |", "|---|---|", "| oracle | max |x_FMU - x_oracle| = 1e-8 m |"]
    with pytest.raises(AssertionError):
        check_table(broken)
    check_table(table(["check", "numbers"], [["oracle", "max |x_FMU - x_oracle| = 1e-8 m"]]))
    assert cell("`abs(a)|b`") == "`abs(a)\\|b`"


@pytest.fixture(scope="module")
def validated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("validate") / "out"
    proc = subprocess.run([sys.executable, "-m", "harness", "validate", "--runs", str(RUNS), "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc


def test_every_table_of_the_report_is_well_formed(validated) -> None:
    out, _ = validated
    tables = markdown_tables((out / "report.md").read_text())
    assert len(tables) >= len(PAPER_SCENARIOS) + 4  # metrics per scenario, end stops, sweeps, checks, claims
    for rows in tables:
        check_table(rows)


def test_the_report_gives_the_command_of_every_table(validated) -> None:
    out, _ = validated
    text = (out / "report.md").read_text()
    assert f"`{PARAMETER_SETS_FILE}`" in text
    for name in PAPER_SCENARIOS:
        for variant in VARIANTS:
            if name == "free_motion_fine" and variant != "literal":
                continue
            for controller in ("smc", "fsmc"):
                assert f"`{run_command(name, controller, variant)}`" in text, (name, variant, controller)
    seed = load_scenario("digging").sweep.seed
    for variant in VARIANTS:
        for controller in ("smc", "fsmc"):
            command = sweep_command("digging", controller, variant, RUNS, seed)
            assert command == (f"python -m harness sweep digging --controller {controller} --params {variant} "
                               f"--runs {RUNS} --seed {seed}")
            assert f"`{command}`" in text
    assert text.count("Reproduce this table: `python -m harness validate`") == 2  # checks and claims


def test_the_report_says_where_the_piston_hit_an_end_stop(validated) -> None:
    out, _ = validated
    text = (out / "report.md").read_text()
    frame_csv = out / "runs" / "digging_literal_fsmc.csv"
    with frame_csv.open() as fh:
        rows = list(csv.DictReader(fh))
    assert min(float(r["x"]) for r in rows) == 0.0  # the run itself: the piston reaches the lower stop
    sse = read_run_json(out / "runs" / "digging_literal_fsmc.json")["metrics"]["steady_state_error"]
    line = next(ln for ln in text.splitlines() if ln.startswith("- Literal FSMC in `digging`:"))
    assert "drives the piston into the lower end stop" in line
    assert f"steady-state error {sse:.3g} m" in line
    assert "| digging | literal | FSMC |" in text
    sweep_section = text.split("Swept plants that put the piston on an end stop")[1].split("## ")[0]
    for variant in VARIANTS:
        for controller in ("SMC", "FSMC"):
            assert f"- {variant} {controller}: " in sweep_section


def test_json_is_strict_and_every_csv_has_its_units(validated) -> None:
    out, _ = validated

    def reject(token: str) -> None:
        raise ValueError(token)

    documents = sorted(out.rglob("*.json"))
    assert documents
    for path in documents:
        json.loads(path.read_text(), parse_constant=reject)
        assert '"inf"' not in path.read_text(), path
    timings = json.loads((out / "summary.json").read_text())["timings_s"]
    assert {"scenario runs", "sweeps", "figures", "acceptance checks and claims", "total"} <= set(timings)
    infinite = read_run_json(out / "runs" / "free_motion_literal_smc.json")
    assert infinite["metrics"]["settling_time"] == float("inf") and "settling_time" in infinite["never_reached"]
    csvs = sorted(out.rglob("*.csv"))
    assert csvs
    for path in csvs:
        assert csv_metadata_path(path).is_file(), path
        with path.open() as fh:
            header = next(csv.reader(fh))
        units = read_csv_units(path)
        assert list(units) == header and all(units.values()), path


def test_every_figure_of_the_report_exists(validated) -> None:
    out, _ = validated
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", (out / "report.md").read_text())
    # 7 scenarios x 2 parameter sets (free_motion_fine: literal only), 2 sweeps, the sensing table, 4 designs
    assert len(figures) == 13 + 2 + 1 + 4
    for figure in figures:
        assert (out / figure).stat().st_size > 10_000, figure


def test_the_page_of_the_validation_embeds_every_figure_and_loads_in_chromium(validated) -> None:
    """report.html of this validation (tests/test_report_html.py has the checks): self-contained, every figure of
    report.md embedded as the PNG of its file, the summary's counts those of summary.json; in Chromium no
    console error and every figure decoded; a screenshot next to it, out/report.png, for a person to look at."""
    from types import SimpleNamespace

    from test_report_html import check_in_chromium, check_page, check_screenshot, screenshot

    out, _ = validated
    summary = json.loads((out / "summary.json").read_text())
    record = SimpleNamespace(claims=[SimpleNamespace(**c) for c in summary["claims"]],
                             checks=[SimpleNamespace(**c) for c in summary["checks"]])
    page = check_page(out / "report.html", record)
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", (out / "report.md").read_text())
    assert sorted(image["data-file"] for image in page.images) == sorted(figures)
    work = out.parent / "chromium"
    check_in_chromium(out / "report.html", work)
    check_screenshot(screenshot(out / "report.html", out / "report.png", work))


def test_one_progress_line_per_phase_off_a_terminal(validated) -> None:
    _, proc = validated
    assert "\r" not in proc.stderr  # no progress bar is drawn into a log
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("validate:")]
    patterns = [r"validate: scenario runs: 26/26 runs in \d+\.\d s",
                rf"validate: sweeps \(4 x {RUNS} drawn plants, each \+ nominal\): {4 * RUNS}/{4 * RUNS} runs in "
                r"\d+\.\d s",
                r"validate: figures: 15/15 figures in \d+\.\d s",
                r"validate: sensing sensitivity in \d+\.\d s",
                r"validate: design examples in \d+\.\d s",
                r"validate: acceptance checks and claims in \d+\.\d s",
                r"validate: report in \d+\.\d s"]
    assert len(lines) == len(patterns), lines
    for line, pattern in zip(lines, patterns):
        assert re.fullmatch(pattern, line), line
