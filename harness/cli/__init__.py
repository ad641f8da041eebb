"""The command line (`fsmc-harness ...`): one module per command group, each thin: parse, call, print."""
