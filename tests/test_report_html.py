"""report.html in a real browser: headless Chromium loads the page without a console error, every figure
decodes (the page's own self-check, which --dump-dom shows, and independently here from each data URI's PNG),
the summary shows the claim counts of the Validation, nothing is loaded from outside, every link resolves, and a
screenshot is saved (the test's tmp folder and report_html/report.png in the build output folder, .build/ of a
checkout, for a person to look at).

The page is rendered from a small Validation made here (the free-motion step and the digging square for both
controllers with the literal set, one two-plant sweep, two drawn figures, hand-made checks including a failing
one, the claims evaluated on these runs), not from a full validate run: about 10 s instead of minutes. The page
of a real validation is checked in tests/test_report.py, on the validate run that module makes anyway.

Chromium comes from Debian (tests/c/install_tools.sh installs it); without it the tests fail under CI (CI=true)
and are skipped elsewhere, as the other tool-dependent tests are.
"""
from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from collections import Counter
from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path

import pytest

from harness.analysis.endstops import end_stop_contact
from harness.analysis.metrics import compute_metrics
from harness.analysis.sweep import nominal_parameters, run_sweep
from harness.inputs.scenarios import load_scenario
from harness.reproduction.claims import VERDICTS, evaluate_all
from harness.reproduction.evidence import Validation
from harness.reproduction.figures import paper_layout, sweep_envelope
from harness.reproduction.oracle_checks import CheckResult
from harness.reproduction.report_html import PNG_SIGNATURE, esc, png_size, write_html
from harness.reproduction.validate import VARIANTS
from harness.simulation.excavator import DIST, ClosedLoop
from fmu_helpers import BUILD
from test_c_robustness import missing_tool

#: Where the screenshot is kept for a person to look at (the project's build output, not tracked).
KEEP = BUILD / "report_html"
WINDOW = (1366, 900)
#: A string that must come out escaped wherever the page shows it.
HOSTILE = "<script>document.title='injected'</script> & \"quotes\""


# --- reading a page ----------------------------------------------------------------------------------------


@dataclass
class Parsed:
    """What a page holds, as an HTML parser sees it."""

    root: dict[str, str] = field(default_factory=dict)          # attributes of <html>
    images: list[dict[str, str]] = field(default_factory=list)  # attributes of every <img>
    links: list[str] = field(default_factory=list)              # every href
    sources: list[str] = field(default_factory=list)            # every src of another element than <img>
    tags: Counter = field(default_factory=Counter)
    ids: set[str] = field(default_factory=set)
    cards: dict[str, int] = field(default_factory=dict)         # data-verdict -> its count
    checks: dict[str, str] = field(default_factory=dict)        # data-checks-passed / -failed
    figures: list[str] = field(default_factory=list)            # the text of each <figure>
    scripts: list[str] = field(default_factory=list)


