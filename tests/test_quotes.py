"""The quote checker (harness/reproduction/quotes.py, `fsmc-harness quotes`): it finds every quote of reference_data/, accepts
a text that holds them all, and names a quote the text lacks. Against the real paper it runs only where the
user names a copy (FSMC_PAPER; .ci/run does): the project does not ship the paper."""
from __future__ import annotations

from pathlib import Path

import pytest

from harness.reproduction import quotes
from harness.cli.main import main
from tools import require_paper


def test_every_quote_of_both_files_is_collected() -> None:
    found = quotes.collect_quotes()
    files = {where.split(":")[0] for where, _ in found}
    assert files == {"paper.toml", "claims.toml"} and len(found) >= 30
    assert all(len(q) > 10 for _, q in found)


def test_checker_accepts_a_text_with_every_quote_and_names_a_missing_one(tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    found = quotes.collect_quotes()
    text = "\n\n".join("  ".join(q.split(" ")) for _, q in found)  # other whitespace: still verbatim
    paper = tmp_path / "paper.md"
    paper.write_text(text)
    assert main(["quotes", "--paper", str(paper)]) == 0
    assert f"{len(found)} of {len(found)} verbatim" in capsys.readouterr().out
    where, dropped = found[3]
    others = [q for i, (_, q) in enumerate(found) if i != 3]
    paper.write_text("\n\n".join(others + [dropped[: len(dropped) // 2]]))  # only half of that quote
    assert main(["quotes", "--paper", str(paper)]) == 1
    out = capsys.readouterr().out
    assert f"not in the paper: {where}" in out


def test_every_quote_is_in_the_users_paper(capsys: pytest.CaptureFixture[str]) -> None:
    """Against $FSMC_PAPER (skipped without it, failed under CI: tests/tools.py)."""
    require_paper()
    assert main(["quotes"]) == 0, capsys.readouterr().out
