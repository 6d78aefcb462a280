"""The two-link robot file (MODEL §1, §6): its tables validated into a frozen description.

Every refusal happens here, before any derivation, and names the file, the key and the
reason (``coopctl.model_format.errors.InputError``).
"""
from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopctl.model_format.errors import InputError, InputErrors
from coopctl.model_format.inertial import (AXISYMMETRIC_Y_PARAMETERS, STANDARD_PARAMETERS, Inertial,
                                           body_parameters, parse_inertial)
from coopctl.model_format.limits import MAX_COND_J_E
from modelgen.toml_file import LENGTH_RANGE, length, name_and_description

QUASI_VELOCITIES = ("unicycle", "paper")
"""MODEL §1: η̇ = [v, ω] (non-singular) or the paper's η̇ = [ẏ, θ̇] (singular at sin θ = 0)."""

BODY_PARAMETERS: dict[str, tuple[str, ...]] = {
    "platform": STANDARD_PARAMETERS,
    "wheel": AXISYMMETRIC_Y_PARAMETERS,
    "link1": STANDARD_PARAMETERS,
    "link2": STANDARD_PARAMETERS,
}
"""The bodies of MODEL §1, in the order their parameters are stacked, with their parameters."""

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
        """Standard parameter names ``<body>.<param>``, in stacking order (MODEL §1)."""
        return [f"{body}.{p}" for body, params in BODY_PARAMETERS.items() for p in params]

    def urdf_hashes(self) -> dict[str, str]:
        """The URDF files it was described from: none."""
        return {}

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
        geometry[key] = length(table[key], source, f"geometry.{key}", key in _POSITIVE_LENGTHS)
    if geometry["d"] == 0.0:
        raise InputError(source, "geometry.d",
                         "arm mount on the wheel axle, d = 0: platform yaw and arm yaw then move "
                         "the gripper identically, so J_e is singular everywhere "
                         "(det J_e = -2 d l_2 sin θ_2); mount the arm off the axle")
    if abs(geometry["d"]) < LENGTH_RANGE[0]:
        raise InputError(source, "geometry.d",
                         f"arm mount {geometry['d']:g} m from the wheel axle: below "
                         f"{LENGTH_RANGE[0]:g} m platform yaw and arm yaw move the gripper almost "
                         "identically (det J_e = -2 d l_2 sin θ_2); mount the arm further off the axle")
    return geometry


def best_gripper_condition(geometry: Mapping[str, float], quasi_velocities: str) -> float:
    """The smallest cond(J_e) over the configurations where J_e is best conditioned (arm
    horizontal, sin θ_2 = −1; platform across X for the paper's quasi-velocities), checked
    before any derivation: J_e = ∂p_e/∂q H̄ with the gripper pose
    x_e = x + d cos θ − 2 l_2 sin θ_2 cos(θ + θ_1), y_e = y + d sin θ − 2 l_2 sin θ_2 sin(θ + θ_1),
    z_e = 2 l_1 − 2 l_2 cos θ_2, β_e = θ + θ_1 differentiated by hand."""
    d, l2 = geometry["d"], geometry["l_2"]
    best = np.inf
    for theta1 in np.linspace(-np.pi, np.pi, 9):
        theta, theta2 = np.pi / 2, 1.5 * np.pi
        s2, c2 = np.sin(theta2), np.cos(theta2)
        a = theta + theta1
        dp = np.array([   # rows x_e, y_e, z_e, β_e; columns x, y, θ, θ1, θ2
            [1, 0, -d * np.sin(theta) + 2 * l2 * s2 * np.sin(a), 2 * l2 * s2 * np.sin(a), -2 * l2 * c2 * np.cos(a)],
            [0, 1, d * np.cos(theta) - 2 * l2 * s2 * np.cos(a), -2 * l2 * s2 * np.cos(a), -2 * l2 * c2 * np.sin(a)],
            [0, 0, 0, 0, 2 * l2 * s2],
            [0, 0, 1, 1, 0]])
        platform = ([[np.cos(theta), 0], [np.sin(theta), 0], [0, 1]] if quasi_velocities == "unicycle"
                    else [[np.cos(theta) / np.sin(theta), 0], [1, 0], [0, 1]])
        H_bar = np.zeros((5, 4))
        H_bar[:3, :2] = platform
        H_bar[3:, 2:] = np.eye(2)
        best = min(best, float(np.linalg.cond(dp @ H_bar)))
    return best


