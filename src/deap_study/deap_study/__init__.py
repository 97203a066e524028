"""Robustness studies of the force laws on the offline closed loop, on Dask (docs/studies.md)."""
