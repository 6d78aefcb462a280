"""A URDF file, found where a robot file names it and read by ``urdf_parser_py`` (MODEL §9).

``file`` is relative to the robot file, or ``package://<package>/<path>`` of an installed
package (:func:`coopctl.model_format.urdf_location.locate_urdf`, the runtime's search too).
Only the robot's structure and inertials are read: meshes are never opened.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from lxml import etree
from urdf_parser_py import urdf
from urdf_parser_py.xml_reflection import core

from coopctl.model_format.errors import InputError
from coopctl.model_format.input_file import read_bytes

MAX_URDF_BYTES = 64 * 2**20
"""A URDF file without its meshes: the largest of example-robot-data's is about 1 MB."""


@dataclass(frozen=True)
class UrdfFile:
    """A parsed URDF: the ``urdf_parser_py`` robot, where it came from, its hash."""

    robot: urdf.Robot
    path: Path
    sha256: str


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
