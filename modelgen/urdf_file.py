"""A URDF file, found where a robot file names it and read by ``urdf_parser_py`` (MODEL §9).

``file`` is relative to the robot file, or ``package://<package>/<path>``: a package's
shared files as an installed package lays them out, ``<prefix>/share/<package>/<path>``,
searched in the current interpreter's prefixes and in the ``cmeel.prefix`` folder of each
site-packages (where ``pip install example-robot-data`` puts its robots). Only the robot's
structure and inertials are read: meshes are never opened.
"""
from __future__ import annotations

import hashlib
import site
import sys
from dataclasses import dataclass
from pathlib import Path

from lxml import etree
from urdf_parser_py import urdf
from urdf_parser_py.xml_reflection import core

from coopctl.model_format.errors import InputError
from coopctl.model_format.files import file_kind
from coopctl.model_format.input_file import read_bytes

MAX_URDF_BYTES = 64 * 2**20
"""A URDF file without its meshes: the largest of example-robot-data's is about 1 MB."""
PACKAGE_SCHEME = "package://"
KNOWN_PACKAGES = {"example-robot-data": "pip install example-robot-data"}
"""How to get a package whose robots the shipped robot files name."""


@dataclass(frozen=True)
class UrdfFile:
    """A parsed URDF: the ``urdf_parser_py`` robot, where it came from, its hash."""

    robot: urdf.Robot
    path: Path
    sha256: str


def _share_folders() -> list[Path]:
    prefixes = [Path(sys.prefix), Path(sys.base_prefix)]
    site_folders = [Path(p) for p in (*site.getsitepackages(), site.getusersitepackages())]
    folders = [p / "share" for p in prefixes] + [p / "cmeel.prefix" / "share" for p in site_folders]
    return list(dict.fromkeys(folders))


def locate_urdf(name: str, robot_file: Path, key: str) -> Path:
    """The file a robot file's ``file = name`` means (see the module docstring)."""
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
    folders = _share_folders()
    for folder in folders:
        if (folder / package / inside).is_file():
            return folder / package / inside
    hint = KNOWN_PACKAGES.get(package, f"install the package that ships {package}")
    raise InputError(robot_file, key, f"{name} is not installed in this Python "
                                      f"({', '.join(map(str, folders))}); get it with `{hint}`")


def read_urdf(path: Path) -> UrdfFile:
    """Parse ``path``; a file that is not XML, or not a URDF, is refused naming the element."""
    raw = read_bytes(path, "URDF file", MAX_URDF_BYTES)
    parser = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False)
    try:
        root = etree.fromstring(raw, parser)
    except etree.XMLSyntaxError as error:
        raise InputError(path, None, f"not XML: {error}") from None
    if root.tag != "robot":
        raise InputError(path, f"<{root.tag}>", "not a URDF: the root element must be <robot>")
    warnings: list[str] = []
    # unknown tags (<gazebo>, a transmission's <offset>, …) are the parser's warnings, not errors
    reporter, core.on_error = core.on_error, warnings.append
    try:
        robot = urdf.Robot.from_xml(root, core.Path("robot", tree=etree.ElementTree(root)))
    except core.ParseError as error:
        raise InputError(path, str(error.path), str(error.e)) from None
    except (AssertionError, ValueError, TypeError, AttributeError) as error:
        raise InputError(path, None, f"not a valid URDF: {error}") from None
    finally:
        core.on_error = reporter
    return UrdfFile(robot=robot, path=path, sha256=hashlib.sha256(raw).hexdigest())
