"""The skip policy (tests/skip_policy.py, tests/tools.py): every skip is listed at the end of the log with its
reason; under CI=true a missing tool fails its test, and a skip that tests/allowed_skips.txt does not list fails the
session. Each case runs pytest on a small test file in a temporary folder, with the plugin loaded by -p."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import skip_policy

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent

SAMPLE = '''
import pytest
from tools import missing, require_tool


def test_passes():
    assert True


def test_skips():
    pytest.skip("the widget is not here")


@pytest.mark.xfail(reason="known", strict=True)
def test_expected_failure():
    assert False


def test_needs_a_tool_that_no_machine_has():
    require_tool("no-such-tool-fsmc-xyz", "it does what no tool does")
'''


def run_pytest(folder: Path, ci: bool, extra: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """pytest on folder with only the skip policy loaded (not the suite's conftest), CI=true or CI unset."""
    (folder / "pytest.ini").write_text("[pytest]\n", encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci:
        env["CI"] = "true"
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), str(ROOT), env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "skip_policy", "-p", "no:cacheprovider",
                           "-c", str(folder / "pytest.ini"), "--rootdir", str(folder), *extra, str(folder)],
                          capture_output=True, text=True, cwd=folder, env=env, timeout=120)


def closing_lines(output: str, count: int) -> list[str]:
    """The last `count` non-empty lines of the output."""
    return [line for line in output.splitlines() if line.strip()][-count:]


def test_off_ci_skips_pass_and_end_the_log_with_their_reasons(tmp_path: Path) -> None:
    (tmp_path / "test_sample.py").write_text(SAMPLE, encoding="utf-8")
    result = run_pytest(tmp_path, ci=False)
    assert result.returncode == 0, result.stdout + result.stderr
    section, first, second, final = closing_lines(result.stdout, 4)
    assert "skipped tests: 2" in section, result.stdout
    assert first == "SKIPPED test_sample.py::test_skips: the widget is not here"
    assert second == ("SKIPPED test_sample.py::test_needs_a_tool_that_no_machine_has: no-such-tool-fsmc-xyz is not on "
                      "PATH: it does what no tool does")
    assert "1 passed, 2 skipped, 1 xfailed" in final  # the xfail is not listed as a skip


def test_under_ci_a_missing_tool_fails_and_an_unlisted_skip_fails_the_session(tmp_path: Path) -> None:
    (tmp_path / "test_sample.py").write_text(SAMPLE, encoding="utf-8")
    result = run_pytest(tmp_path, ci=True)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "FAILED test_sample.py::test_needs_a_tool_that_no_machine_has" in result.stdout
    assert "CI=true and a needed tool, package or file is missing: no-such-tool-fsmc-xyz is not on PATH" in result.stdout
    *_, listed, verdict, final = closing_lines(result.stdout, 3)
    assert listed == "SKIPPED test_sample.py::test_skips: the widget is not here"
    assert verdict.startswith("CI=true: 1 skip(s) not listed in ") and "the session fails" in verdict
    assert "1 failed, 1 passed, 1 skipped, 1 xfailed" in final


def test_under_ci_only_unlisted_skips_fail_a_passing_session(tmp_path: Path) -> None:
    """With every test passing, an unlisted skip alone gives exit status 1; listed in the allowed file, 0."""
    (tmp_path / "test_sample.py").write_text('import pytest\n\n\ndef test_a():\n    pytest.skip("why")\n\n\n'
                                             'def test_b():\n    pass\n', encoding="utf-8")
    unlisted = run_pytest(tmp_path, ci=True)
    assert unlisted.returncode == 1, unlisted.stdout
    assert "1 passed, 1 skipped" in closing_lines(unlisted.stdout, 1)[0]
    allowed = tmp_path / "allowed.txt"
    allowed.write_text("# comment\n\ntest_sample.py::test_? | the sample may skip in CI\n", encoding="utf-8")
    listed = run_pytest(tmp_path, ci=True, extra=(f"--allowed-skips={allowed}",))
    assert listed.returncode == 0, listed.stdout
    assert "SKIPPED test_sample.py::test_a: why [allowed in CI: the sample may skip in CI]" in listed.stdout
    assert "not listed" not in listed.stdout
    off_ci = run_pytest(tmp_path, ci=False)
    assert off_ci.returncode == 0 and "SKIPPED test_sample.py::test_a" in off_ci.stdout


def test_a_module_skipped_at_collection_is_listed_and_counts_under_ci(tmp_path: Path) -> None:
    (tmp_path / "test_module.py").write_text('import pytest\n\npytest.skip("no module today", '
                                             'allow_module_level=True)\n\n\ndef test_x():\n    pass\n',
                                             encoding="utf-8")
    (tmp_path / "test_other.py").write_text("def test_y():\n    pass\n", encoding="utf-8")
    result = run_pytest(tmp_path, ci=True)
    assert result.returncode == 1, result.stdout
    assert "SKIPPED test_module.py: no module today" in result.stdout.splitlines(), result.stdout


def test_no_skip_says_none(tmp_path: Path) -> None:
    (tmp_path / "test_sample.py").write_text("def test_a():\n    pass\n", encoding="utf-8")
    result = run_pytest(tmp_path, ci=True)
    assert result.returncode == 0 and "skipped tests: none" in closing_lines(result.stdout, 2)[0], result.stdout


@pytest.mark.parametrize("line", ["test_x.py::test_a", "test_x.py::test_a |", "| a reason", "test_x.py::test_a|why"])
def test_a_malformed_allowed_line_is_a_usage_error(tmp_path: Path, line: str) -> None:
    path = tmp_path / "allowed.txt"
    path.write_text(f"# fine\n{line}\n", encoding="utf-8")
    with pytest.raises(pytest.UsageError, match=r"allowed\.txt:2: expected 'TEST-ID-PATTERN \| REASON'"):
        skip_policy.load_allowed(path)
    (tmp_path / "test_sample.py").write_text("def test_a():\n    pass\n", encoding="utf-8")
    assert run_pytest(tmp_path, ci=False, extra=(f"--allowed-skips={path}",)).returncode == pytest.ExitCode.USAGE_ERROR


def test_the_shipped_allowed_list_parses_and_every_entry_gives_a_reason() -> None:
    """tests/allowed_skips.txt is the one place CI's accepted skips are listed (the README names them)."""
    entries = skip_policy.load_allowed(skip_policy.ALLOWED_FILE)
    assert all(entry.pattern.startswith("tests/") and len(entry.reason) > 10 for entry in entries), entries
