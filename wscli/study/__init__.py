"""Design studies: many variants of a design on Dask distributed (issue 17)."""
