"""report.html: the reproduction report as one self-contained page, written by `python -m harness validate` next
to report.md and rendered from the same Validation and the same parts of report.py.

The page has no external resource: the figures are embedded as base64 PNG data URIs, the style is inline, and
the only script is a few inline lines (a self-check that records script errors and figures that do not decode
in attributes of <html>, and click-to-zoom on a figure). Links point only into the output folder (the CSVs in
runs/, relative to the page) and to anchors of the page. Every text is escaped with html.escape; Markdown-inline
cells of the shared tables (code spans, bold, <br>) become the matching elements, and the sections kept as
Markdown (sensing, the study, the design examples) go through the small converter below, which knows the
subset the harness writes: headings, paragraphs, bullet lists, pipe tables, images and fenced code.

Top of the page: the claim counts per verdict (claims.VERDICTS) and the acceptance checks passed and failed.
"""
from __future__ import annotations

import base64
import html
import re
import struct
from pathlib import Path
from typing import TYPE_CHECKING

from harness.inputs.scenarios import PAPER_SCENARIOS, load_scenario
from harness.output.results import atomic_write
from harness.reproduction import report as md

if TYPE_CHECKING:
    from harness.reproduction.evidence import Validation

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: CSS class of each verdict (its colour).
VERDICT_CLASS = {"reproduced": "good", "reproduced with other parameters only": "partial",
                 "not reproduced": "bad", "not evaluated": "none"}
#: What each verdict means, shown under its count.
VERDICT_TEXT = {"reproduced": "with the paper's own design at its sample periods",
                "reproduced with other parameters only": "with a boundary layer or a 10 us sample period only",
                "not reproduced": "held in no setting",
                "not evaluated": "not testable from the runs"}


def esc(text: object) -> str:
    """Text escaped for HTML (element content and quoted attribute values)."""
    return html.escape(str(text), quote=True)


class Html(str):
    """Text that is HTML already (a table cell made here): inline() leaves it as it is."""


def inline(text: object) -> str:
    """Markdown-inline text as HTML: escaped, `code` spans as <code>, **bold** as <strong>, <br> kept as a line
    break, and the table escape \\| as |. An unmatched backquote stays a backquote. Html passes unchanged."""
    if isinstance(text, Html):
        return text
    parts = str(text).replace("\\|", "|").split("`")
    if len(parts) % 2 == 0:  # an odd number of backquotes: the last one opens nothing
        parts[-2:] = [parts[-2] + "`" + parts[-1]]
    out = []
    for i, part in enumerate(parts):
        if i % 2:
            out.append(f"<code>{esc(part)}</code>")
        else:
            text_html = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", esc(part))
            out.append(re.sub(r"&lt;br\s*/?&gt;", "<br>", text_html))
    return "".join(out)


