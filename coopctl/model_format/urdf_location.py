"""Where a robot file's URDF is (MODEL §9): the one search the generator (``modelgen``) and the
runtime (identification rewriting a URDF robot file) both use.

``file`` is relative to the robot file, or ``package://<package>/<path>``: a package's shared
files as an installed package lays them out, ``<prefix>/share/<package>/<path>``, searched in
the current interpreter's prefixes and in the ``cmeel.prefix`` folder of each site-packages
(where ``pip install example-robot-data`` puts its robots).
"""
from __future__ import annotations

import site
import sys
from pathlib import Path

from coopctl.model_format.errors import InputError
from coopctl.model_format.files import file_kind

PACKAGE_SCHEME = "package://"
KNOWN_PACKAGES = {"example-robot-data": "pip install example-robot-data"}
"""How to get a package whose robots the shipped robot files name."""


def share_folders() -> list[Path]:
    """The folders ``package://`` names are searched in, in order (module docstring)."""
    prefixes = [Path(sys.prefix), Path(sys.base_prefix)]
    site_folders = [Path(p) for p in (*site.getsitepackages(), site.getusersitepackages())]
    folders = [p / "share" for p in prefixes] + [p / "cmeel.prefix" / "share" for p in site_folders]
    return list(dict.fromkeys(folders))


def locate_urdf(name: str, robot_file: Path, key: str) -> Path:
    """The file a robot file's ``file = name`` (its key ``key``) means (module docstring);
    refused naming the robot file and the key when there is none."""
    if not name.startswith(PACKAGE_SCHEME):
        path = robot_file.parent / name
        kind = file_kind(path)
        if kind != "a file":
            raise InputError(robot_file, key, f"no URDF file {path}" if kind is None
                             else f"{path} is {kind}, not a URDF file")
        return path
    package, _, inside = name[len(PACKAGE_SCHEME):].partition("/")
    if not package or not inside:
        raise InputError(robot_file, key, f"{name!r}: expected package://<package>/<path>")
    folders = share_folders()
    for folder in folders:
        if (folder / package / inside).is_file():
            return folder / package / inside
    hint = KNOWN_PACKAGES.get(package, f"install the package that ships {package}")
    raise InputError(robot_file, key, f"{name} is not installed in this Python "
                                      f"({', '.join(map(str, folders))}); get it with `{hint}`")
