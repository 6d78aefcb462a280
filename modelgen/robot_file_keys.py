"""Every key of a robot file (MODEL §1, §9), rendered by ``python -m modelgen.robot_file_keys``
as ``docs/reference/robot-keys.md``.

The robot-file readers (:mod:`modelgen.two_link_file`, :mod:`modelgen.urdf_robot_file`,
:func:`coopctl.model_format.inertial.parse_inertial`) check their keys in code rather than
against declarations; this module takes from them what they do declare — the key names of
each table, the geometry's meanings, the ranges — and adds each key's type, unit, default and
meaning. A key a reader accepts that is not described here, or one described here that no
reader accepts, stops the rendering (and so fails the test that the committed reference is
fresh).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from coopctl.model_format.inertial import _INERTIAL_KEYS, _URDF_INERTIA_KEYS, MAX_MASS, MAX_MOMENT, MAX_OFFSET
from modelgen import two_link_file, urdf_robot_file
from modelgen.toml_file import LENGTH_RANGE



def _number(value: float) -> str:
    """``0.001``, ``100``, ``1e6``: as a TOML file would say it."""
    return f"{value:g}".replace("e+0", "e").replace("e+", "e")


LOW, HIGH = (_number(bound) for bound in LENGTH_RANGE)
_LENGTH = f"{LOW} to {HIGH} m"
_INERTIAL = "table `{mass, com, inertia}`"


@dataclass(frozen=True)
class Described:
    """What the reference says of one key: type, unit, default ("—": required), range,
    required (when it qualifies "yes"), meaning (when the reader declares none)."""

    type: str
    unit: str = ""
    default: str = "—"
    range: str = ""
    required: str = ""
    meaning: str = ""


TOP = {
    "name": Described("string", default="the file's name",
                      meaning="the model's name, `generated/<name>/`: `[a-z][a-z0-9_]*`, at most 64 characters"),
    "description": Described("string", default='`""`', meaning="one line on what the robot is"),
    "quasi_velocities": Described(" or ".join(f'`"{q}"`' for q in two_link_file.QUASI_VELOCITIES),
                                  default='`"unicycle"`',
                                  meaning="ζ̇'s platform part: [v, ω] (non-singular) or the paper's [ẏ, θ̇] "
                                          "(singular at sin θ = 0, two-link robots only) (MODEL §1)"),
    "geometry": Described("table", required="two-link robots; an [arm] without [urdf]",
                          meaning="lengths baked into the generated code"),
    "platform": Described(_INERTIAL, "kg, m, kg m²", required="two-link robots; an [arm] without [urdf]",
                          meaning="the platform's inertial (frame: the axle midpoint on the ground)"),
    "wheel": Described(_INERTIAL, "kg, m, kg m²", required="two-link robots; an [arm] without [urdf]",
                       meaning="each wheel's inertial, axisymmetric about its axle y"),
    "link1": Described(_INERTIAL, "kg, m, kg m²", required="two-link robots",
                       meaning="the arm's yaw column (MODEL §1)"),
    "link2": Described(_INERTIAL, "kg, m, kg m²", required="two-link robots",
                       meaning="the arm's pitch link (MODEL §1)"),
    "urdf": Described("table", default="not set", required="no (a URDF robot: [urdf] or [arm])",
                      meaning="the whole robot from a URDF, or the base an [arm] is mounted on (MODEL §9)"),
    "arm": Described("table", default="not set", required="no",
                     meaning="an arm URDF mounted on the platform of [geometry], [platform], [wheel] or of [urdf]"),
}

_SIGNED = f"|value| {_LENGTH}"
GEOMETRY = {
    "l": Described("number", "m", range=_LENGTH), "r": Described("number", "m", range=_LENGTH),
    "l_1": Described("number", "m", range=_LENGTH), "l_2": Described("number", "m", range=_LENGTH),
    "d": Described("number", "m", range=f"{_SIGNED} (not 0: J_e would be singular everywhere)"),
    "d_c": Described("number", "m", range=f"|value| ≤ {HIGH} m"),
}

INERTIAL = {
    "mass": Described("number", "kg", range=f"≥ 0, ≤ {_number(MAX_MASS)}", meaning="the body's mass"),
    "com": Described("list of 3 numbers", "m", range=f"|entries| ≤ {_number(MAX_OFFSET)}",
                     meaning="the centre of mass in the body frame"),
    "inertia": Described("3×3 matrix, or table of " + ", ".join(_URDF_INERTIA_KEYS) + " (products default 0)",
                         "kg m²", range=f"symmetric, positive semi-definite, triangle inequality, "
                                        f"|entries| ≤ {_number(MAX_MOMENT)}",
                         meaning="the inertia about the centre of mass, body axes (as URDF's `<inertial>`)"),
}

_FILE = ("relative to the robot file, or `package://<package>/<path>` of a package installed in this Python")
_LOCKED = Described("table `{joint = value}`", "rad or m", default="`{}`",
                    meaning="joints held at a value (their bodies kept, rigidly)")
_ARMATURE = Described("number, or table `{joint = value}`", "kg m² or kg", default="0 each", range="≥ 0",
                      meaning="reflected rotor inertia (motor inertia × gear ratio²), which a URDF does not "
                              "hold: one value for every free joint of the file, or per joint")
URDF = {
    "file": Described("string", meaning=f"the URDF: {_FILE}"),
    "base": Described("string", meaning="its root link: the planar base joint moves it"),
    "left_wheel": Described("string", meaning="the left wheel's continuous joint on the base"),
    "right_wheel": Described("string", meaning="the right wheel's continuous joint on the base"),
    "wheel_radius": Described("number", "m", default="the wheels' collision cylinders' radius", range=_LENGTH,
                              meaning="the wheels' radius"),
    "gripper": Described("string", required="unless an [arm] is mounted",
                         meaning="the link that grasps (with an [arm]: the arm's, given in [arm])"),
    "locked": _LOCKED,
    "armature": _ARMATURE,
}

ARM = {
    "file": Described("string", meaning=f"the arm's URDF: {_FILE}"),
    "mount": Described("table", meaning="where its root link is fixed"),
    "gripper": Described("string", meaning="the arm's link that grasps"),
    "locked": _LOCKED,
    "armature": _ARMATURE,
}

MOUNT = {
    "parent": Described("string", meaning="the base's link the arm is fixed to (`platform` for the file's own)"),
    "xyz": Described("list of 3 numbers", "m", meaning="the arm's root link's origin in the parent's frame"),
    "rpy": Described("list of 3 numbers", "rad", default="`[0, 0, 0]`",
                     meaning="its orientation as URDF's roll, pitch, yaw"),
}


def _table(keys: Sequence[str], described: Mapping[str, Described], meanings: Mapping[str, str],
           where: str) -> list[str]:
    """The rows of the keys a reader accepts (``keys``) from their descriptions; a key
    without a description, or a description of no accepted key, is an error here."""
    missing, extra = sorted(set(keys) - set(described)), sorted(set(described) - set(keys))
    if missing or extra:
        raise KeyError(f"{where}: the readers accept {missing} undescribed; {extra} described but not accepted")
    lines = ["| key | type | unit | default | range | required | meaning |", "|---|---|---|---|---|---|---|"]
    for key in keys:
        d = described[key]
        required = d.required or ("yes" if d.default == "—" else "no")
        cells = (f"`{key}`", d.type, d.unit, d.default, d.range, required, meanings.get(key, d.meaning))
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return lines + [""]


def reference() -> str:
    """The Markdown reference of every robot-file key."""
    top = list(dict.fromkeys((*two_link_file._TOP_KEYS, *urdf_robot_file.TOP_KEYS)))
    lines = [
        "# Robot-file keys", "",
        "Generated by `python -m modelgen.robot_file_keys` from the keys the robot-file readers "
        "accept; do not edit it by hand. A robot file is TOML, of one of two forms: the two-link "
        "robot of MODEL §1 (`[geometry]` and the four bodies' inertials), or a robot that names a "
        "URDF (`[urdf]`, `[arm]` or both, MODEL §9; [docs/urdf-robots.md](../urdf-robots.md)). "
        "`python -m modelgen generate FILE` derives its model; `coopctl check FILE` validates it "
        "without generating. Every refusal names the file, the key and the reason.", "",
        "## Top level", "", *_table(top, TOP, {}, "top level"),
        "## `[geometry]` of a two-link robot", "",
        *_table(tuple(two_link_file.GEOMETRY_KEYS), GEOMETRY, two_link_file.GEOMETRY_KEYS, "geometry"),
        f"Besides the ranges, the arm's best-conditioned J_e (arm horizontal) must have cond(J_e) ≤ "
        f"the runtime's singularity bound, and `d_c` must equal `platform.com`'s x.", "",
        "## `[geometry]` of an `[arm]` on the file's own platform", "",
        *_table(tuple(urdf_robot_file.PLATFORM_GEOMETRY), {k: GEOMETRY[k] for k in ("l", "r")},
                urdf_robot_file.PLATFORM_GEOMETRY, "arm platform geometry"),
        "## A body's inertial: `[platform]`, `[wheel]`, `[link1]`, `[link2]`", "",
        *_table(_INERTIAL_KEYS, INERTIAL, {}, "inertial"),
        "## `[urdf]`", "", *_table(urdf_robot_file.URDF_KEYS, URDF, {}, "urdf"),
        "## `[arm]`", "", *_table(urdf_robot_file.ARM_KEYS, ARM, {}, "arm"),
        "## `[arm.mount]`", "", *_table(urdf_robot_file.MOUNT_KEYS, MOUNT, {}, "arm.mount"),
    ]
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    print(reference(), end="")