def png_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR chunk, or None if `data` is not a PNG."""
    if len(data) < 24 or not data.startswith(PNG_SIGNATURE) or data[12:16] != b"IHDR":
        return None
    width, height = struct.unpack(">II", data[16:24])
    return (width, height) if width > 0 and height > 0 else None


def data_uri(data: bytes) -> str:
    """A PNG as a data URI."""
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


class Page:
    """What one page needs while it is rendered: the output folder (figures read from it, links checked
    against it) and the ids given out so far."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.ids: set[str] = set()

    def anchor(self, text: str) -> str:
        """A new id for an element, from its text."""
        base = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:60] or "section"
        name, n = base, 2
        while name in self.ids:
            name, n = f"{base}-{n}", n + 1
        self.ids.add(name)
        return name

    def link(self, path: str, text: str | None = None) -> str:
        """A link to a file of the output folder (relative to the page), or the path as code if it is missing."""
        if not (self.folder / path).is_file():
            return f"<code>{esc(path)}</code> (missing)"
        return f'<a href="{esc(path)}">{esc(text or Path(path).name)}</a>'

    def figure(self, src: str, alt: str, caption: str = "") -> str:
        """A figure of the output folder embedded as a data URI, with its caption (HTML); a note where the file
        is missing or not a PNG."""
        path = self.folder / src
        data = path.read_bytes() if path.is_file() else b""
        size = png_size(data)
        if size is None:
            body = f'<p class="missing">Figure <code>{esc(src)}</code> is {"not a PNG" if data else "missing"}.</p>'
        else:
            body = (f'<img src="{data_uri(data)}" alt="{esc(alt)}" width="{size[0]}" height="{size[1]}" '
                    f'data-file="{esc(src)}" title="click to zoom">')
        return (f'<figure id="{self.anchor("fig-" + Path(src).stem)}">{body}'
                f"<figcaption>{caption}</figcaption></figure>")

    def table(self, header: list[str], rows: list[list[object]], cls: str = "",
              below: tuple[str, ...] = ()) -> str:
        """A table of Markdown-inline cells, in a box that scrolls sideways when it is too wide. The columns
        named in `below` (a command, links) are shown under each row, across the table, as "name: cell"."""
        keep = [i for i, h in enumerate(header) if h not in below]
        under = [i for i, h in enumerate(header) if h in below]
        head = "".join(f"<th>{inline(header[i])}</th>" for i in keep)
        body = []
        for row in rows:
            body.append("<tr" + (' class="above"' if under else "") + ">"
                        + "".join(f"<td>{inline(row[i])}</td>" for i in keep) + "</tr>")
            if under:
                body.append(f'<tr class="below"><td colspan="{len(keep)}">' + " &middot; ".join(
                    f"{esc(header[i])}: {inline(row[i])}" for i in under) + "</td></tr>")
        return (f'<div class="table-wrap"><table class="{esc(cls)}"><thead><tr>{head}</tr></thead>'
                f"<tbody>{''.join(body)}</tbody></table></div>")

    def markdown(self, text: str | list[str], captions: dict[str, str] | None = None) -> str:
        """The Markdown subset the harness writes as HTML. An image becomes a figure; its caption is
        captions[src] (HTML) if given, and a paragraph right after it that starts with "Reproduce" joins it."""
        lines = text.splitlines() if isinstance(text, str) else [l for t in text for l in t.split("\n")]
        captions = captions or {}
        out: list[str] = []
        i, n = 0, len(lines)

        def next_nonblank(j: int) -> int:
            while j < n and not lines[j].strip():
                j += 1
            return j

        while i < n:
            line, s = lines[i], lines[i].strip()
            if not s:
                i += 1
            elif s.startswith("```"):
                j = i + 1
                while j < n and not lines[j].strip().startswith("```"):
                    j += 1
                out.append("<pre><code>" + esc("\n".join(lines[i + 1:j])) + "</code></pre>")
                i = j + 1
            elif (m := re.fullmatch(r"(#{1,6})\s+(.*)", s)) and not line.startswith(" "):
                level = min(len(m.group(1)), 6)
                out.append(f'<h{level} id="{self.anchor(m.group(2))}">{inline(m.group(2))}</h{level}>')
                i += 1
            elif s.startswith("|"):
                j = i
                while j < n and lines[j].strip().startswith("|"):
                    j += 1
                rows = [_cells(r) for r in lines[i:j]]
                if len(rows) >= 2 and all(re.fullmatch(r":?-+:?", c) for c in rows[1]):
                    out.append(self.table(rows[0], rows[2:]))
                else:
                    out.append(self.table(rows[0], rows[1:]))
                i = j
            elif m := re.fullmatch(r"!\[([^\]]*)\]\(([^)\s]+)\)", s):
                alt, src = m.groups()
                caption = captions.get(src, esc(alt))
                j = next_nonblank(i + 1)
                if j < n and lines[j].strip().startswith("Reproduce"):
                    k = j
                    while k < n and lines[k].strip() and not _starts_block(lines[k]):
                        k += 1
                    caption += "<br>" + inline(" ".join(l.strip() for l in lines[j:k]))
                    i = k
                else:
                    i += 1
                out.append(self.figure(src, alt, caption))
            elif s.startswith("- "):
                items: list[str] = []
                while i < n:
                    line, s = lines[i], lines[i].strip()
                    if s.startswith("- ") and not line.startswith("  "):
                        items.append(s[2:])
                    elif s and line.startswith(" ") and not s.startswith("|") and items:
                        items[-1] += " " + s
                    elif not s and (j := next_nonblank(i)) < n and lines[j].startswith("- "):
                        pass
                    else:
                        break
                    i += 1
                out.append("<ul>" + "".join(f"<li>{inline(item)}</li>" for item in items) + "</ul>")
            else:
                j = i
                while j < n and lines[j].strip() and (j == i or not _starts_block(lines[j])):
                    j += 1
                out.append("<p>" + inline(" ".join(l.strip() for l in lines[i:j])) + "</p>")
                i = j
        return "\n".join(out)


