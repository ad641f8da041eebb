"""Session set-up for the FMU tests: (re)build dist/*.fmu once if it is missing or older than its sources; and the
skip policy (tests/skip_policy.py): the log ends with every skip and its reason, and under CI=true a skip not listed
in tests/allowed_skips.txt fails the session."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fmu_helpers import ALL_FMU_NAMES, BUILD, DIST, SRC, fmu_path  # noqa: E402
from build_cache import file_lock  # noqa: E402
# pytest-xdist work units and their order, the quick set: hooks of tests/scheduling.py (docs/testing.md)
from scheduling import pytest_collection_modifyitems, pytest_xdist_make_scheduler  # noqa: E402,F401
import skip_policy  # noqa: E402


def pytest_addoption(parser: pytest.Parser) -> None:
    """The skip policy's --allowed-skips option."""
    skip_policy.pytest_addoption(parser)


def pytest_configure(config: pytest.Config) -> None:
    """Register the skip policy for the session."""
    skip_policy.pytest_configure(config)


def source_files() -> list[Path]:
    """Every file the FMUs are built from: fmu_src/**, designs/*.toml, harness/design/*.py and build_fmu.py (not
    the bytecode that importing fmu_src/codegen.py or loop_packaging.py leaves in fmu_src/__pycache__/: it is
    written during a run and would make the next run rebuild every FMU)."""
    trees = [SRC.rglob("*"), (ROOT / "designs").glob("*.toml"), (ROOT / "harness" / "design").glob("*.py")]
    return [p for tree in trees for p in tree if p.is_file() and "__pycache__" not in p.parts] + [ROOT / "build_fmu.py"]


def fmus_are_stale() -> bool:
    """True if a dist/*.fmu is missing or older than any source file."""
    products = [fmu_path(name) for name in ALL_FMU_NAMES]
    if not all(p.is_file() for p in products):
        return True
    newest_source = max(p.stat().st_mtime for p in source_files())
    return min(p.stat().st_mtime for p in products) < newest_source


def pytest_sessionstart(session: pytest.Session) -> None:
    """Build the FMUs once per session if needed, before any test module touches dist/. Under pytest-xdist this
    runs in the controller before the workers start, and again in each worker, which then finds them fresh; the
    file lock makes a second pytest run in the same checkout wait for the build instead of racing it."""
    with file_lock(BUILD / ".session_build.lock"):
        if not fmus_are_stale():
            return
        import build_fmu

        try:
            build_fmu.build(DIST, BUILD)
        except Exception as exc:  # BuildError, ModelDefinitionError, or a packaging step: stop with the reason
            raise pytest.UsageError(f"building the FMUs with build_fmu.build() failed: {exc}") from exc


@pytest.fixture(scope="session")
def claims_validation():
    """The runs and sweeps the claims are evaluated on, as validate computes them (tests/claim_runs.py), once per
    session: tests/test_claim_verdicts.py pins the claims' verdicts on them, tests/test_acceptance.py checks the
    10 us SMC run of them against ideal sliding."""
    from claim_runs import claims_validation_inputs

    return claims_validation_inputs()