MAX_ERRORS = 20
"""Errors of one file reported at once, as for scenario files."""


class _Errors:
    """The errors of one robot file's independent parts, collected so that the file is refused
    once with all of them (:class:`InputErrors`)."""

    def __init__(self):
        self.found: list[InputError] = []

    def attempt(self, check, *args):
        """``check(*args)``, or None when it refused (the error kept)."""
        try:
            return check(*args)
        except InputError as error:
            self.found.append(error)
            return None


def _body(data: Mapping, body: str, params: tuple[str, ...], source: Path) -> Inertial:
    if body not in data:
        raise InputError(source, body, "missing inertial table (mass, com, inertia)")
    inertial = parse_inertial(data[body], source, body)
    body_parameters(inertial, params, source, body)
    return inertial


def _quasi_velocities(data: Mapping, source: Path) -> str:
    quasi = data.get("quasi_velocities", "unicycle")
    if quasi not in QUASI_VELOCITIES:
        raise InputError(source, "quasi_velocities",
                         f"expected one of {', '.join(QUASI_VELOCITIES)}, got {quasi!r}")
    return quasi


def _conditioned(geometry: Mapping[str, float], quasi: str, source: Path) -> None:
    condition = best_gripper_condition(geometry, quasi)
    if condition > MAX_COND_J_E:
        raise InputError(source, "geometry",
                         f"J_e is numerically singular at every state: even with the arm "
                         f"horizontal cond(J_e) = {condition:.3g} > {MAX_COND_J_E:g} (d = "
                         f"{geometry['d']:g}, l_2 = {geometry['l_2']:g} are too small beside the "
                         "other lengths)")


def _mass_centre_agrees(platform: Inertial, geometry: Mapping[str, float], source: Path) -> None:
    com_x = platform.com[0]
    if abs(com_x - geometry["d_c"]) > 1e-12 * max(1.0, abs(com_x)):
        raise InputError(source, "platform.com",
                         f"x = {com_x} disagrees with geometry.d_c = {geometry['d_c']} "
                         "(both are the platform's mass-centre offset)")


def two_link_description(data: Mapping, source: Path, raw: bytes) -> RobotDescription:
    """The two-link robot of MODEL §1 from a robot file's tables, or :class:`InputErrors` with
    the errors of every part that could be checked (a check that needs a refused part waits)."""
    errors = _Errors()
    for key in sorted(set(data) - set(_TOP_KEYS)):
        errors.found.append(InputError(source, key, f"unknown key; a robot file has {', '.join(_TOP_KEYS)}"))
    named = errors.attempt(name_and_description, data, source)
    quasi = errors.attempt(_quasi_velocities, data, source)
    geometry = errors.attempt(_geometry, data.get("geometry"), source)
    if geometry is not None and quasi is not None:
        errors.attempt(_conditioned, geometry, quasi, source)
    inertials = {body: errors.attempt(_body, data, body, params, source) for body, params in BODY_PARAMETERS.items()}
    if geometry is not None and inertials["platform"] is not None:
        errors.attempt(_mass_centre_agrees, inertials["platform"], geometry, source)
    if errors.found:
        raise InputErrors(errors.found[:MAX_ERRORS], max(0, len(errors.found) - MAX_ERRORS))
    name, description = named
    return RobotDescription(name=name, description=description, quasi_velocities=quasi,
                            geometry=geometry, inertials=inertials, source=source,
                            source_sha256=hashlib.sha256(raw).hexdigest())
