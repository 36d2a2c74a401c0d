"""The SCF engine: stage registry, zarr v3 artifact store, dask runtime, CLI and dvc.yaml sync."""

__version__ = "0.1.0"
