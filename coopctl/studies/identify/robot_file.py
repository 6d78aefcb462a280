"""A robot file's generated model, and a new robot file of the same form with identified
parameters (never the user's own file: the files are returned, to be written into a results
folder).

Two forms are written (MODEL §1, §9):

- a two-link robot file (TOML): its ``[platform]``, ``[wheel]``, ``[link1]``, ``[link2]``
  inertials replaced (and ``geometry.d_c``, the platform's mass-centre offset it repeats);
- a ``[urdf]`` robot file: a copy of its URDF in which each body's identified inertial sits on
  the body's own link (expressed in that link's frame) and the links merged into the body
  (fixed joints, locked joints) carry none, each joint's ``<dynamics damping>`` is its
  identified ``<joint>.fv``; the new robot file names that URDF and gives the identified
  armature ``<joint>.Ia``.

An ``[arm]`` robot file (an arm URDF on a platform of the file's own) is not written: its
platform's inertials and its arm's live in two files, and its two wheels share one table.
Comments of the original are not kept (the header says where the file came from).
"""
from __future__ import annotations

import hashlib
import site
import sys
import tomllib
from pathlib import Path

import numpy as np
from lxml import etree

from coopctl.model.robot import RobotModel, find_model, load_robot
from coopctl.model_format.errors import InputError
from coopctl.model_format.inertial import STANDARD_PARAMETERS, Inertial, check_physical
from coopctl.model_format.limits import NAME_PATTERN
from coopctl.studies.identify.toml_text import toml_text

PACKAGE_SCHEME = "package://"
TWO_LINK_BODIES = ("platform", "wheel", "link1", "link2")
SUFFIX = "_identified"


