"""A robot file's generated model, and a new robot file of the same form with identified
parameters (never the user's own file: the files are returned, to be written into a results
folder).

Every form is written (MODEL §1, §9):

- a two-link robot file (TOML): its ``[platform]``, ``[wheel]``, ``[link1]``, ``[link2]``
  inertials replaced (and ``geometry.d_c``, the platform's mass-centre offset it repeats);
- a ``[urdf]`` robot file: a copy of its URDF in which each body's identified inertial sits on
  the body's own link (expressed in that link's frame) and the links merged into the body
  (fixed joints, locked joints) carry none, each joint's ``<dynamics damping>`` is its
  identified ``<joint>.fv``; the new robot file names that URDF and gives the identified
  armature ``<joint>.Ia``;
- an ``[arm]`` robot file: the arm's URDF copied so (``<name>_arm.urdf``) and its armature in
  ``[arm]``; its base a ``[urdf]`` one as above, or the file's own platform, whose
  ``[platform]`` and ``[wheel]`` tables are replaced. One ``[wheel]`` table gives both wheels,
  its mass centre on the axle, and nothing gives their joints' damping: that form
  (:func:`form_of`) ties the wheels and keeps their axial mass offsets and their joints' damping
  at the robot file's values; parameters outside it are refused.

Comments of the original are not kept (the header says where the file came from).
"""
from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path

import numpy as np
from lxml import etree

from coopctl.model.robot import RobotModel, find_model, load_robot
from coopctl.model_format.errors import InputError
from coopctl.model_format.inertial import STANDARD_PARAMETERS, Inertial, check_physical
from coopctl.model_format.limits import NAME_PATTERN
from coopctl.model_format.urdf_location import locate_urdf
from coopctl.studies.identify.consistent import Form
from coopctl.studies.identify.toml_text import toml_text

TWO_LINK_BODIES = ("platform", "wheel", "link1", "link2")
PLATFORM_BODIES = {"platform": "platform", "wheel": "wheel_left"}
"""An [arm] robot file's own platform: its tables and the bodies they give (the right wheel
is the left one's twin, :func:`form_of`)."""
TWIN_WHEEL = "wheel_right"
WHEEL_JOINTS = ("wheel_left_joint", "wheel_right_joint")
SUFFIX = "_identified"
FORM_TOLERANCE = 1e-9
"""Relative: how far a parameter may be from what the form states (tied or fixed) and still
be written as it."""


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


def form_of(robot_file: str | Path, rob: RobotModel) -> Form:
    """What ``robot_file``'s form can state of ``rob``'s standard parameters (module
    docstring): an ``[arm]`` on the file's own platform ties the right wheel's parameters to
    the left's and fixes the wheels' axial mass offsets and their joints' damping; every other
    form states them all."""
    data = read_robot_file(robot_file)
    if "arm" not in data or "urdf" in data:
        return Form()
    index = {name: k for k, name in enumerate(rob.standard_names)}
    left = PLATFORM_BODIES["wheel"]
    tied = tuple((index[f"{left}.{p}"], index[f"{TWIN_WHEEL}.{p}"]) for p in rob.body_parameter_names[left])
    # the [wheel] table's mass centre is on the axle (modelgen's check), and no key gives damping
    fixed = tuple(index[name] for name in (f"{left}.my", f"{TWIN_WHEEL}.my", *(f"{j}.fv" for j in WHEEL_JOINTS))
                  if name in index)
    return Form(tied=tuple(pair for pair in tied if pair[0] not in fixed), fixed=fixed)


def _check_form(source: Path, rob: RobotModel, standard: np.ndarray, form: Form) -> None:
    """Refuse parameters the form cannot state (naming the first)."""
    names, defaults = rob.standard_names, rob.standard_defaults()
    pairs = [(i, j, standard[j]) for i, j in form.tied] + [(k, k, defaults[k]) for k in form.fixed]
    for i, j, stated in pairs:
        if abs(standard[i] - stated) > FORM_TOLERANCE * max(abs(standard[i]), abs(stated), 1e-12):
            what = (f"{names[i]} = {standard[i]:.6g} and {names[j]} = {stated:.6g} differ: one [wheel] table gives "
                    "both" if i != j else f"{names[i]} = {standard[i]:.6g}, not the robot file's {stated:.6g}: the "
                    "file's own platform cannot state it")
            raise InputError(source, "wheel", f"the identified parameters are not of this robot file's form ({what})")


def _urdf_path(name: str, robot_file: Path, key: str, rob: RobotModel) -> Path:
    """The URDF a robot file's ``key`` names, checked to be one the model was made from."""
    path = locate_urdf(name, robot_file, key)
    recorded = rob.manifest.get("urdf_files", {}).get(path.name)
    if hashlib.sha256(path.read_bytes()).hexdigest() != recorded:
        raise InputError(robot_file, key, f"{path} is not the URDF {rob.name} was generated from")
    return path


def _own_links(rob: RobotModel) -> dict[str, str]:
    """Each body's own link (the first of those merged into it; itself without a tree)."""
    bodies = rob.manifest.get("tree", {}).get("bodies", [])
    return {body["name"]: body["links"][0] for body in bodies}