class _Parser(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.page = Parsed()
        self._card: str | None = None
        self._count = False
        self._figure: list[str] | None = None
        self._script: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        page = self.page
        page.tags[tag] += 1
        if "id" in a:
            assert a["id"] not in page.ids, f"duplicate id {a['id']!r}"
            page.ids.add(a["id"])
        if tag == "html":
            page.root = a
        elif tag == "img":
            page.images.append(a)
        elif "src" in a:
            page.sources.append(a["src"])
        if "href" in a:
            page.links.append(a["href"])
        if "data-verdict" in a:
            self._card = a["data-verdict"]
        if "data-checks-passed" in a:
            page.checks = {k: a[k] for k in ("data-checks-passed", "data-checks-failed")}
        if tag == "span" and "count" in a.get("class", "").split() and self._card is not None:
            self._count = True
        if tag == "figure":
            self._figure = []
        if tag == "script":
            self._script = []

    def handle_endtag(self, tag: str) -> None:
        if tag == "figure" and self._figure is not None:
            self.page.figures.append("".join(self._figure))
            self._figure = None
        if tag == "script" and self._script is not None:
            self.page.scripts.append("".join(self._script))
            self._script = None

    def handle_data(self, data: str) -> None:
        if self._count:
            self.page.cards[self._card] = int(data)
            self._count, self._card = False, None
        if self._figure is not None:
            self._figure.append(data)
        if self._script is not None:
            self._script.append(data)


def parse(text: str) -> Parsed:
    parser = _Parser()
    parser.feed(text)
    parser.close()
    return parser.page


def decode_png(src: str) -> bytes:
    """The PNG of a data URI; fails unless it is strict base64 of a PNG whose header gives a size."""
    prefix = "data:image/png;base64,"
    assert src.startswith(prefix), src[:60]
    data = base64.b64decode(src[len(prefix):], validate=True)
    assert data.startswith(PNG_SIGNATURE) and png_size(data), "not a PNG with a size in its IHDR"
    assert data.rstrip(b"\0").endswith(b"IEND\xaeB`\x82"), "the PNG is cut short (no IEND chunk)"
    return data


def check_page(path: Path, val: Validation) -> Parsed:
    """Every check that needs no browser: self-contained, every figure a decodable PNG equal to its file and
    with its command, every link resolving, the summary's counts those of the Validation."""
    text = path.read_text(encoding="utf-8")
    page = parse(text)
    folder = path.parent
    # self-contained: no external resource, no stylesheet or script file, no framework
    assert not page.sources and page.tags["link"] == 0 and page.tags["iframe"] == 0
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:|//|file:)""", text, re.I)
    assert "@import" not in text and "url(" not in text
    assert page.tags["script"] <= 2 and all(len(s) < 4000 for s in page.scripts)
    for image in page.images:
        data = decode_png(image["src"])
        width, height = png_size(data)
        assert (image["width"], image["height"]) == (str(width), str(height))
        assert data == (folder / image["data-file"]).read_bytes(), image["data-file"]
    for figure in page.figures:  # every figure (drawn or noted as missing) with the command that reproduces it
        assert "Reproduce:" in figure and "python " in figure, figure[:200]
    for href in page.links:
        if href.startswith("#"):
            assert href[1:] in page.ids, href
        else:
            assert not re.match(r"[a-z]+:", href) and (folder / href).is_file(), href
    counts = Counter(c.verdict for c in val.claims)
    assert set(counts) <= set(VERDICTS)
    assert page.cards == {v: counts.get(v, 0) for v in VERDICTS}
    passed = sum(c.passed for c in val.checks)
    assert page.checks == {"data-checks-passed": str(passed), "data-checks-failed": str(len(val.checks) - passed)}
    for claim in val.claims:
        assert f"claim-{claim.id}" in page.ids
    return page


# --- Chromium ----------------------------------------------------------------------------------------------


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if path := shutil.which(name):
            return path
    missing_tool("headless Chromium is not installed (Debian: chromium)")
    raise AssertionError("unreachable")


@dataclass
class Loaded:
    """A page as Chromium loaded it: its DOM after the load event and the console messages it logged."""

    dom: str
    console: list[str]
    root: dict[str, str]


def load(path: Path, work: Path) -> Loaded:
    """Open `path` in headless Chromium and dump its DOM once loaded; console messages come from its log."""
    work.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                           f"--user-data-dir={work / 'profile'}", "--enable-logging=stderr", "--v=0",
                           "--virtual-time-budget=10000", "--dump-dom", path.resolve().as_uri()],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0 and "<html" in proc.stdout, proc.stderr[-3000:]
    console = [line for line in proc.stderr.splitlines() if re.search(r":CONSOLE[:(]", line)]
    return Loaded(proc.stdout, console, parse(proc.stdout).root)


def screenshot(path: Path, png: Path, work: Path, window: tuple[int, int] = WINDOW) -> Path:
    work.mkdir(parents=True, exist_ok=True)
    png.parent.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                           "--hide-scrollbars", f"--user-data-dir={work / 'profile'}", f"--screenshot={png}",
                           f"--window-size={window[0]},{window[1]}", path.resolve().as_uri()],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0 and png.is_file(), proc.stderr[-3000:]
    return png


def check_in_chromium(path: Path, work: Path) -> Loaded:
    """The page loads without a console message, and its self-check found every figure decoded, no error."""
    return check_loaded(load(path, work), path)


def check_loaded(loaded: Loaded, path: Path) -> Loaded:
    page = parse(path.read_text(encoding="utf-8"))
    assert loaded.console == [], loaded.console
    assert loaded.root.get("data-checked") == "1", "the page's self-check did not run"
    assert json.loads(loaded.root["data-errors"]) == []
    assert loaded.root["data-images"] == loaded.root["data-images-decoded"] == str(len(page.images))
    return loaded


def check_screenshot(png: Path) -> None:
    from PIL import Image

    with Image.open(png) as image:
        assert image.size == WINDOW
        colours = image.convert("RGB").getcolors(maxcolors=1 << 16)
        assert colours is None or len(colours) > 50, "the screenshot is (nearly) blank"


# --- a small validation ------------------------------------------------------------------------------------


