"""wscli: workspace analysis of the (3-RRS)+(3-SPR) serial-parallel motion simulator."""

import os

# One BLAS thread, unless the user chose otherwise (set before NumPy loads its OpenBLAS). A
# sweep already keeps every core busy (two stages at a time, each kernel on one thread per
# core); BLAS threads on top only crowd them: the paper sweep took 1.5 CPU-s more with
# them, for the same numbers bit for bit.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def __getattr__(name: str) -> str:
    """``__version__``, read from the installed package's metadata when first asked for: loading
    ``importlib.metadata`` takes 35 ms, which ``python -m wscli`` would otherwise spend before
    its Ctrl-C handler is in place (``wscli/__main__.py``)."""
    if name != "__version__":
        raise AttributeError(f"module 'wscli' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        found = version("wscli")
    except PackageNotFoundError:  # running from a source tree that is not installed
        found = "0+unknown"
    globals()["__version__"] = found
    return found
