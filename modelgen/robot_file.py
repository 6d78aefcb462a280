"""Read and validate a robot TOML file into a frozen description (SPEC §1, §6).

Every refusal happens here, before any derivation, and names the file, the key and the
reason (``coopctl.errors.InputError``).
"""
from __future__ import annotations

import hashlib
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from coopctl.errors import InputError
from coopctl.inertial import (AXISYMMETRIC_Y_PARAMETERS, STANDARD_PARAMETERS, Inertial,
                              body_parameters, parse_inertial)

QUASI_VELOCITIES = ("unicycle", "paper")
"""SPEC §1: η̇ = [v, ω] (non-singular) or the paper's η̇ = [ẏ, θ̇] (singular at sin θ = 0)."""

BODY_PARAMETERS: dict[str, tuple[str, ...]] = {
    "platform": STANDARD_PARAMETERS,
    "wheel": AXISYMMETRIC_Y_PARAMETERS,
    "link1": STANDARD_PARAMETERS,
    "link2": STANDARD_PARAMETERS,
}
"""The bodies of SPEC §1, in the order their parameters are stacked, with their parameters."""

GEOMETRY_KEYS = {
    "l": "half the axle length: wheel centres at (0, ±l, r) in the platform frame",
    "r": "wheel radius",
    "l_1": "half the height of link 1 (the column is 2 l_1 high)",
    "l_2": "half the length of link 2 (the link is 2 l_2 long)",
    "d": "arm mount point (d, 0, 0) in the platform frame, ahead of the axle",
    "d_c": "platform mass centre (d_c, 0, 0); must agree with platform.com",
}
_POSITIVE_LENGTHS = ("l", "r", "l_1", "l_2")
_TOP_KEYS = ("name", "description", "quasi_velocities", "geometry", *BODY_PARAMETERS)


@dataclass(frozen=True)
class RobotDescription:
    """One wheeled 2-DOF mobile manipulator: geometry (baked into the generated code) and the
    true inertials of its bodies (the defaults of the symbolic parameters)."""

    name: str
    description: str
    quasi_velocities: str
    geometry: Mapping[str, float]
    inertials: Mapping[str, Inertial]
    source: Path
    source_sha256: str

    def parameter_names(self) -> list[str]:
        """Standard parameter names ``<body>.<param>``, in stacking order (SPEC §1)."""
        return [f"{body}.{p}" for body, params in BODY_PARAMETERS.items() for p in params]

    def parameter_values(self) -> list[float]:
        """The robot file's values of :meth:`parameter_names`."""
        return [v for body, params in BODY_PARAMETERS.items()
                for v in body_parameters(self.inertials[body], params, self.source, body)]


def _geometry(table: object, source: Path) -> dict[str, float]:
    if not isinstance(table, Mapping):
        raise InputError(source, "geometry", "expected a table of lengths "
                                             f"({', '.join(GEOMETRY_KEYS)})")
    unknown = sorted(set(table) - set(GEOMETRY_KEYS))
    if unknown:
        raise InputError(source, f"geometry.{unknown[0]}",
                         f"unknown key; geometry has {', '.join(GEOMETRY_KEYS)}")
    geometry: dict[str, float] = {}
    for key, meaning in GEOMETRY_KEYS.items():
        if key not in table:
            raise InputError(source, f"geometry.{key}", f"missing key ({meaning})")
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(source, f"geometry.{key}",
                             f"expected a number in metres, got {type(value).__name__} {value!r}")
        if value != value or abs(value) == float("inf"):
            raise InputError(source, f"geometry.{key}", f"expected a finite number, got {value}")
        if key in _POSITIVE_LENGTHS and value <= 0:
            raise InputError(source, f"geometry.{key}", f"must be a positive length, got {value}")
        geometry[key] = float(value)
    if geometry["d"] == 0.0:
        raise InputError(source, "geometry.d",
                         "arm mount on the wheel axle, d = 0: platform yaw and arm yaw then move "
                         "the gripper identically, so J_e is singular everywhere "
                         "(det J_e = -2 d l_2 sin θ_2, SPEC §1); mount the arm off the axle")
    return geometry


def load_robot_file(path: str | Path) -> RobotDescription:
    """Parse ``path`` into a :class:`RobotDescription`, or raise :class:`InputError`."""
    source = Path(path)
    try:
        raw = source.read_bytes()
    except OSError as error:
        raise InputError(source, None, f"cannot read robot file: {error.strerror}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as error:
        raise InputError(source, None, f"not UTF-8 text: {error}") from None
    except tomllib.TOMLDecodeError as error:
        raise InputError(source, None, f"TOML syntax error: {error}") from None
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise InputError(source, unknown[0], f"unknown key; a robot file has {', '.join(_TOP_KEYS)}")

    name = data.get("name", source.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise InputError(source, "name", "expected a lower-case identifier ([a-z][a-z0-9_]*), "
                                         f"got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputError(source, "description", f"expected a string, got {description!r}")
    quasi = data.get("quasi_velocities", "unicycle")
    if quasi not in QUASI_VELOCITIES:
        raise InputError(source, "quasi_velocities",
                         f"expected one of {', '.join(QUASI_VELOCITIES)}, got {quasi!r}")
    geometry = _geometry(data.get("geometry"), source)

    inertials: dict[str, Inertial] = {}
    for body, params in BODY_PARAMETERS.items():
        if body not in data:
            raise InputError(source, body, "missing inertial table (mass, com, inertia)")
        inertials[body] = parse_inertial(data[body], source, body)
        body_parameters(inertials[body], params, source, body)
    com_x = inertials["platform"].com[0]
    if abs(com_x - geometry["d_c"]) > 1e-12 * max(1.0, abs(com_x)):
        raise InputError(source, "platform.com",
                         f"x = {com_x} disagrees with geometry.d_c = {geometry['d_c']} "
                         "(both are the platform's mass-centre offset)")
    return RobotDescription(name=name, description=description, quasi_velocities=quasi,
                            geometry=geometry, inertials=inertials, source=source,
                            source_sha256=hashlib.sha256(raw).hexdigest())
