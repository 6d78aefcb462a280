"""Reading a robot file: its TOML tables, and the keys both of its forms share (MODEL §1, §9)."""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from coopctl.model_format.errors import InputError
from coopctl.model_format.input_file import decode, parse_toml, read_bytes
from coopctl.model_format.limits import NAME_PATTERN

LENGTH_RANGE = (1e-3, 1e2)
"""Lengths of a mobile manipulator, in metres, that a simulation can run with: outside this
range the generated code loses its digits (or overflows) long before a run starts."""


def read_toml(path: str | Path) -> tuple[Path, bytes, dict]:
    """The robot file's path, bytes and TOML tables."""
    source = Path(path)
    raw = read_bytes(source, "robot file")
    return source, raw, parse_toml(decode(raw, source), source)


def name_and_description(data: Mapping, source: Path) -> tuple[str, str]:
    name = data.get("name", source.stem)
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise InputError(source, "name", "expected a lower-case identifier of at most 64 "
                                         f"characters ([a-z][a-z0-9_]*), got {str(name)[:80]!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputError(source, "description", f"expected a string, got {description!r}")
    return name, description


def length(value: object, source: Path, key: str, positive: bool) -> float:
    """A length in metres that a simulation can run with (:data:`LENGTH_RANGE`)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(source, key, f"expected a number in metres, got {type(value).__name__} {value!r}")
    if value != value or abs(value) == float("inf"):
        raise InputError(source, key, f"expected a finite number, got {value}")
    if positive and value <= 0:
        raise InputError(source, key, f"must be a positive length, got {value}")
    low, high = LENGTH_RANGE
    if abs(value) > high or (positive and value < low):
        raise InputError(source, key, f"{value:g} m is outside the lengths a simulation can run "
                                      f"with ({low:g} to {high:g} m)")
    return float(value)
