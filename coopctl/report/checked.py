"""Results files read back, checked before they are used: what ``coopctl plot`` draws from is
what coopctl wrote, or it is refused with one line naming the file, the key and the cause.

An ``.npz`` archive is checked from its arrays' headers before any array is loaded: names,
dtypes, shapes that agree with one another (:data:`TRAJECTORY_SHAPES`), sizes that are what
the archive holds, and a total within half the memory available — an 8 GiB array compressed
into a small file is refused without being unpacked. A summary's values are checked for the types and ranges the figures
use (:func:`summary_fields`).
"""
from __future__ import annotations

import math
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from coopctl.model_format.errors import InputError
from coopctl.model_format.input_file import open_regular
from coopctl.model_format.memory import available_memory

MAX_NAME_CHARACTERS = 256
"""Characters of a name array's entry (a parameter's or a velocity's name)."""

TRAJECTORY_SHAPES: dict[str, tuple] = {
    "t": ("N",), "x_o": ("N", 2), "xdot_o": ("N", 1), "x_od": ("N", 2), "xdot_od": ("N", 1),
    "xddot_od": ("N", 1), "xddot_o": ("N", 1), "q": ("N", "m", 3), "zeta_dot": ("N", "m", "z"),
    "lambda_I": ("N", "L"), "lambda_Id": ("N", "L"), "tau": ("N", "m", 1), "theta_hat": ("N", "P"),
    "e_o": ("N", "E"), "r": ("N", 1), "closure_residual": ("N",), "cond_J_e": ("N", "m"), "kappa": ("N",),
    "rMr": ("N",), "dissipation": ("N",), "object_true": ("N", 1),
    "theta_names": ("P",), "zeta_dot_names": ("m", "z"), "q_names": ("m", 3), "tau_names": ("m", 1),
    "force_integral": ("N", 1), "robot_base_estimate": ("N", "B"), "robot_base_names": ("B",),
}
"""The arrays of a run's ``trajectory.npz``: each dimension a size the arrays share (``N``
records, ``m`` robots, …) or a least width; ``*_names`` arrays hold text, the others float64.
An array of another name (what a plant other than the model records) is float64 with a
first dimension of ``N``."""
WIDTH_LIMITS = {"E": 6}
"""Shared sizes the figures bound: the tracking error's components are named x, y, z, φ
(planar4) or x, y, z, θ_x, θ_y, θ_z (spatial6)."""


def _npy_header(member) -> tuple[tuple[int, ...], np.dtype]:
    version = np.lib.format.read_magic(member)
    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, _, dtype = read(member)
    return tuple(shape), dtype


def npz_headers(path: Path, what: str) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Every array's shape and dtype in the ``.npz`` archive ``path``, read from the headers."""
    headers = {}
    try:
        with open_regular(path, what) as handle, zipfile.ZipFile(handle) as archive:
            for info in archive.infolist():
                if not info.filename.endswith(".npy") or info.filename[:-4] in headers:
                    raise InputError(path, info.filename, "not an array of an archive numpy writes")
                with archive.open(info) as member:
                    shape, dtype = _npy_header(member)
                    declared = member.tell() + math.prod(shape) * dtype.itemsize
                if declared != info.file_size:
                    raise InputError(path, info.filename[:-4], f"its header declares {shape} of {dtype} "
                                                               f"({declared:,} bytes) but the archive holds "
                                                               f"{info.file_size:,}: truncated or not written by numpy")
                headers[info.filename[:-4]] = (shape, dtype)
    except InputError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, RuntimeError, NotImplementedError) as error:
        raise InputError(path, None, f"unreadable or truncated ({error})") from None
    return headers


