"""wscli: workspace analysis of the (3-RRS)+(3-SPR) serial-parallel motion simulator."""

import os
from importlib.metadata import PackageNotFoundError, version

# One BLAS thread, unless the user chose otherwise (set before NumPy loads its OpenBLAS). A
# sweep already keeps every core busy (two stages at a time, each kernel on one thread per
# core); BLAS threads on top only crowd them: the paper sweep took 1.5 CPU-s more with
# them, for the same numbers bit for bit.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

try:
    __version__ = version("wscli")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
