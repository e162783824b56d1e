"""Parameter sweeps: many independent runs of one scenario on Dask."""
