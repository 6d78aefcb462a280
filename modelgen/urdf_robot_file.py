"""Robot files that name a URDF (MODEL §9), read into a frozen description.

Three forms:

- ``[urdf]`` alone: the whole robot — ``file``, ``base`` (its root link), ``left_wheel``,
  ``right_wheel`` (continuous joints of the base), ``gripper`` (a link), optional
  ``wheel_radius`` (else the wheels' collision cylinders give it), ``locked``
  (``{joint = value}``: held at the value, their bodies kept rigidly) and ``armature``
  (the reflected rotor inertia a URDF does not hold: ``{joint = value}`` [kg m² or kg], or
  one value for every free joint of the file);
- ``[arm]`` on a platform the file describes: ``[geometry]`` (``l``, ``r``), ``[platform]``
  and ``[wheel]`` as in MODEL §1, and ``[arm]`` with ``file``, ``gripper``, ``locked`` and
  ``mount = {parent, xyz, rpy}`` (the arm's root link in the parent link's frame);
- ``[arm]`` on a base URDF: ``[urdf]`` without ``gripper``, and ``[arm]`` as above.

Every refusal names the file (the robot file or the URDF), the key or element and why.
"""
from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from urdf_parser_py import urdf

from coopctl.model_format.errors import InputError
from coopctl.model_format.inertial import AXISYMMETRIC_Y_PARAMETERS, body_parameters, parse_inertial
from coopctl.model_format.urdf_location import locate_urdf
from modelgen.rigid_tree import RigidTree, Sources, rigid_tree
from modelgen.toml_file import length, name_and_description
from modelgen.urdf import PLATFORM, WHEEL_JOINTS, platform_robot
from modelgen.urdf_file import UrdfFile, read_urdf

TOP_KEYS = ("name", "description", "quasi_velocities", "urdf", "arm", "geometry", "platform", "wheel")
URDF_KEYS = ("file", "base", "left_wheel", "right_wheel", "wheel_radius", "gripper", "locked", "armature")
ARM_KEYS = ("file", "mount", "gripper", "locked", "armature")
FREE_JOINTS = ("revolute", "prismatic", "continuous")
MOUNT_KEYS = ("parent", "xyz", "rpy")
PLATFORM_GEOMETRY = {"l": "half the axle length: wheel centres at (0, ±l, r)", "r": "wheel radius"}
MOUNT_JOINT = "arm_mount_joint"


@dataclass(frozen=True)
class UrdfRobotDescription:
    """A mobile manipulator from URDF: the composed URDF robot, its rigid tree, and the
    files it came from with their hashes."""

    name: str
    description: str
    robot: urdf.Robot
    tree: RigidTree
    source: Path
    source_sha256: str
    urdf_files: tuple[UrdfFile, ...]
    quasi_velocities: str = "unicycle"

    def parameter_names(self) -> list[str]:
        return self.tree.parameter_names()

    def parameter_values(self) -> list[float]:
        return self.tree.parameter_values()

    def urdf_hashes(self) -> dict[str, str]:
        """Each URDF file's name and SHA-256, as the manifest records them."""
        return {f.path.name: f.sha256 for f in self.urdf_files}


def _table(data: Mapping, key: str, keys: tuple[str, ...], source: Path) -> Mapping:
    table = data[key]
    if not isinstance(table, Mapping):
        raise InputError(source, key, f"expected a table with {', '.join(keys)}")
    unknown = sorted(set(table) - set(keys))
    if unknown:
        raise InputError(source, f"{key}.{unknown[0]}", f"unknown key; [{key}] has {', '.join(keys)}")
    return table


def _string(table: Mapping, key: str, where: str, source: Path) -> str:
    if key not in table:
        raise InputError(source, f"{where}.{key}", "missing key")
    value = table[key]
    if not isinstance(value, str) or not value:
        raise InputError(source, f"{where}.{key}", f"expected a name, got {value!r}")
    return value


def _numbers(value: object, count: int, source: Path, key: str) -> list[float]:
    if (not isinstance(value, list) or len(value) != count
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or v != v
                   or abs(v) == float("inf") for v in value)):
        raise InputError(source, key, f"expected a list of {count} finite numbers, got {value!r}")
    return [float(v) for v in value]


