"""Checking that every quote in reference_data/ (paper.toml, claims.toml) is verbatim from the paper.

The paper's text is not part of the project: the user names their copy (a Markdown transcription) with
`fsmc-harness quotes --paper FILE` or the environment variable FSMC_PAPER. Whitespace runs compare as one
space; everything else must match exactly.
"""
from __future__ import annotations

import re
import tomllib
from pathlib import Path

from harness.errors import InputError
from harness.paths import PAPER_ENV, ROOT, paper_file

PAPER_TOML = ROOT / "reference_data" / "paper.toml"
CLAIMS_TOML = ROOT / "reference_data" / "claims.toml"


def normalize(text: str) -> str:
    """Whitespace runs as one space, stripped."""
    return re.sub(r"\s+", " ", text).strip()


def _walk(node: object, where: str, out: list[tuple[str, str]]) -> None:
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "quote" and isinstance(value, str):
                out.append((where, value))
            else:
                _walk(value, f"{where}.{key}" if where else key, out)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _walk(value, f"{where}[{i + 1}]", out)


def collect_quotes(files: tuple[Path, ...] = (PAPER_TOML, CLAIMS_TOML)) -> list[tuple[str, str]]:
    """Every `quote` value of the files, as (file name and TOML path, quote)."""
    out: list[tuple[str, str]] = []
    for path in files:
        found: list[tuple[str, str]] = []
        _walk(tomllib.loads(path.read_text(encoding="utf-8")), "", found)
        out += [(f"{path.name}: {where}", quote) for where, quote in found]
    return out


def read_paper(option: str | Path | None = None) -> str:
    """The paper's text named by the option or FSMC_PAPER; InputError if none is named or it cannot be read."""
    path = paper_file(option)
    if path is None:
        raise InputError(f"no paper text given: name your copy with --paper FILE or {PAPER_ENV}")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--paper {path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None


def missing_quotes(paper_text: str, quotes: list[tuple[str, str]] | None = None) -> list[tuple[str, str]]:
    """The quotes (where, quote) not found verbatim in the paper's text."""
    text = normalize(paper_text)
    return [(where, q) for where, q in (collect_quotes() if quotes is None else quotes) if normalize(q) not in text]


def check_quotes(option: str | Path | None = None) -> int:
    """The `quotes` command: print one line per quote not in the paper; 0 if all are verbatim, else 1."""
    text = read_paper(option)
    quotes = collect_quotes()
    missing = missing_quotes(text, quotes)
    for where, quote in missing:
        print(f"not in the paper: {where}: {quote[:80]!r}")
    print(f"quotes: {len(quotes) - len(missing)} of {len(quotes)} verbatim in {paper_file(option)}")
    return 1 if missing else 0
