"""Robustness campaigns: many closed-loop flights of airframes and conditions the
controller does not know, reproducible sample by sample, on one process or a Dask
cluster (docs/robustness.md)."""
