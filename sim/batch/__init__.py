"""Batch sweeps: sweep files, local pool or Dask execution, SQLite results, resume, reports."""