def _locked(table: Mapping, where: str, source: Path) -> dict[str, float]:
    locked = table.get("locked", {})
    if not isinstance(locked, Mapping):
        raise InputError(source, f"{where}.locked", "expected a table {joint = value}")
    for joint, value in locked.items():
        if not _finite(value):
            raise InputError(source, f"{where}.locked.{joint}", f"expected a finite number, got {value!r}")
    return {joint: float(value) for joint, value in locked.items()}


def _finite(value: object) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float)) and value == value
            and abs(value) != float("inf"))


def _armature(table: Mapping, where: str, source: Path, robot: urdf.Robot, skip: set[str]) -> dict[str, float]:
    """``armature`` of a [urdf] or [arm] table by joint: a table as given, one number for
    every free joint of the table's URDF except ``skip`` (wheels, locked joints)."""
    if "armature" not in table:
        return {}
    value, key = table["armature"], f"{where}.armature"
    if _finite(value):
        if value < 0:
            raise InputError(source, key, f"an armature is non-negative, got {value}")
        return {j.name: float(value) for j in robot.joints if j.type in FREE_JOINTS and j.name not in skip}
    if not isinstance(value, Mapping):
        raise InputError(source, key, "expected a number (every free joint) or a table {joint = value}")
    for joint, v in value.items():
        if not _finite(v) or v < 0:
            raise InputError(source, f"{key}.{joint}", f"expected a non-negative finite number, got {v!r}")
    return {joint: float(v) for joint, v in value.items()}


def _read(table: Mapping, where: str, source: Path) -> UrdfFile:
    return read_urdf(locate_urdf(_string(table, "file", where, source), source, f"{where}.file"))


def _toml_platform(data: Mapping, source: Path) -> urdf.Robot:
    """The platform of ``[geometry]`` (l, r), ``[platform]``, ``[wheel]`` (MODEL §1)."""
    for key in ("geometry", "platform", "wheel"):
        if key not in data:
            raise InputError(source, key, "missing table: an [arm] without [urdf] is mounted on the "
                                          "platform of [geometry], [platform] and [wheel]")
    geometry = _table(data, "geometry", tuple(PLATFORM_GEOMETRY), source)
    lengths = {}
    for key, meaning in PLATFORM_GEOMETRY.items():
        if key not in geometry:
            raise InputError(source, f"geometry.{key}", f"missing key ({meaning})")
        lengths[key] = length(geometry[key], source, f"geometry.{key}", True)
    platform = parse_inertial(data["platform"], source, "platform")
    wheel = parse_inertial(data["wheel"], source, "wheel")
    body_parameters(wheel, AXISYMMETRIC_Y_PARAMETERS, source, "wheel")
    l, r = lengths["l"], lengths["r"]
    return platform_robot(PLATFORM, l, r, platform, wheel, 2 * (l + r))


def _mounted(name: str, base: urdf.Robot, arm: urdf.Robot, mount: Mapping, source: Path) -> urdf.Robot:
    """``arm``'s root link fixed to ``mount.parent`` of ``base`` at ``mount.xyz``, ``rpy``."""
    unknown = sorted(set(mount) - set(MOUNT_KEYS))
    if unknown:
        raise InputError(source, f"arm.mount.{unknown[0]}", f"unknown key; mount has {', '.join(MOUNT_KEYS)}")
    parent = _string(mount, "parent", "arm.mount", source)
    if parent not in base.link_map:
        raise InputError(source, "arm.mount.parent", f"no link {parent!r} in the base "
                         f"({', '.join(sorted(base.link_map)[:12])}{', …' if len(base.link_map) > 12 else ''})")
    xyz = _numbers(mount.get("xyz"), 3, source, "arm.mount.xyz")
    rpy = _numbers(mount.get("rpy", [0.0, 0.0, 0.0]), 3, source, "arm.mount.rpy")
    roots = [link.name for link in arm.links if link.name not in {j.child for j in arm.joints}]
    robot = urdf.Robot(name)
    for part in (base, arm):
        for link in part.links:
            if link.name in robot.link_map:
                raise InputError(source, "arm.file", f"link {link.name} is in both the base and the "
                                                     "arm: their link names must differ")
            robot.add_link(link)
        for joint in part.joints:
            if joint.name in robot.joint_map or joint.name == MOUNT_JOINT:
                raise InputError(source, "arm.file", f"joint {joint.name} is in both the base and "
                                                     "the arm: their joint names must differ")
            robot.add_joint(joint)
    if len(roots) == 1:
        robot.add_joint(urdf.Joint(name=MOUNT_JOINT, parent=parent, child=roots[0], joint_type="fixed",
                                   origin=urdf.Pose(xyz=xyz, rpy=rpy)))
    return robot


