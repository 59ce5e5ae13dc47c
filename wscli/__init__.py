"""wscli: workspace analysis of the (3-RRS)+(3-SPR) serial-parallel motion simulator."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("wscli")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