def _starts_block(line: str) -> bool:
    s = line.strip()
    return (s.startswith(("|", "- ", "```", "![")) or bool(re.match(r"#{1,6}\s", s))) and not line.startswith("  ")


def _cells(row: str) -> list[str]:
    """The cells of a Markdown table row, split at unescaped | (the escapes are undone by inline())."""
    s = row.strip()
    s = s[1:] if s.startswith("|") else s
    s = s[:-1] if s.endswith("|") and not s.endswith("\\|") else s
    return [c.strip() for c in re.split(r"(?<!\\)\|", s)]


def _section(id_: str, title: str, body: str) -> str:
    return f'<section id="{id_}"><h2>{esc(title)}</h2>\n{body}\n</section>'


def _md_section(page: Page, id_: str, text: str | list[str], captions: dict[str, str] | None = None) -> str:
    """A section kept as Markdown whose first line is its `## heading`."""
    return f'<section id="{id_}">\n{page.markdown(text, captions)}\n</section>'


def _commands(items: list[tuple[str, str]]) -> str:
    """Commands as a list: (label, command)."""
    return '<ul class="commands">' + "".join(
        f"<li>{esc(label)}: <code>{esc(cmd)}</code></li>" for label, cmd in items) + "</ul>"


def _summary(page: Page, val: "Validation") -> str:
    """The claim counts per verdict, the checks passed and failed, and which claims have which verdict."""
    verdicts = md.by_verdict(val)
    passed = [c for c in val.checks if c.passed]
    failed = [c for c in val.checks if not c.passed]
    cards = "".join(
        f'<div class="card {VERDICT_CLASS.get(v, "none")}" data-verdict="{esc(v)}">'
        f'<span class="count">{len(claims)}</span><span class="label">{esc(v)}</span>'
        f'<span class="hint">{esc(VERDICT_TEXT.get(v, ""))}</span></div>'
        for v, claims in verdicts.items())
    checks = (f'<div class="card {"bad" if failed else "good"} checks" data-checks-passed="{len(passed)}" '
              f'data-checks-failed="{len(failed)}"><span class="count">{len(passed)}/{len(val.checks)}</span>'
              f'<span class="label">acceptance checks pass</span><span class="hint">'
              + (f"{len(failed)} failed: " + esc(", ".join(c.name for c in failed)) if failed
                 else "numerics against the oracle, physics against ideal sliding") + "</span></div>")
    lists = "".join(
        f'<li><span class="chip {VERDICT_CLASS.get(v, "none")}">{esc(v)}</span> '
        + ", ".join(f'<a href="#claim-{esc(c.id)}">{esc(c.id)}</a>' for c in claims) + "</li>"
        for v, claims in verdicts.items() if claims)
    incomplete = (f'<p class="warning">{len(val.incomplete)} run{"s" if len(val.incomplete) > 1 else ""} did not '
                  'complete: see '
                  '<a href="#incomplete-runs">Incomplete runs</a>.</p>' if val.incomplete else "")
    sweeps = ", ".join(page.link(f"runs/{md.sweep_stem(res, v, c)}_runs.csv", f"{v} {c.upper()}")
                       for (v, c), res in val.sweeps.items())
    see = ('<p class="see">Behind the verdicts: <a href="#results">every scenario run</a> with its figure, command '
           f'and CSV; <a href="#robustness">the robustness sweeps</a>' + (f" (runs: {sweeps})" if sweeps else "")
           + '; <a href="#study">the design-space study</a>.</p>')
    return (f'<section id="summary" class="summary"><h2>What reproduces</h2>'
            f'<p>{len(val.claims)} claims of the paper, evaluated on the runs below; '
            f'{len(val.checks)} acceptance checks of the numerics.</p>'
            f'<div class="cards">{cards}{checks}</div>{incomplete}<ul class="verdicts">{lists}</ul>{see}</section>')