def urdf_robot_description(data: Mapping, source: Path, raw: bytes) -> UrdfRobotDescription:
    """The description of a robot file that has ``[urdf]`` or ``[arm]``."""
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise InputError(source, unknown[0], f"unknown key; a robot file naming a URDF has "
                                             f"{', '.join(TOP_KEYS)}")
    name, description = name_and_description(data, source)
    if data.get("quasi_velocities", "unicycle") != "unicycle":
        raise InputError(source, "quasi_velocities", "a URDF robot has the unicycle quasi-velocities "
                         "[v, omega, joint rates] (MODEL §9)")
    files: list[UrdfFile] = []
    locked: dict[str, float] = {}
    locked_in: dict[str, str] = {}
    element_files: dict[str, Path] = {}
    if "urdf" in data:
        for key in ("geometry", "platform", "wheel"):
            if key in data:
                raise InputError(source, key, "a robot with [urdf] takes its platform from the URDF: "
                                              f"[{key}] describes a platform of its own")
        table = _table(data, "urdf", URDF_KEYS, source)
        files.append(_read(table, "urdf", source))
        base_robot = files[0].robot
        base, wheels = _string(table, "base", "urdf", source), tuple(
            _string(table, key, "urdf", source) for key in ("left_wheel", "right_wheel"))
        radius = table.get("wheel_radius")
        if radius is not None:
            radius = length(radius, source, "urdf.wheel_radius", True)
        locked.update(_locked(table, "urdf", source))
        locked_in.update(dict.fromkeys(locked, "urdf"))
        if "arm" in data and "gripper" in table:
            raise InputError(source, "urdf.gripper", "with an [arm] the gripper is the arm's: give it in [arm]")
        gripper = None if "arm" in data else _string(table, "gripper", "urdf", source)
        element_files.update({e.name: files[0].path for e in (*base_robot.links, *base_robot.joints)})
    else:
        base_robot = _toml_platform(data, source)
        base, wheels, radius, gripper = PLATFORM, WHEEL_JOINTS, None, None
    robot = base_robot
    if "arm" in data:
        arm = _table(data, "arm", ARM_KEYS, source)
        files.append(_read(arm, "arm", source))
        if "mount" not in arm or not isinstance(arm["mount"], Mapping):
            raise InputError(source, "arm.mount", "expected a table {parent, xyz, rpy}")
        robot = _mounted(name, base_robot, files[-1].robot, arm["mount"], source)
        element_files.update({e.name: files[-1].path for e in (*files[-1].robot.links, *files[-1].robot.joints)})
        element_files[MOUNT_JOINT] = source
        gripper = _string(arm, "gripper", "arm", source)
        for joint, value in _locked(arm, "arm", source).items():
            locked[joint], locked_in[joint] = value, "arm"
    armature: dict[str, float] = {}
    armature_in: dict[str, str] = {}
    skip = set(locked) | set(wheels)
    for where, part in (("urdf", files[0].robot if "urdf" in data else None),
                        ("arm", files[-1].robot if "arm" in data else None)):
        if part is not None:
            given = _armature(data[where], where, source, part, skip)
            armature.update(given)
            armature_in.update(dict.fromkeys(given, where))
    keys = {f"locked.{joint}": f"{where}.locked.{joint}" for joint, where in locked_in.items()}
    keys |= {f"armature.{joint}": f"{where}.armature.{joint}" for joint, where in armature_in.items()}
    keys["gripper"] = "arm.gripper" if "arm" in data else "urdf.gripper"
    tree = rigid_tree(robot, Sources(default=files[0].path if "urdf" in data else source,
                                     robot_file=source, elements=element_files, keys=keys),
                      base=base, wheel_joints=wheels, gripper=gripper, locked=locked,
                      wheel_radius=radius, armature=armature)
    return UrdfRobotDescription(name=name, description=description, robot=robot, tree=tree,
                                source=source, source_sha256=hashlib.sha256(raw).hexdigest(),
                                urdf_files=tuple(files))
