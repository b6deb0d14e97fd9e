"""pipeline: configuration (Hydra + pint), runs, archives, stages, sweeps and figures."""


def __getattr__(name):
    """``pipeline.open_sweep`` without importing xarray on ``import pipeline`` (start-up time)."""
    if name == "open_sweep":
        from pipeline.sweep_index import open_sweep

        return open_sweep
    raise AttributeError(f"module 'pipeline' has no attribute {name!r}")


__all__ = ["open_sweep"]