def _contents(sections: list[tuple[str, str]]) -> str:
    return '<nav class="contents"><strong>Contents</strong> ' + " ".join(
        f'<a href="#{id_}">{esc(title)}</a>' for id_, title in sections) + "</nav>"


def _setting_cell(outcome, setting: str) -> str:
    holds, text = outcome.holds.get(setting), outcome.results.get(setting, "-")
    if holds is True:
        return '<td class="cell good">holds</td>'
    if holds is False:
        return '<td class="cell bad">fails</td>'
    if text.strip() == "-":
        return '<td class="cell none" title="not evaluated at this setting">&ndash;</td>'
    return '<td class="cell none">n/a</td>'


def _claims(page: Page, val: "Validation") -> str:
    """The claims table: a verdict per setting, and behind a click the quote, the predicate and the numbers."""
    if not val.claims:
        return "<p>No claims were evaluated.</p>"
    settings = list(val.claims[0].results)
    head = "<th>claim</th>" + "".join(f"<th>{esc(s)}</th>" for s in settings) + "<th>verdict</th>"
    rows = []
    for c in val.claims:
        page.ids.add(f"claim-{c.id}")
        predicate = (inline(c.predicate) if "`" in c.predicate or c.predicate.startswith("not testable")
                     else f"<code>{esc(c.predicate)}</code>")
        numbers = "".join(f"<tr><th>{esc(s)}</th><td>{inline(c.results[s])}</td></tr>"
                          for s in settings if c.results.get(s, "-").strip() != "-")
        rows.append(
            f'<tr id="claim-{esc(c.id)}" class="claim"><td class="claim-id">{esc(c.id)}</td>'
            + "".join(_setting_cell(c, s) for s in settings)
            + f'<td><span class="chip {VERDICT_CLASS.get(c.verdict, "none")}">{esc(c.verdict)}</span></td></tr>'
            f'<tr class="detail"><td colspan="{len(settings) + 2}"><details><summary>quote, predicate and numbers'
            f'</summary><blockquote>&ldquo;{esc(c.quote)}&rdquo;<cite>{esc(c.location)}</cite></blockquote>'
            f"<p><strong>Predicate:</strong> {predicate}</p>"
            + (f'<table class="numbers">{numbers}</table>' if numbers else "") + "</details></td></tr>")
    return (f'<div class="table-wrap"><table class="claims"><thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(rows)}</tbody></table></div>")


def _scenarios(page: Page, val: "Validation") -> str:
    """Per scenario: source, metrics, and each figure with the commands of its runs and links to their CSVs."""
    parts = [page.markdown([md.FIGURES_TEXT])]
    for name in PAPER_SCENARIOS:
        scenario = load_scenario(name)
        parts.append(page.markdown(md.scenario_intro(name)))
        columns = md.metrics_columns(val, name)
        if not columns:
            parts.append("<p>No complete run of this scenario in this validation.</p>")
            continue
        parts.append(page.table(*md.metrics_table_data(val, name), cls="metrics"))
        drawn = md.scenario_figures(val, name)
        for variant in drawn:
            runs = [(v, c) for v, c in columns if v == variant]
            caption = (f"{esc(scenario.title)} ({esc(variant)}). Reproduce: "
                       + "; ".join(f"{esc(c.upper())} <code>{esc(md.run_command(name, c, v))}</code>"
                                   for v, c in runs)
                       + ". Data: " + ", ".join(page.link(f"runs/{name}_{v}_{c}.csv") for v, c in runs) + ".")
            parts.append(page.figure(f"figures/{name}_{variant}.png", f"{name} {variant}", caption))
        rest = [(v, c) for v, c in columns if v not in drawn]
        if rest:
            parts.append("<p>Reproduce a column:</p>" + _commands(
                [(f"{c.upper()} {v}", md.run_command(name, c, v)) for v, c in rest]))
    return "\n".join(parts)


def _robustness(page: Page, val: "Validation") -> str:
    """The sweeps: the table with links to each sweep's CSVs, the plants on an end stop, the envelopes."""
    header = [*md.SWEEP_HEADER, "data"]
    rows = []
    for row, ((variant, controller), res) in zip(md.sweep_rows(val), val.sweeps.items()):
        stem = md.sweep_stem(res, variant, controller)
        rows.append([*row, Html(f"{page.link(f'runs/{stem}_runs.csv', 'runs')}, "
                                f"{page.link(f'runs/{stem}_envelope.csv', 'envelope')}")])
    table = page.table(header, rows, cls="sweeps", below=("reproduce", "data"))
    parts = [page.markdown([md.robustness_intro(val)]), table,
             page.markdown([md.SWEEP_STOPS_INTRO, "", *md.sweep_stop_lines(val)]),
             page.markdown([md.SWEEP_WORST_INTRO, "", *md.sweep_worst_lines(val)])]
    for variant in md.SWEEP_FIGURES:
        sweeps = [(c, res) for (v, c), res in val.sweeps.items() if v == variant]
        if not sweeps:  # validate draws no envelope for a parameter set without a sweep
            continue
        caption = (f"Sweep envelopes, {esc(variant)}. Reproduce: " + "; ".join(
            f"{esc(c.upper())} <code>{esc(md.sweep_command(res.scenario, c, variant, len(res.runs), res.seed))}"
            "</code>" for c, res in sweeps) + ". Data: " + ", ".join(
            page.link(f"runs/{md.sweep_stem(res, variant, c)}_runs.csv") for c, res in sweeps) + ".")
        parts.append(page.figure(f"figures/sweep_digging_{variant}.png", f"sweep {variant}", caption))
    return "\n".join(parts)


def _end_stops(page: Page, val: "Validation") -> str:
    """The scenario runs that touched an end stop, the command of each under its row."""
    rows = md.end_stop_rows(val)
    table = page.table(md.END_STOP_HEADER, rows, below=("reproduce",)) if rows else f"<p>{esc(md.NO_END_STOP)}</p>"
    return page.markdown([md.end_stops_intro(val)]) + table


def _checks(page: Page, val: "Validation") -> str:
    """The acceptance checks, pass or FAIL as a coloured mark, the informational notes behind a click."""
    chips = {"pass": Html('<span class="chip good">pass</span>'),
             "**FAIL**": Html('<span class="chip bad">FAIL</span>')}
    rows = [[name, chips.get(result, result), numbers] for name, result, numbers in md.checks_rows(val)]
    return (page.markdown([md.CHECKS_INTRO]) + page.table(md.CHECKS_HEADER, rows, cls="checks")
            + "<details><summary>Informational comparisons and digitized traces</summary>"
            + page.markdown(md.checks_notes(val)) + "</details>")


#: The report's own CSS: a readable column on a laptop screen, tables that wrap or scroll sideways.
CSS = """
:root { --good: #1a7f37; --good-bg: #dafbe1; --partial: #9a6700; --partial-bg: #fff8c5; --bad: #cf222e;
  --bad-bg: #ffebe9; --none: #57606a; --none-bg: #eaeef2; --line: #d0d7de; --muted: #57606a; }
* { box-sizing: border-box; }
html { font-size: 16px; }
body { margin: 0; font: 1rem/1.55 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
  color: #1f2328; background: #f6f8fa; }
main { max-width: 1180px; margin: 0 auto; padding: 1.5rem 2rem 4rem; background: #fff;
  box-shadow: 0 0 0 1px var(--line); min-height: 100vh; }
h1 { font-size: 1.75rem; line-height: 1.25; margin: 0.5rem 0 0.75rem; }
h2 { font-size: 1.4rem; margin: 2.5rem 0 0.75rem; padding-bottom: 0.3rem; border-bottom: 1px solid var(--line); }
h3 { font-size: 1.15rem; margin: 2rem 0 0.5rem; }
h4, h5 { font-size: 1rem; margin: 1.5rem 0 0.5rem; }
p, li { max-width: 75em; }
a { color: #0969da; }
code { font: 0.86em/1.4 ui-monospace, "SFMono-Regular", "DejaVu Sans Mono", Menlo, monospace;
  background: #eff1f3; padding: 0.1em 0.3em; border-radius: 4px; overflow-wrap: break-word; }
pre { background: #eff1f3; padding: 0.75rem; overflow-x: auto; border-radius: 6px; }
pre code { background: none; padding: 0; }
.table-wrap { overflow-x: auto; margin: 0.75rem 0 1rem; }
table { border-collapse: collapse; font-size: 0.86rem; line-height: 1.4; }
th, td { border: 1px solid var(--line); padding: 0.3rem 0.5rem; text-align: left; vertical-align: top;
  overflow-wrap: break-word; }
thead th { background: #f6f8fa; position: sticky; top: 0; }
tbody tr:nth-child(even) td { background: #fbfcfd; }
td code { font-size: 0.95em; }
table.metrics td:nth-child(n+3) { text-align: right; white-space: nowrap; }
figure { margin: 1.25rem 0; padding: 0.5rem; border: 1px solid var(--line); border-radius: 6px; overflow-x: auto; }
figure img { display: block; max-width: 100%; height: auto; margin: 0 auto; cursor: zoom-in; }
figure.zoom img { max-width: none; cursor: zoom-out; }
figcaption { font-size: 0.86rem; color: var(--muted); margin-top: 0.4rem; }
.missing, .warning { color: var(--bad); font-weight: 600; }
.summary { background: #f6f8fa; border: 1px solid var(--line); border-radius: 8px; padding: 0.5rem 1.25rem 1rem; }
.summary h2 { margin-top: 0.5rem; border: none; }
.cards { display: flex; flex-wrap: wrap; gap: 0.75rem; margin: 0.75rem 0; }
.card { flex: 1 1 11rem; border-radius: 8px; padding: 0.6rem 0.8rem; border: 1px solid var(--line); background: #fff;
  display: flex; flex-direction: column; border-left-width: 6px; }
.card .count { font-size: 2rem; font-weight: 700; line-height: 1.1; }
.card .label { font-weight: 600; }
.card .hint { font-size: 0.8rem; color: var(--muted); }
.card.good { border-left-color: var(--good); } .card.good .count { color: var(--good); }
.card.partial { border-left-color: var(--partial); } .card.partial .count { color: var(--partial); }
.card.bad { border-left-color: var(--bad); } .card.bad .count { color: var(--bad); }
.card.none { border-left-color: var(--none); } .card.none .count { color: var(--none); }
.chip { display: inline-block; padding: 0 0.45em; border-radius: 1em; font-size: 0.85em; font-weight: 600;
  white-space: nowrap; }
.chip.good, td.good { background: var(--good-bg); color: var(--good); }
.chip.partial { background: var(--partial-bg); color: var(--partial); }
.chip.bad, td.bad { background: var(--bad-bg); color: var(--bad); }
.chip.none, td.none { background: var(--none-bg); color: var(--none); }
ul.verdicts { padding-left: 1.2rem; font-size: 0.92rem; }
ul.verdicts li { margin: 0.25rem 0; }
ul.verdicts a, p.see a { white-space: nowrap; }
p.see { font-size: 0.92rem; margin-bottom: 0.25rem; }
ul.commands { font-size: 0.9rem; }
nav.contents { font-size: 0.9rem; margin: 1rem 0; line-height: 1.9; }
nav.contents a { margin-right: 0.9rem; white-space: nowrap; }
tr.above td { border-bottom: none; }
tbody tr.below td { border-top: none; background: none; padding-top: 0; font-size: 0.95em; color: var(--muted); }
tbody tr.above td { background: none; }
table.claims { width: 100%; }
table.claims td.cell { text-align: center; font-weight: 600; white-space: nowrap; }
table.claims tbody tr:nth-child(even) td:not(.cell) { background: none; }
table.claims tr.claim td { border-bottom: none; }
table.claims tr.detail td { border-top: none; padding-top: 0; font-size: 0.92em; }
table.claims td.claim-id { font-weight: 600; overflow-wrap: normal; }
details summary { cursor: pointer; color: #0969da; }
details[open] { padding-bottom: 0.5rem; }
blockquote { margin: 0.5rem 0; padding: 0.25rem 0.75rem; border-left: 4px solid var(--line); font-style: italic; }
blockquote cite { display: block; font-style: normal; font-size: 0.85em; color: var(--muted); }
table.numbers th { background: #f6f8fa; white-space: nowrap; }
@media (max-width: 700px) { main { padding: 1rem; } }
"""

#: Records script errors and figures that do not decode in attributes of <html> (data-errors, a JSON list;
#: data-images, data-images-decoded; data-checked once done), and shows a warning if any.
SELF_CHECK = """
(function () {
  var errors = [];
  window.addEventListener("error", function (e) {
    var t = e.target;
    errors.push(t && t.tagName === "IMG" ? "figure failed to load: " + (t.getAttribute("data-file") || t.alt)
                                         : String(e.message));
  }, true);
  window.addEventListener("load", function () {
    var images = document.images, decoded = 0;
    for (var i = 0; i < images.length; i++) {
      if (images[i].complete && images[i].naturalWidth > 0) { decoded++; }
      else { errors.push("figure not decoded: " + (images[i].getAttribute("data-file") || images[i].alt)); }
    }
    var root = document.documentElement;
    root.setAttribute("data-images", String(images.length));
    root.setAttribute("data-images-decoded", String(decoded));
    root.setAttribute("data-errors", JSON.stringify(errors));
    root.setAttribute("data-checked", "1");
    if (errors.length) {
      var p = document.createElement("p");
      p.className = "warning";
      p.textContent = "This page has problems: " + errors.join("; ");
      document.querySelector("main").prepend(p);
    }
  });
  document.addEventListener("click", function (e) {
    var figure = e.target.tagName === "IMG" && e.target.closest("figure");
    if (figure) { figure.classList.toggle("zoom"); }
  });
})();
"""


#: The ids of the page's sections (the summary links to them).
SECTION_IDS = ("summary", "conclusion", "claims", "acceptance-checks", "parameters", "results", "end-stops",
               "robustness", "sensing", "study", "designs", "incomplete-runs", "reproducing")


def render_html(val: "Validation", folder: Path) -> str:
    """The whole report as one self-contained HTML page; `folder` is the output folder that holds figures/ and
    runs/ (read for the figures, checked for the links), where the page is written."""
    page = Page(folder)
    page.ids.update(SECTION_IDS)  # first, so that no heading's anchor takes one
    header = page.markdown(md.header_lines(val))
    sections: list[tuple[str, str, str]] = [
        ("conclusion", "Conclusion", page.markdown(md.conclusion_lines(val))),
        ("claims", "Claims of the paper", page.markdown([md.CLAIMS_INTRO]) + _claims(page, val)),
        ("acceptance-checks", "Acceptance checks", _checks(page, val)),
        ("parameters", "Parameters", page.markdown(md.parameters_lines())),
        ("results", "Results by scenario", _scenarios(page, val)),
        ("end-stops", "End stops", _end_stops(page, val)),
        ("robustness", md.ROBUSTNESS_TITLE, _robustness(page, val)),
    ]
    html_sections = [_section(id_, title, body) for id_, title, body in sections]
    contents = [(id_, "Robustness" if id_ == "robustness" else title) for id_, title, _ in sections]
    if val.sensing:
        captions = {"figures/sensing_sensitivity.png":
                    "Sensing, estimation and delay, one factor at a time. Reproduce: "
                    "<code>python -m harness validate</code> (its sensing phase). Data: "
                    + page.link("runs/sensing_sensitivity.csv") + "."}
        html_sections.append(_md_section(page, "sensing", val.sensing, captions))
        contents.append(("sensing", "Sensing"))
    html_sections.append(_md_section(page, "study", md.study_lines()))
    contents.append(("study", "Design-space study"))
    if val.designs:
        html_sections.append(_md_section(page, "designs", val.designs))
        contents.append(("designs", "Design examples"))
    if val.incomplete:
        html_sections.append(_section("incomplete-runs", "Incomplete runs", "<ul>" + "".join(
            f"<li>{esc(item)}</li>" for item in val.incomplete) + "</ul>"))
        contents.append(("incomplete-runs", "Incomplete runs"))
    html_sections.append(_section("reproducing", "Reproducing", page.markdown([md.REPRODUCING_TEXT])))
    contents.append(("reproducing", "Reproducing"))
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(md.TITLE)}</title>",
        f"<style>{CSS}</style>",
        f"<script>{SELF_CHECK}</script>",
        "</head>",
        "<body><main>",
        header,
        _summary(page, val),
        _contents(contents),
        *html_sections,
        "</main></body>",
        "</html>",
        "",
    ])


def write_html(val: "Validation", folder: Path) -> Path:
    """Write folder/report.html atomically (a temporary file renamed into place) and return its path."""
    path = folder / "report.html"
    atomic_write(path, lambda f: f.write(render_html(val, folder)))
    return path
