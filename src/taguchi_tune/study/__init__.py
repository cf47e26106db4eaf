"""Comparison studies of tuning strategies on dask.distributed (docs/results.md)."""
