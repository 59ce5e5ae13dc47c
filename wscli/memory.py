"""The memory a run may plan to use, and the refusals of sizes that would not fit it."""

from __future__ import annotations

import os

from wscli.errors import EXIT_BAD_INPUT, WscliError

#: Share of the available memory a run may plan to use, unless --memory-limit says otherwise.
MEMORY_SHARE = 0.8

_limit: int | None = None


class OverBudget(WscliError):
    """A size in the design (``field``) whose work would not fit the memory budget."""

    exit_code = EXIT_BAD_INPUT

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def available_memory() -> int:
    """Bytes of memory available to a new allocation (MemAvailable on Linux)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def set_limit(gib: float | None) -> None:
    """Set the budget to ``gib`` GiB (the --memory-limit flag), or back to the default."""
    global _limit
    _limit = None if gib is None else int(gib * 2**30)


def budget(available: int | None = None) -> int:
    """Bytes a run may plan to use: the limit set, else MEMORY_SHARE of ``available`` (by
    default the machine's available memory)."""
    if _limit is not None and available is None:
        return _limit
    return int(MEMORY_SHARE * (available if available is not None else available_memory()))


def gib(n: float) -> str:
    """Bytes in GiB, or MiB below one GiB."""
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"
