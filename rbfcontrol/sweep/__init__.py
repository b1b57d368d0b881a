"""Sweeps: many runs of one scenario over a grid, a random sample or a gain search, on local worker
processes or a Dask cluster, written to a results table (``rbfcontrol sweep SPEC.toml``)."""
