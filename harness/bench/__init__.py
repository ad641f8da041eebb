"""Benchmarks: the FMUs, the harness loop, the native runner, batches and Dask, timed and counted."""
