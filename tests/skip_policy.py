"""The suite's skip policy, a pytest plugin (registered by tests/conftest.py; `-p skip_policy` loads it elsewhere).

* The log ends, just before pytest's closing line, with every skipped test and its reason (or "none").
* Under CI (the environment variable CI is "true": tests/tools.py) a skip that tests/allowed_skips.txt does not list
  fails the session (exit status 1), even when every test that ran passed: CI installs every tool and names the
  paper, so a skip there means a check silently did not run. (tests/tools.py's missing() already turns a missing
  tool into a failure under CI; this catches every other skip.)

tests/allowed_skips.txt lists the skips CI accepts, one a line: a pattern for the test's id as pytest prints it
(fnmatch: `*` and `?`, `[` needs `[[]`), then ` | `, then why the skip is acceptable in CI. A line that starts with
`#` is a comment.
"""
from __future__ import annotations

import fnmatch
from dataclasses import dataclass
from pathlib import Path
from typing import Generator

import pytest

from tools import in_ci

ALLOWED_FILE = Path(__file__).resolve().with_name("allowed_skips.txt")
OPTION = "--allowed-skips"


@dataclass(frozen=True)
class AllowedSkip:
    """One line of the allowed list: a test id pattern and why that skip is acceptable under CI."""
    pattern: str
    reason: str

    def matches(self, nodeid: str) -> bool:
        """True if the test id matches the pattern (fnmatch, case-sensitive)."""
        return fnmatch.fnmatchcase(nodeid, self.pattern)


@dataclass(frozen=True)
class Skip:
    """A skipped test (or module): its id and its reason."""
    nodeid: str
    reason: str


def load_allowed(path: Path) -> list[AllowedSkip]:
    """The entries of an allowed-skips file; a line without a pattern or a reason is a usage error."""
    entries = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        pattern, sep, reason = (part.strip() for part in text.partition(" | "))
        if not sep or not pattern or not reason:
            raise pytest.UsageError(f"{path}:{number}: expected 'TEST-ID-PATTERN | REASON', got {line!r}")
        entries.append(AllowedSkip(pattern, reason))
    return entries


def skip_of(report: pytest.TestReport | pytest.CollectReport) -> Skip:
    """The Skip a skipped report stands for (pytest's longrepr of a skip is (path, line, 'Skipped: reason'))."""
    longrepr = report.longrepr
    message = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else longrepr
    return Skip(report.nodeid, str(message).removeprefix("Skipped: "))


class SkipPolicy:
    """Collects every skip of the session, lists them at the end, and under CI fails on one not allowed."""

    def __init__(self, allowed_file: Path, ci: bool) -> None:
        self.allowed_file = allowed_file
        self.allowed = load_allowed(allowed_file)
        self.ci = ci
        self.skips: list[Skip] = []

    def allowed_by(self, skip: Skip) -> AllowedSkip | None:
        """The allowed-list entry that covers this skip, if any."""
        return next((entry for entry in self.allowed if entry.matches(skip.nodeid)), None)

    def not_allowed(self) -> list[Skip]:
        """The skips no entry of the allowed list covers."""
        return [skip for skip in self.skips if self.allowed_by(skip) is None]

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        """A test skipped in setup, call or by a mark (an xfail is no skip)."""
        if report.skipped and not hasattr(report, "wasxfail"):
            self.skips.append(skip_of(report))

    def pytest_collectreport(self, report: pytest.CollectReport) -> None:
        """A module skipped while it was collected (pytest.skip(allow_module_level=True))."""
        if report.skipped:
            self.skips.append(skip_of(report))

    def pytest_sessionfinish(self, session: pytest.Session, exitstatus: int) -> None:
        """Under CI, a skip not allowed turns a passing session into a failing one."""
        if self.ci and self.not_allowed() and session.exitstatus == pytest.ExitCode.OK:
            session.exitstatus = pytest.ExitCode.TESTS_FAILED

    @pytest.hookimpl(wrapper=True, tryfirst=True)
    def pytest_terminal_summary(self, terminalreporter: pytest.TerminalReporter, exitstatus: int,
                                config: pytest.Config) -> Generator[None, None, None]:
        """The list of skips, the last thing before pytest's closing line: written after every other summary
        (the outermost wrapper; pytest's short test summary is written after the plain hook implementations)."""
        yield
        write = terminalreporter.write_line
        terminalreporter.section(f"skipped tests: {len(self.skips) or 'none'}", sep="-")
        for skip in self.skips:
            entry = self.allowed_by(skip)
            note = f" [allowed in CI: {entry.reason}]" if entry else ""
            write(f"SKIPPED {skip.nodeid}: {skip.reason}{note}")
        bad = self.not_allowed()
        if self.ci and bad:
            write(f"CI=true: {len(bad)} skip(s) not listed in {self.allowed_file}: the session fails "
                  "(install what is missing, or list the skip there with the reason CI may skip it)", red=True)


def pytest_addoption(parser: pytest.Parser) -> None:
    """--allowed-skips FILE (default tests/allowed_skips.txt)."""
    parser.addoption(OPTION, type=Path, default=ALLOWED_FILE, metavar="FILE",
                     help="the skips CI (CI=true) accepts; any other skip fails the session under CI")


def pytest_configure(config: pytest.Config) -> None:
    """Register the policy for this session."""
    config.pluginmanager.register(SkipPolicy(config.getoption(OPTION), in_ci()), "fsmc-skip-policy")