def small_validation(folder: Path) -> Validation:
    """A Validation of a few short runs, with the files validate would have written for them in `folder`."""
    val = Validation()
    val.stroke = nominal_parameters(("L",))["L"]
    with ClosedLoop(DIST) as loop:
        for name in ("free_motion", "digging"):
            scenario = load_scenario(name)
            for controller in ("smc", "fsmc"):
                frame = loop.run(scenario, controller, controller_params=VARIANTS["literal"]).frame
                key = (name, "literal", controller)
                val.metrics[key], val.frames[key] = compute_metrics(frame), frame
                val.contacts[key] = end_stop_contact(frame["time"].to_numpy(), frame["x"].to_numpy(), val.stroke)
                (folder / "runs").mkdir(parents=True, exist_ok=True)
                frame.to_csv(folder / "runs" / f"{name}_literal_{controller}.csv", index=False)
    res = run_sweep(load_scenario("digging"), "fsmc", runs=2, jobs=1, controller_params=VARIANTS["boundary_layer"],
                    progress=False)
    val.sweeps[("boundary_layer", "fsmc")] = res
    res.runs.to_csv(folder / "runs" / "sweep_digging_boundary_layer_fsmc_runs.csv", index=False)
    paper_layout({c.upper(): val.frames[("free_motion", "literal", c)] for c in ("smc", "fsmc")},
                 "free motion (literal)", folder / "figures" / "free_motion_literal.png", zoom=True)
    sweep_envelope([res], "digging, boundary layer", folder / "figures" / "sweep_digging_boundary_layer.png")
    # figures/digging_literal.png is not drawn: the page says it is missing
    shutil.copy(folder / "figures" / "sweep_digging_boundary_layer.png", folder / "figures" / "design_example.png")
    val.checks = [CheckResult("closed loop vs oracle (x)", True, "max |x_FMU - x_oracle| = 7.6e-08 m",
                              notes=["a note with `code` and a | pipe"]),
                  CheckResult(f"a failing check {HOSTILE}", False, "2 > 1")]
    val.designs = "\n".join(["## Section II as a product: the design examples", "", "### An example", "",
                             "| controller | settling_time [s] | note |", "| --- | --- | --- |",
                             "| SMC | 0.671 | `a\\|b` |", "",
                             "![example](figures/design_example.png)", "",
                             "Reproduce: `python -m harness run-design example`."])
    val.incomplete = [f"digging/boundary_layer/smc: {HOSTILE}"]
    val.claims = evaluate_all(val)
    val.timings["total"] = 1.0
    return val


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Validation]:
    folder = tmp_path_factory.mktemp("report_html") / "out"
    val = small_validation(folder)
    return write_html(val, folder), val


def test_the_page_is_self_contained_and_its_summary_counts_the_claims(rendered) -> None:
    path, val = rendered
    page = check_page(path, val)
    assert len(page.images) == 3  # the three figures drawn; the others are notes
    assert sum("is missing" in f for f in page.figures) == 1  # figures/digging_literal.png, not drawn
    assert {"summary", "claims", "robustness", "study", "designs", "incomplete-runs"} <= page.ids
    verdicts = Counter(c.verdict for c in val.claims)
    assert len(verdicts) >= 2, verdicts  # the small validation gives more than one verdict
    text = path.read_text(encoding="utf-8")
    assert HOSTILE not in text and esc(HOSTILE) in text
    assert "runs/sweep_digging_boundary_layer_fsmc_runs.csv" in page.links
    assert "<code>a|b</code>" in text  # a Markdown table's escaped pipe inside code


def test_the_page_loads_in_chromium_without_errors(rendered) -> None:
    chromium()  # skip (or fail under CI) first
    path, val = rendered
    work = path.parent.parent / "chromium"
    loaded = check_in_chromium(path, work)
    counts = Counter(c.verdict for c in val.claims)
    assert parse(loaded.dom).cards == {v: counts.get(v, 0) for v in VERDICTS}  # as the browser shows them
    png = screenshot(path, path.parent.parent / "report.png", work)
    check_screenshot(png)
    KEEP.mkdir(parents=True, exist_ok=True)
    shutil.copy(png, KEEP / "report.png")


def test_the_checks_catch_a_broken_figure_and_a_script_error(rendered) -> None:
    """What breaks the checks: a figure that is no PNG (the browser cannot decode it: the page's self-check and
    Python both say so), a PNG cut short (the browser still shows its top part: only Python's check finds it)
    and a script error (in Chromium's console log and in the self-check)."""
    chromium()
    path, val = rendered
    text = path.read_text(encoding="utf-8")
    first, second = (image["src"] for image in parse(text).images[:2])
    garbage = "data:image/png;base64," + base64.b64encode(b"not a PNG at all").decode()
    cut = second[:len("data:image/png;base64,") + 200]
    with pytest.raises(AssertionError, match="not a PNG"):
        decode_png(garbage)
    with pytest.raises(AssertionError, match="cut short"):
        decode_png(cut)
    text = text.replace(first, garbage, 1).replace(second, cut, 1)
    bad = path.with_name("broken.html")
    bad.write_text(text.replace("</main>", "<script>not_defined_anywhere();</script></main>", 1), encoding="utf-8")
    with pytest.raises(AssertionError):
        check_page(bad, val)
    loaded = load(bad, path.parent.parent / "chromium-broken")
    assert any("not_defined_anywhere" in line for line in loaded.console), loaded.console
    errors = json.loads(loaded.root["data-errors"])
    assert any("not_defined_anywhere" in e for e in errors), errors
    assert any(e.startswith(("figure not decoded", "figure failed to load")) for e in errors), errors
    assert int(loaded.root["data-images-decoded"]) == int(loaded.root["data-images"]) - 1  # the garbage one
    with pytest.raises(AssertionError):
        check_loaded(loaded, bad)
