"""The paper reproduced: claims, acceptance against the oracle, figures, the report, validate."""
