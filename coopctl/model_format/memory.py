"""What memory there is: what a new allocation may take, what this process holds, and the
share of the former a run or a compilation may add (the checks before a run, coopctl.sim.simulate,
and before gcc compiles generated C, coopctl.model_format.build)."""
from __future__ import annotations

import os

USABLE = 0.9
"""The share of the memory available that a run, or a compilation, may add to what the process holds."""


def available_memory() -> int:
    """Bytes of memory available to a new allocation (Linux: MemAvailable)."""
    try:
        for line in open("/proc/meminfo", encoding="ascii"):
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return 8 << 30


def resident_memory() -> int:
    """Bytes this process holds in memory now (Linux: /proc/self/statm), 0 where unknown."""
    try:
        with open("/proc/self/statm", encoding="ascii") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0
