"""Writing files without ever replacing one the project did not write.

Shared by the generator (generated models, URDF) and the runtime (scenes, caches): every
file is written through a temporary file in its folder and renamed into place, and a file
given by the user (``--out``) is written only when it is new or carries the header of the
command that wrote it before.
"""
from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

from coopctl.model_format.errors import InputError


def write_atomically(path: Path, data: bytes, mode: int = 0o644) -> None:
    """Write through a temporary file in the same folder and rename it into place."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):                   # made by this call: ours to remove
            os.unlink(tmp)


KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISREG, "a file"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
         (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def mode_kind(mode: int) -> str:
    """What a file of ``st_mode`` ``mode`` is, in words (``a named pipe (FIFO)``, …)."""
    return next((kind for test, kind in KINDS if test(mode)), "not a regular file")


def file_kind(path: Path) -> str | None:
    """What ``path`` is (links followed), in words, or None when nothing is there."""
    try:
        return mode_kind(os.stat(path).st_mode)
    except (FileNotFoundError, NotADirectoryError):
        return None


def existing_ancestor(path: Path) -> Path:
    """The nearest of ``path`` and its parents that exists."""
    while not path.exists():
        path = path.parent
    return path


def check_output_file(out: Path, header: str, command: str, option: str = "--out") -> None:
    """Refuse to write ``out`` unless its folder exists and ``out`` is new or starts with
    ``header`` (written by ``command`` before)."""
    where = f"option {option}"
    if not out.parent.is_dir():
        raise InputError(where, None, f"the folder {out.parent} does not exist")
    kind = file_kind(out)
    if kind not in (None, "a file"):
        raise InputError(where, None, f"{out} is {kind}; give the name of a new file or of one "
                                      f"`{command}` wrote")
    if kind is not None and header.encode() not in _head(out, len(header.encode()) + 64):
        raise InputError(where, None, f"{out} exists and was not written by `{command}` (it does "
                                      "not start with its header); it is not replaced")


def _head(path: Path, size: int) -> bytes:
    with open(path, "rb") as handle:
        return handle.read(size)
