"""The file-format documents generated from the schemas: docs/scenario-format.md,
docs/parameter-sets-format.md and docs/design-file-format.md (`python -m harness schema --write` rewrites them; a test checks they are current)."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from harness.inputs import parameter_sets
from harness.inputs import scenarios
from harness.design import format_doc as design_docs
from harness.paths import ROOT
from harness.output.results import atomic_write

#: name -> (document path, generator)
DOCUMENTS: dict[str, tuple[Path, Callable[[], str]]] = {
    "scenario": (ROOT / "docs" / "scenario-format.md", scenarios.format_documentation),
    "parameter-sets": (ROOT / "docs" / "parameter-sets-format.md", parameter_sets.format_documentation),
    "design-file": (ROOT / "docs" / "design-file-format.md", design_docs.format_documentation),
}


def write_documents() -> list[Path]:
    """Rewrite every generated format document; return their paths."""
    for path, generate in DOCUMENTS.values():
        text = generate()
        atomic_write(path, lambda f, t=text: f.write(t))
    return [path for path, _ in DOCUMENTS.values()]