def read_robot_file(path: str | Path) -> dict:
    """The TOML tables of a robot file, refused naming it when unreadable."""
    source = Path(path)
    try:
        return tomllib.loads(source.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(source, None, "no such robot file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise InputError(source, None, f"not a readable TOML robot file ({error})") from None


def model_of(robot_file: str | Path) -> RobotModel:
    """The generated model of ``robot_file`` (by its name, as a scenario finds it), refused
    when it is missing or was generated from another version of the file."""
    source = Path(robot_file)
    name = read_robot_file(source).get("name", source.stem)
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise InputError(source, "name", f"no valid robot name (got {str(name)[:80]!r})")
    try:
        folder = find_model(name)
    except InputError:
        raise InputError(source, None, f"no generated model {name!r}; run `python -m modelgen generate "
                                       f"{source}`") from None
    return load_robot(folder, robot_file=source)


def identified_name(name: str) -> str:
    return f"{name[:64 - len(SUFFIX)]}{SUFFIX}"


def _share_folders() -> list[Path]:
    """Where ``package://`` URDFs are installed (modelgen's search: the interpreter's prefixes'
    ``share``, each site-packages' ``cmeel.prefix/share``)."""
    prefixes = [Path(sys.prefix), Path(sys.base_prefix)]
    sites = [Path(p) for p in (*site.getsitepackages(), site.getusersitepackages())]
    return list(dict.fromkeys([p / "share" for p in prefixes] + [p / "cmeel.prefix" / "share" for p in sites]))


def _urdf_path(name: str, robot_file: Path, rob: RobotModel) -> Path:
    """The URDF a robot file's ``file`` names, checked to be the one the model was made from."""
    if name.startswith(PACKAGE_SCHEME):
        package, _, inside = name[len(PACKAGE_SCHEME):].partition("/")
        found = [folder / package / inside for folder in _share_folders() if (folder / package / inside).is_file()]
        if not found:
            raise InputError(robot_file, "urdf.file", f"{name} is not installed in this Python")
        path = found[0]
    else:
        path = robot_file.parent / name
    recorded = rob.manifest.get("urdf_files", {}).get(path.name)
    if not path.is_file() or hashlib.sha256(path.read_bytes()).hexdigest() != recorded:
        raise InputError(robot_file, "urdf.file", f"{path} is not the URDF {rob.name} was generated from")
    return path


def _inertial_element(inertial: Inertial, rotation: np.ndarray, origin: np.ndarray) -> etree._Element:
    """A URDF ``<inertial>`` of a body's inertial, in the frame of a link placed at (origin,
    rotation) in the body."""
    com = rotation.T @ (np.array(inertial.com) - origin)
    tensor = rotation.T @ inertial.tensor() @ rotation
    element = etree.Element("inertial")
    etree.SubElement(element, "origin", xyz=" ".join(repr(float(c)) for c in com), rpy="0 0 0")
    etree.SubElement(element, "mass", value=repr(float(inertial.mass)))
    etree.SubElement(element, "inertia", **{f"i{a}{b}": repr(float(tensor[i, j]))
                                            for (i, a), (j, b) in [((0, "x"), (0, "x")), ((0, "x"), (1, "y")),
                                                                   ((0, "x"), (2, "z")), ((1, "y"), (1, "y")),
                                                                   ((1, "y"), (2, "z")), ((2, "z"), (2, "z"))]})
    element.tail = "\n    "
    return element


def _urdf_text(path: Path, rob: RobotModel, inertials: dict[str, Inertial], values: dict[str, float],
               header: str) -> bytes:
    root = etree.fromstring(path.read_bytes(), etree.XMLParser(resolve_entities=False, no_network=True,
                                                                remove_blank_text=False))
    links = {link.get("name"): link for link in root.iter("link")}
    tree = rob.manifest["tree"]
    for body in tree["bodies"]:
        for link_name in body["links"]:
            link = links[link_name]
            for old in link.findall("inertial"):
                link.remove(old)
        own = body["links"][0]
        frame = tree["links"][own]
        links[own].insert(0, _inertial_element(inertials[body["name"]], np.array(frame["rotation"]),
                                               np.array(frame["xyz"])))
    for joint in root.iter("joint"):
        damping = values.get(f"{joint.get('name')}.fv")
        if damping is None:
            continue
        dynamics = joint.find("dynamics")
        if dynamics is None:
            dynamics = etree.SubElement(joint, "dynamics")
        dynamics.set("damping", repr(float(damping)))
    root.addprevious(etree.Comment(f" {header} "))
    return etree.tostring(root.getroottree(), xml_declaration=True, encoding="utf-8")


def identified_files(robot_file: str | Path, rob: RobotModel, standard: np.ndarray,
                     header: str) -> dict[str, bytes]:
    """The files of the robot file with standard parameters ``standard``, by file name (the
    robot file ``<name>_identified.toml`` and, for a URDF robot, its URDF); a form that is not
    written, or a body that is not physical, is refused (:class:`InputError`)."""
    source = Path(robot_file)
    data = read_robot_file(source)
    name = identified_name(rob.name)
    values = dict(zip(rob.standard_names, np.asarray(standard, dtype=float)))
    inertials = {body: inertial for body, inertial in rob.inertials(standard).items()
                 if set(rob.body_parameter_names[body]) <= set(STANDARD_PARAMETERS)}
    for body, inertial in inertials.items():
        check_physical(inertial, "the identified parameters", body)
    out = dict(data, name=name, description=f"{data.get('description', rob.name)} (identified)")
    files: dict[str, bytes] = {}
    if "arm" in data:
        raise InputError(source, "arm", "an [arm] robot file is not written with identified parameters (its "
                                        "inertials live in the file and the arm's URDF); identify.json has them")
    if "urdf" in data:
        urdf = _urdf_path(str(data["urdf"].get("file", "")), source, rob)
        files[f"{name}.urdf"] = _urdf_text(urdf, rob, inertials, values, header)
        armature = {n[:-3]: v for n, v in values.items() if n.endswith(".Ia")}
        out["urdf"] = {**data["urdf"], "file": f"{name}.urdf", **({"armature": armature} if armature else {})}
    else:
        for body in TWO_LINK_BODIES:
            inertial = inertials[body]
            out[body] = {"mass": inertial.mass, "com": list(inertial.com), "inertia": [list(r) for r in inertial.inertia]}
        # the file states the platform's mass-centre offset twice (MODEL §1): both say the estimate
        out["geometry"] = {**data.get("geometry", {}), "d_c": inertials["platform"].com[0]}
    files[f"{name}.toml"] = toml_text(out, header, inline=("urdf.locked",)).encode()
    return files
