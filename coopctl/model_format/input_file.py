"""Reading the files a user names — robot, URDF, scenario and sweep files, results, manifests,
cache entries: regular files only, bounded in size and in nesting, decoded as UTF-8 whatever
the locale, each refusal one :class:`~coopctl.model_format.errors.InputError` naming the file.

A named pipe, a device or a folder where a file is read is refused by what it is, before it is
opened for reading (so nothing waits on a pipe or reads a device without end); a file is read
up to its bound and no further, and a document nested deeper than :data:`MAX_DEPTH` is refused
(a parser's recursion would fail on it, or the code reading it).
"""
from __future__ import annotations

import json
import os
import stat
import tomllib
from pathlib import Path

from coopctl.model_format.errors import InputError
from coopctl.model_format.files import mode_kind

MAX_TEXT_BYTES = 16 * 2**20
"""A robot, scenario or sweep file, a summary, a manifest: the largest committed one (a URDF
robot's manifest) is 130 kB."""
MAX_DEPTH = 32
"""Tables and arrays nested in a document: the deepest the project writes or reads is 4."""


def open_regular(path: Path, what: str):
    """``path`` opened for reading as a binary file, refused unless it is a regular file (a
    pipe is opened without waiting for a writer, then refused)."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise InputError(path, None, f"no such {what}") from None
    except OSError as error:
        raise InputError(path, None, f"cannot read the {what}: {error.strerror}") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise InputError(path, None, f"is {mode_kind(mode)}, not a regular file: expected a {what}")
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def read_bytes(path: Path, what: str, limit: int = MAX_TEXT_BYTES) -> bytes:
    """The bytes of the regular file ``path`` (a ``what``), at most ``limit`` of them."""
    with open_regular(path, what) as handle:
        data = handle.read(limit + 1)
    if len(data) > limit:
        raise InputError(path, None, f"is larger than {limit // 2**20} MiB: too large for a {what}")
    return data


def decode(data: bytes, path: Path) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise InputError(path, None, f"not UTF-8 text: {error}") from None


def read_text(path: Path, what: str, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path`` (a ``what``), at most ``limit`` bytes."""
    return decode(read_bytes(path, what, limit), Path(path))


def nesting(document: object) -> int:
    """How deep tables and arrays nest in ``document`` (0 for a plain value), counted
    without recursion."""
    deepest, pending = 0, [(document, 0)]
    while pending:
        value, depth = pending.pop()
        children = value.values() if isinstance(value, dict) else value if isinstance(value, list) else None
        if children is None:
            continue
        deepest = max(deepest, depth + 1)
        if deepest > MAX_DEPTH:
            return deepest
        pending.extend((child, depth + 1) for child in children)
    return deepest


def _shallow(document, path: Path):
    if nesting(document) > MAX_DEPTH:
        raise InputError(path, None, f"nests tables or arrays more than {MAX_DEPTH} deep")
    return document


def parse_toml(text: str, path: Path) -> dict:
    """The TOML document ``text`` of ``path``, refused when it is not TOML or too deep."""
    try:
        return _shallow(tomllib.loads(text), path)
    except tomllib.TOMLDecodeError as error:
        raise InputError(path, None, f"TOML syntax error: {error}") from None
    except RecursionError:
        raise InputError(path, None, f"nests tables or arrays more than {MAX_DEPTH} deep") from None


def read_toml(path: Path, what: str) -> dict:
    """The TOML file ``path`` (a ``what``) as a table."""
    return parse_toml(read_text(path, what), Path(path))


def read_json(path: Path, what: str, limit: int = MAX_TEXT_BYTES):
    """The JSON file ``path`` (a ``what``)."""
    text = read_text(path, what, limit)
    try:
        return _shallow(json.loads(text), Path(path))
    except RecursionError:
        raise InputError(path, None, f"nests objects or arrays more than {MAX_DEPTH} deep") from None
    except ValueError as error:
        raise InputError(path, None, f"not JSON ({error})") from None