def _in_link_frame(rob: RobotModel, body: str, inertial: Inertial) -> Inertial:
    """A body's inertial in the frame of its own link, placed at (origin, rotation) in the
    body (the manifest's tree; the body frame where the model has no tree)."""
    tree = rob.manifest.get("tree", {})
    frame = tree.get("links", {}).get(_own_links(rob).get(body, body), {})
    rotation = np.array(frame.get("rotation", np.eye(3)), dtype=float)
    origin = np.array(frame.get("xyz", np.zeros(3)), dtype=float)
    com = rotation.T @ (np.array(inertial.com) - origin)
    tensor = rotation.T @ inertial.tensor() @ rotation
    return Inertial(mass=float(inertial.mass), com=tuple(float(c) for c in com),
                    inertia=tuple(tuple(float(x) for x in row) for row in tensor))


def _table(inertial: Inertial) -> dict:
    return {"mass": inertial.mass, "com": list(inertial.com), "inertia": [list(r) for r in inertial.inertia]}


def _inertial_element(inertial: Inertial) -> etree._Element:
    """A URDF ``<inertial>`` of an inertial in its link's frame."""
    tensor = inertial.tensor()
    element = etree.Element("inertial")
    etree.SubElement(element, "origin", xyz=" ".join(repr(float(c)) for c in inertial.com), rpy="0 0 0")
    etree.SubElement(element, "mass", value=repr(float(inertial.mass)))
    axes = "xyz"
    etree.SubElement(element, "inertia", **{f"i{axes[i]}{axes[j]}": repr(float(tensor[i, j]))
                                            for i in range(3) for j in range(i, 3)})
    element.tail = "\n    "
    return element


def _urdf_text(path: Path, rob: RobotModel, inertials: dict[str, Inertial], values: dict[str, float],
               header: str) -> tuple[bytes, list[str]]:
    """The URDF ``path`` with the identified inertials of the bodies whose own link it holds
    and none on the links merged into a body, its joints' damping identified; and its joints."""
    root = etree.fromstring(path.read_bytes(), etree.XMLParser(resolve_entities=False, no_network=True,
                                                                remove_blank_text=False))
    links = {link.get("name"): link for link in root.iter("link")}
    for body in rob.manifest["tree"]["bodies"]:
        for link_name in body["links"]:
            for old in links[link_name].findall("inertial") if link_name in links else ():
                links[link_name].remove(old)
        own = body["links"][0]
        if own in links and body["name"] in inertials:
            links[own].insert(0, _inertial_element(_in_link_frame(rob, body["name"], inertials[body["name"]])))
    joints = [joint.get("name") for joint in root.iter("joint")]
    for joint in root.iter("joint"):
        damping = values.get(f"{joint.get('name')}.fv")
        if damping is None:
            continue
        dynamics = joint.find("dynamics")
        if dynamics is None:
            dynamics = etree.SubElement(joint, "dynamics")
        dynamics.set("damping", repr(float(damping)))
    root.addprevious(etree.Comment(f" {header} "))
    return etree.tostring(root.getroottree(), xml_declaration=True, encoding="utf-8"), joints


def identified_files(robot_file: str | Path, rob: RobotModel, standard: np.ndarray,
                     header: str) -> dict[str, bytes]:
    """The files of the robot file with standard parameters ``standard``, by file name (the
    robot file ``<name>_identified.toml`` and the URDFs it names); a body that is not
    physical, or parameters the form cannot state (:func:`form_of`), are refused
    (:class:`InputError`)."""
    source = Path(robot_file)
    data = read_robot_file(source)
    name = identified_name(rob.name)
    standard = np.asarray(standard, dtype=float)
    values = dict(zip(rob.standard_names, standard))
    inertials = {body: inertial for body, inertial in rob.inertials(standard).items()
                 if set(rob.body_parameter_names[body]) <= set(STANDARD_PARAMETERS)}
    for body, inertial in inertials.items():
        check_physical(inertial, "the identified parameters", body)
    _check_form(source, rob, standard, form_of(source, rob))
    out = dict(data, name=name, description=f"{data.get('description', rob.name)} (identified)")
    files: dict[str, bytes] = {}
    inline = []
    for table, suffix in (("urdf", ""), ("arm", "_arm")):
        if table not in data:
            continue
        urdf = _urdf_path(str(data[table].get("file", "")), source, f"{table}.file", rob)
        files[f"{name}{suffix}.urdf"], joints = _urdf_text(urdf, rob, inertials, values, header)
        armature = {joint: values[f"{joint}.Ia"] for joint in joints if f"{joint}.Ia" in values}
        out[table] = {**data[table], "file": f"{name}{suffix}.urdf", **({"armature": armature} if armature else {})}
        inline += [f"{table}.locked", f"{table}.mount"]
    if "arm" in data and "urdf" not in data:
        for table, body in PLATFORM_BODIES.items():
            out[table] = _table(_in_link_frame(rob, body, inertials[body]))
    elif "urdf" not in data:
        for body in TWO_LINK_BODIES:
            out[body] = _table(inertials[body])
        # the file states the platform's mass-centre offset twice (MODEL §1): both say the estimate
        out["geometry"] = {**data.get("geometry", {}), "d_c": inertials["platform"].com[0]}
    files[f"{name}.toml"] = toml_text(out, header, inline=tuple(inline)).encode()
    return files
