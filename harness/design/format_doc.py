"""The design-file format as Markdown, generated from the design-file schema (harness.design.schema)."""
from __future__ import annotations

from harness.inputs.schema import describe_schema
from harness.design.schema import DesignFile
from harness.design.scenario import DesignScenarioFile


def format_documentation() -> str:
    """docs/design-file-format.md: one section per TOML table of a design file, then of a design scenario."""
    return (describe_schema(DesignFile, "Design file format (`designs/NAME.toml`)")
            + "\n" + describe_schema(DesignScenarioFile, "Design scenario format (`designs/scenarios/NAME.toml`)")
            .replace("\n# ", "\n## ", 1).replace("\n## `", "\n### `")
            + "\nGenerated from `harness/design/schema.py` and `harness/design/scenario.py` by "
              "`python -m harness schema design-file`; `tests/test_schema_docs.py` checks that this file is up to "
              "date.\n")
