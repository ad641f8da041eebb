"""The harness's error types. Each message names what was wrong (file, field, variable, value)."""


class HarnessError(Exception):
    """A run could not be set up or completed; the message says why."""


class InputError(HarnessError):
    """Bad user input: a scenario file, a variable name, a value. The CLI exits with code 2."""


class FmuCallError(HarnessError):
    """An FMI call returned an error; the message carries the call and the FMU's own log lines."""
