"""Running one task function over many files: serially, in the local process pool, or on a Dask cluster."""
