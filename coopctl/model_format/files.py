"""Writing files without ever replacing one the project did not write.

Shared by the generator (generated models, URDF) and the runtime (scenes, caches): every
file is written through a temporary file in its folder and renamed into place, and a file
given by the user (``--out``) is written only when it is new or carries the header of the
command that wrote it before.
"""
from __future__ import annotations

import os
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
    if out.is_dir():
        raise InputError(where, None, f"{out} is a folder; give a file name")
    if out.exists() and header.encode() not in out.read_bytes()[:len(header.encode()) + 64]:
        raise InputError(where, None, f"{out} exists and was not written by `{command}` (it does "
                                      "not start with its header); it is not replaced")
