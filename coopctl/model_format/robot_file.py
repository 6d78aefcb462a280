"""A robot file as the runtime meets it: recognised by its keys, and validated by the
generator's own reader (``python -m modelgen check``) in a process of its own, so that the
runtime never imports the generator (or sympy) and a robot file is checked by the one reader
that generation uses."""
from __future__ import annotations

import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

from coopctl.model_format.errors import InputError
from coopctl.model_format.input_file import read_toml

ROBOT_FILE_KEYS = frozenset({"quasi_velocities", "geometry", "platform", "wheel", "link1", "link2", "urdf", "arm"})
"""The top-level keys only a robot file has (both forms, MODEL §1, §9; ``name`` and
``description`` every file has)."""


def robot_file_tables(path: str | Path) -> Mapping | None:
    """The TOML tables of ``path`` when it is a readable TOML file with a robot file's keys,
    else None (a missing or broken file is left to the reader that says what is wrong)."""
    try:                                 # bounded: a pipe or a device is not read
        data = read_toml(Path(path), "robot file")
    except InputError:
        return None
    return data if ROBOT_FILE_KEYS & set(data) else None


def check_robot_file(path: str | Path) -> subprocess.CompletedProcess:
    """Validate a robot file without generating anything: ``python -m modelgen check PATH``
    (exit status 0 valid, 2 refused with every error it found; its lines captured)."""
    return subprocess.run([sys.executable, "-m", "modelgen", "check", str(path)], capture_output=True, text=True)
