"""Errors that reach the user as one-line messages, never as tracebacks.

Every error of bad input names where it came from (the file), what (the key) and why,
so that the command-line tools can print it as it is and exit non-zero.
"""
from __future__ import annotations

import sys
from pathlib import Path


class CoopctlError(Exception):
    """Base of every error the command-line tools print without a traceback."""


class InputError(CoopctlError):
    """A robot or scenario file, or an argument, that cannot be used as given."""

    def __init__(self, source: str | Path | None, key: str | None, reason: str):
        self.source = str(source) if source is not None else None
        self.key = key
        self.reason = reason
        where = ": ".join(part for part in (self.source, f"[{key}]" if key else None) if part)
        super().__init__(f"{where}: {reason}" if where else reason)


class StaleModelError(CoopctlError):
    """Generated kernels whose manifest does not match their inputs."""


class SimulationError(CoopctlError):
    """A run that cannot go on (singular configuration, divergence); carries the time."""

    def __init__(self, time: float, cause: str):
        self.time = time
        self.cause = cause
        super().__init__(f"run stopped at t = {time:.4f} s: {cause}")


def notice(message: str) -> None:
    """A one-line message to the user on stderr that does not stop anything (a cache
    artifact rebuilt, a value changed on export)."""
    print(f"coopctl: {message}", file=sys.stderr)