def check_trajectory(headers: Mapping[str, tuple[tuple[int, ...], np.dtype]], path: Path) -> None:
    """Refuse arrays of the wrong dtype or shape (:data:`TRAJECTORY_SHAPES`), or too large to
    load (more than half the memory available)."""
    sizes: dict[str, int] = {}
    total = 0
    for name, (shape, dtype) in sorted(headers.items(), key=lambda item: item[0] != "t"):
        expected = TRAJECTORY_SHAPES.get(name, ("N",) + (1,) * max(len(shape) - 1, 0))
        text = name.endswith("_names")
        if text and not (dtype.kind == "U" and dtype.itemsize <= 4 * MAX_NAME_CHARACTERS):
            raise InputError(path, name, f"expected text of at most {MAX_NAME_CHARACTERS} characters, got dtype {dtype}")
        if not text and dtype != np.float64:
            raise InputError(path, name, f"expected float64 numbers, got dtype {dtype}")
        if len(shape) != len(expected) or (name not in TRAJECTORY_SHAPES and len(shape) not in (1, 2, 3)):
            raise InputError(path, name, f"expected {len(expected)} dimensions {expected}, got shape {shape}")
        for size, dimension in zip(shape, expected):
            if isinstance(dimension, int):
                if size < dimension:
                    raise InputError(path, name, f"expected at least {dimension} columns, got shape {shape}")
            elif sizes.setdefault(dimension, size) != size:
                raise InputError(path, name, f"shape {shape} does not agree with the other arrays' "
                                             f"{dimension} = {sizes[dimension]}")
            elif dimension in WIDTH_LIMITS and size > WIDTH_LIMITS[dimension]:
                raise InputError(path, name, f"expected at most {WIDTH_LIMITS[dimension]} columns, got shape {shape}")
        total += math.prod(shape) * dtype.itemsize
    missing = sorted(set(TRAJECTORY_SHAPES) - set(headers) - {"force_integral", "robot_base_estimate",
                                                              "robot_base_names", "q_names", "tau_names"})
    if missing:
        raise InputError(path, missing[0], "missing array: not a trajectory written by coopctl")
    if ("robot_base_estimate" in headers) != ("robot_base_names" in headers):
        raise InputError(path, "robot_base_names", "expected with robot_base_estimate: not a trajectory written by coopctl")
    budget = available_memory() // 2
    if total > budget:
        raise InputError(path, None, f"its arrays would take {total / 2**30:.3g} GiB, more than half the memory "
                                     f"available ({2 * budget / 2**30:.3g} GiB)")


def summary_fields(data: object, path: Path, fields: Mapping[str, object]) -> dict:
    """``data`` (a summary read from ``path``) when it is a table whose ``fields`` have the
    types named — ``str``, ``bool``, ``"count"`` (an integer ≥ 0), ``"number"`` (finite),
    ``"numbers"`` (a list of finite numbers) — a field named with a trailing ``?`` may be
    missing."""
    if not isinstance(data, dict):
        raise InputError(path, None, "not a summary written by coopctl (not a JSON object)")
    for name, kind in fields.items():
        key = name.rstrip("?")
        if key not in data:
            if name.endswith("?"):
                continue
            raise InputError(path, key, "missing: not a summary written by coopctl")
        value = data[key]
        if not _is(value, kind):
            raise InputError(path, key, f"expected {_KIND_WORDS.get(kind, kind)}, got {str(value)[:60]!r}")
    return data


def _finite(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is(value: object, kind: object) -> bool:
    if kind is str or kind is bool:
        return isinstance(value, kind)
    if kind == "count":
        return isinstance(value, int) and not isinstance(value, bool) and value >= 0
    if kind == "number":
        return _finite(value)
    if kind == "numbers":
        return isinstance(value, list) and all(_finite(v) for v in value)
    if kind == "strings":
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    if kind is dict:
        return isinstance(value, dict)
    if kind is list:
        return isinstance(value, list)
    raise AssertionError(kind)


_KIND_WORDS = {str: "text", bool: "true or false", "count": "an integer ≥ 0", "number": "a finite number",
               "numbers": "a list of finite numbers", "strings": "a list of texts", dict: "a table", list: "a list"}


def heatmap_fields(summary: dict, path: Path, axes: Sequence[str]) -> None:
    """A sweep summary's ``heatmap``: its axes among ``axes``, its values a table of finite
    numbers (or null: no run completed) of len(y_values) rows of len(x_values)."""
    h = summary_fields(summary["heatmap"], path, {"values": list, "x_values": "numbers", "y_values": "numbers",
                                                  "x": str, "y": str, "statistic": str, "metric": str,
                                                  "pooled_axes": "strings"})
    for key in ("x", "y"):
        if h[key] not in axes:
            raise InputError(path, f"heatmap.{key}", f"expected one of {', '.join(axes)}, got {h[key][:60]!r}")
    rows = h["values"]
    if len(rows) != len(h["y_values"]) or any(not isinstance(row, list) or len(row) != len(h["x_values"])
                                               or not all(v is None or _finite(v) for v in row) for row in rows):
        raise InputError(path, "heatmap.values", f"expected {len(h['y_values'])} rows of {len(h['x_values'])} "
                                                 "finite numbers or null")
