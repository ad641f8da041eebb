"""The files a user writes, read against their schemas: scenarios, parameter sets, --set assignments, and the format documents generated from the schemas."""
