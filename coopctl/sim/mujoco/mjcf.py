"""The whole scene as MJCF: robots, object, grasps, ground — a pure function of plain inputs.

Each robot is its model's body tree (:mod:`coopctl.model.body_tree`: the manifest's tree of a
URDF robot, MODEL §1's frames of a two-link robot) at the model's standard parameters, names
prefixed ``r{i}_``:

- the platform (``r{i}_<platform body>``, free joint ``r{i}_base``): frame origin on the ground,
  x forward, as the model's; its shapes are shown only (it stands on its wheels and supports).
- Supports ``r{i}_support_{k}``: frictionless spheres (normal loads only) where the tree puts
  them — TIAGo's four casters, else four at (c_x ± 0.8 l, c_y ± l) — so that the platform stays
  level, as the planar model assumes.
- Wheels: hinges ``r{i}_<wheel joint>`` about the wheel's axle, each colliding with the ground
  through a *sphere* ``r{i}_wheel_{left,right}`` of the wheel radius at its centre: one contact
  point under the axle, an ideal knife-edge wheel that rolls and turns on the spot without
  scrubbing (a cylinder would touch along an edge). Friction μ (``SceneOptions.friction``,
  default :data:`WHEEL_FRICTION`, rubber on a hard floor), elliptic cone. A contact sensor per
  wheel (``r{i}_wheel_{side}_contact``: found, normal and tangential force).
- Every other body at its joint (hinge or slide ``r{i}_<joint>``, with the URDF's position
  limits as ``range``, the model's viscous damping ``<joint>.fv`` as ``damping`` and its
  armature ``<joint>.Ia`` as ``armature``), its URDF
  collision primitives (class ``collision``: they collide with the ground only; one that
  reaches below it at the written configuration is shown only, and listed), and for a body
  with meshes only (meshes are never loaded) capsules along its links to its child joints of
  its mass at :data:`SUBSTITUTE_DENSITY` (:func:`substitute_shapes`).
- The wrist: a massless body ``r{i}_wrist`` without joints, fixed in the gripper's body,
  holding the sites ``r{i}_wrist`` (the sensor frame: TIAGo's ``wrist_ft_link``, else the
  gripper frame) and ``r{i}_gripper`` (the gripper frame), on which the grasps act. Its six-axis
  force/torque sensor (``r{i}_wrist_force``, ``r{i}_wrist_torque``) reads the wrench the arm
  exerts on it, in the sensor's axes, about its origin: with nothing beyond it but the grasp,
  minus the wrench the load exerts on the gripper.
- Torque motors ``r{i}_<joint>`` in the order of the model's τ (left wheel, right wheel, then
  the joints), gear 1, ``ctrlrange`` ± the effort limit where there is one (the robot's
  ``effort``, else the URDF's): a command beyond it is saturated.

The object ``object`` and the grasps, two tasks:

- ``planar4`` (:class:`SceneObject`, :class:`PlanarGrasp`): slides along world x, y, z and a
  hinge about z, so the world holds the object level — the grasp moments about horizontal
  axes that the model does not carry. Grasp i is a ``connect`` of ``r{i}_gripper`` to the grasp
  point ``object_grasp{i}`` (3 force rows) and one yaw row: a spatial tendon of fixed length
  from ``r{i}_yaw`` (a lever δ along the gripper axis that stays horizontal) to ``object_yaw{i}``
  (δ ahead of the grasp point along the gripper's yaw direction). Together they carry exactly
  the model's grasp wrench [f_x, f_y, f_z, τ_β].
- ``spatial6`` (:class:`FreeObject`, :class:`RigidGrasp`): a free body with its full inertia;
  grasp i a ``weld`` of ``r{i}_gripper`` to the grasp frame ``object_grasp{i}`` (6 rows, its
  rotational ones scaled by :data:`WELD_TORQUESCALE`). The weld acts on the wrist body, which
  has no joint of its own: a weld to a near-massless *jointed* wrist carried almost no moment,
  this one does.

Every joint's reference (``qpos0``) is the initial configuration: bodies are written at their
initial poses, hinges and slides with ``ref`` at their initial values, so the grasp sites
coincide and the tendons have their rest lengths at ``qpos0``.

MuJoCo refuses zero masses and principal moments of inertia, which a model allows (the
paper's massless wheels without spin inertia, a slender link 2): those below
:data:`MUJOCO_MINIMUM` are raised to ``min_mass`` / ``min_inertia`` and listed in
:attr:`Scene.changes`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from coopctl.model.body_tree import BodyTree, Frame, Shape
from coopctl.model_format.inertial import Inertial
from coopctl.sim.description import WHEEL_FRICTION

WHEELS = ("left", "right")
MUJOCO_MINIMUM = 1e-12
"""kg, kg m²: masses and principal moments below this count as zero (MuJoCo refuses those
below 1e-15) and are raised."""
SUBSTITUTE_DENSITY = 1000.0
"""kg/m³ of the simple shapes that stand in for a body's meshes (a robot link's motors,
gears and shell average about water's density)."""
DEFAULT_YAW_LEVER = 0.1
"""m: δ of a planar grasp's yaw row (a two-link robot's: l_2)."""
WELD_TORQUESCALE = 100.0
"""MuJoCo's ``torquescale`` of a spatial6 weld, which scales its rotational rows but not their
regularisation. MuJoCo makes a row soft in proportion to the inverse inertia it acts on,
averaged over the axes of the bodies (``body_invweight0``); a wrist that is light about its
own axis (TIAGo's arm 7 with its tool: 4e-6 kg m²) makes the rotational rows soft at MuJoCo's
default 1 — a 1 kg object 12 cm off the gripper turned 0.015 rad in the grasp (3e-5 at 30,
5e-6 at 100, while the position held to 1e-6 m); the exact diagonal (``diagexact``) does not
help, it scales the regularisation with the rows."""
MJCF_HEADER = "<!-- written by coopctl"
"""How every scene file starts: ``coopctl mjcf --out`` replaces only files that start so."""


@dataclass(frozen=True)
class PlanarGrasp:
    """A ``planar4`` grasp: the grasp point [a_x, a_y, a_z] in the object frame and the
    gripper's yaw β_0 relative to the object (MODEL §2)."""

    point: Sequence[float]
    yaw: float


@dataclass(frozen=True)
class RigidGrasp:
    """A ``spatial6`` grasp: the gripper frame in the object frame (position, rotation)."""

    point: Sequence[float]
    rotation: Sequence[Sequence[float]]


@dataclass(frozen=True)
class SceneRobot:
    """One robot: its body tree, the standard parameters of its bodies, its initial
    configuration q0 = [x, y, θ, joints…], its grasp (None: it grasps nothing) and its torque
    limits in the order of the tree's torques (None: the URDF's efforts; ∞: no limit)."""

    tree: BodyTree
    parameters: Sequence[float]
    q0: Sequence[float]
    grasp: PlanarGrasp | RigidGrasp | None = None
    effort: Sequence[float] | None = None


@dataclass(frozen=True)
class SceneObject:
    """A ``planar4`` object, held level: mass m_o, yaw inertia I_o, initial pose x_o = [x, y, z, φ]."""

    mass: float
    inertia: float
    x0: Sequence[float]


@dataclass(frozen=True)
class FreeObject:
    """A ``spatial6`` object: mass, centre of mass and inertia about it (object frame), and
    its initial pose in the world (position, rotation)."""

    mass: float
    com: Sequence[float]
    inertia: Sequence[Sequence[float]]
    position: Sequence[float]
    rotation: Sequence[Sequence[float]]


@dataclass(frozen=True)
class SceneOptions:
    """Integrator and contact/constraint settings. ``time_constant`` and ``damping_ratio``
    are MuJoCo's ``solref`` of every contact and grasp row (MuJoCo requires a time constant
    of at least two timesteps); ``solimp`` its impedance; ``friction`` the wheels' μ (None:
    :data:`WHEEL_FRICTION`, or the scenario's ``[plant] wheel_friction``); ``weld_torquescale``
    the spatial6 welds' (:data:`WELD_TORQUESCALE`)."""

    timestep: float = 0.0005
    integrator: str = "implicitfast"
    time_constant: float = 0.001
    damping_ratio: float = 1.0
    solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)
    friction: float | None = None
    tolerance: float = 1e-10
    iterations: int = 100
    min_mass: float = 1e-3
    min_inertia: float = 1e-4
    yaw_lever: float | None = None           # δ of the yaw row; default l_2, else DEFAULT_YAW_LEVER
    weld_torquescale: float = WELD_TORQUESCALE


@dataclass(frozen=True)
class Scene:
    """The MJCF text, the values it had to change from the inputs (one line each), the
    robots' trees and the task of the grasps (None without an object)."""

    xml: str
    changes: tuple[str, ...]
    trees: tuple[BodyTree, ...]
    task: str | None
    options: SceneOptions = field(default_factory=SceneOptions)

    @property
    def robots(self) -> int:
        return len(self.trees)

    @property
    def has_object(self) -> bool:
        return self.task is not None


def _f(*values: float) -> str:
    return " ".join(repr(float(v)) for v in values)


def quaternion(rotation: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method: from its
    largest diagonal combination, accurate for every rotation)."""
    R = np.asarray(rotation, dtype=float)
    trace = np.trace(R)
    k = int(np.argmax([trace, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2 * math.sqrt(1 + trace)
        q = [s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i, j, m = k - 1, k % 3, (k + 1) % 3
        s = 2 * math.sqrt(1 + R[i, i] - R[j, j] - R[m, m])
        q = [0.0] * 4
        q[0] = (R[m, j] - R[j, m]) / s
        q[1 + i], q[1 + j], q[1 + m] = s / 4, (R[j, i] + R[i, j]) / s, (R[m, i] + R[i, m]) / s
    q = np.array(q)
    return q / np.linalg.norm(q) * (1 if q[0] >= 0 else -1)


def _placed(frame: Frame) -> str:
    return f'pos="{_f(*frame.translation)}" quat="{_f(*quaternion(frame.rotation))}"'


def admissible_inertial(inertial: Inertial, min_mass: float, min_inertia: float,
                        name: str) -> tuple[Inertial, list[str]]:
    """The inertial with a zero mass raised to ``min_mass`` and zero principal moments to
    ``min_inertia`` (below :data:`MUJOCO_MINIMUM`: MuJoCo's compiler refuses them), and what
    was changed. Raising a principal moment keeps the triangle inequality."""
    changes = []
    mass = inertial.mass
    if mass < MUJOCO_MINIMUM:
        changes.append(f"{name}.mass: {mass:g} → {min_mass:g} kg (MuJoCo needs a positive mass)")
        mass = min_mass
    tensor = inertial.tensor()
    moments, axes = np.linalg.eigh(tensor)
    if moments.min() < MUJOCO_MINIMUM:
        raised = np.where(moments < MUJOCO_MINIMUM, min_inertia, moments)
        tensor = axes @ np.diag(raised) @ axes.T
        tensor = (tensor + tensor.T) / 2
        before = ", ".join(f"{v:.6g}" for v in np.diag(inertial.tensor()))
        after = ", ".join(f"{v:.6g}" for v in np.diag(tensor))
        changes.append(f"{name}.inertia: principal moments of zero raised to {min_inertia:g} kg m² "
                       f"(diagonal {before} → {after}; MuJoCo needs positive moments)")
    return Inertial(mass=mass, com=inertial.com,
                    inertia=tuple(tuple(float(v) for v in row) for row in tensor)), changes


def _inertial_xml(inertial: Inertial) -> str:
    I = inertial.inertia
    return (f'<inertial pos="{_f(*inertial.com)}" mass="{_f(inertial.mass)}" '
            f'fullinertia="{_f(I[0][0], I[1][1], I[2][2], I[0][1], I[0][2], I[1][2])}"/>')


def _lowest_point(shape: Shape, body: Frame) -> float:
    """The lowest point's height of a shape on a body at ``body`` (world)."""
    frame = body.then(shape.frame)
    z_axes = np.abs(frame.rotation[2])        # |world z| of the shape's axes
    if shape.kind == "sphere":
        reach = shape.size[0]
    elif shape.kind == "box":
        reach = float(z_axes @ np.array(shape.size))
    elif shape.kind == "capsule":
        reach = shape.size[1] * z_axes[2] + shape.size[0]
    else:                                     # cylinder along its z: its rim
        radius, half = shape.size
        reach = half * z_axes[2] + radius * math.sqrt(max(0.0, 1 - z_axes[2] ** 2))
    return float(frame.translation[2] - reach)


def _shape_xml(shape: Shape, kind: str) -> str:
    return (f'<geom class="{kind}" type="{shape.kind}" size="{_f(*shape.size)}" '
            f'{_placed(shape.frame)}/>')


def substitute_shapes(tree: BodyTree, k: int, inertial: Inertial) -> list[Shape]:
    """Simple shapes for body ``k``, which has meshes only: a capsule from its frame origin to
    each of its joints to child bodies (and to the gripper frame), of the radius that gives
    them its mass at :data:`SUBSTITUTE_DENSITY`; a sphere of its mass at its centre of mass
    when it has no such joint; none when it is massless."""
    if inertial.mass < MUJOCO_MINIMUM:
        return []
    ends = [b.placement.translation for j, b in enumerate(tree.bodies) if b.parent == k and j not in tree.wheel_bodies]
    ends += [tree.gripper[1].translation] if tree.gripper[0] == k else []
    ends = [e for e in ends if np.linalg.norm(e) > 1e-3]
    if not ends:
        radius = (3 * inertial.mass / (4 * math.pi * SUBSTITUTE_DENSITY)) ** (1 / 3)
        return [Shape("sphere", (radius,), Frame.of(inertial.com), "substitute")]
    radius = math.sqrt(inertial.mass / (math.pi * SUBSTITUTE_DENSITY * sum(np.linalg.norm(e) for e in ends)))
    return [Shape("capsule", (radius, float(np.linalg.norm(e)) / 2),
                  Frame.of(e / 2, _rotation_onto_z(e / np.linalg.norm(e)).T), "substitute") for e in ends]


class _RobotWriter:
    """One robot's body tree, actuators and sensors as MJCF (see the module docstring)."""

    def __init__(self, i: int, spec: SceneRobot, options: SceneOptions, changes: list[str]):
        self.p, self.spec, self.options, self.changes = f"r{i}_", spec, options, changes
        tree = self.tree = spec.tree
        self.q0 = np.asarray(spec.q0, dtype=float)
        self.world = tree.world_frames(self.q0)
        self.local = [Frame.of(np.array(t, dtype=float).ravel(), np.array(R, dtype=float))
                      for R, t in tree.local_frames(self.q0)]
        self.inertials = []
        for body, inertial in zip(tree.bodies, tree.inertials(spec.parameters)):
            raised, changed = admissible_inertial(inertial, options.min_mass, options.min_inertia,
                                                  f"robot[{i}].{body.name}")
            self.inertials.append(raised)
            changes.extend(changed)
        self.damping = tree.joint_parameters(spec.parameters, "damping")
        self.armature = tree.joint_parameters(spec.parameters, "armature")
        self.children = {k: [j for j, b in enumerate(tree.bodies) if b.parent == k] for k in range(len(tree.bodies))}

    def body(self, k: int, indent: str) -> str:
        tree, p, b = self.tree, self.p, self.tree.bodies[k]
        lines = [f'<body name="{p}{b.name}" {_placed(self.local[k])}>']
        inner = indent + "  "
        if b.parent < 0:
            lines.append(f'<freejoint name="{p}base"/>')
        else:
            lines.append(self.joint(k))
        lines.append(_inertial_xml(self.inertials[k]))
        lines += self.shapes(k)
        if b.parent < 0:
            for n, support in enumerate(tree.supports):
                lines.append(f'<geom name="{p}support_{n}" class="support" size="{_f(support.radius)}" '
                             f'pos="{_f(*support.centre)}"/>')
        if k in tree.wheel_bodies:
            lines += self.wheel(k)
        if k == tree.gripper[0]:
            lines.append(self.wrist(k, inner))
        text = f"\n{inner}".join(lines)
        for child in self.children[k]:
            text += f"\n{inner}" + self.body(child, inner)
        return text + f"\n{indent}</body>"

    def joint(self, k: int) -> str:
        b, p = self.tree.bodies[k], self.p
        j = b.joint
        kind = "slide" if j.kind == "prismatic" else "hinge"
        attributes = f'name="{p}{j.name}" type="{kind}" axis="{_f(*j.axis)}"'
        if j.coordinate is not None:
            attributes += f' ref="{_f(self.q0[j.coordinate])}"'
            if j.lower is not None and j.upper is not None:
                attributes += f' range="{_f(j.lower, j.upper)}"'
        if self.damping[k]:
            attributes += f' damping="{_f(self.damping[k])}"'
        if self.armature[k]:
            attributes += f' armature="{_f(self.armature[k])}"'
        return f"<joint {attributes}/>"

    def shapes(self, k: int) -> list[str]:
        b = self.tree.bodies[k]
        shapes = list(b.shapes)
        if not shapes and b.meshes and b.parent >= 0 and k not in self.tree.wheel_bodies:
            shapes = substitute_shapes(self.tree, k, self.inertials[k])
        if b.parent < 0:
            return [_shape_xml(s, "visual") for s in shapes]
        out = []
        for shape in shapes:
            if _lowest_point(shape, self.world[k]) < 0:
                self.changes.append(f"{self.p}{b.name}: the collision shape of {shape.link} reaches below the "
                                    "ground at the written configuration; shown only")
                out.append(_shape_xml(shape, "visual"))
            else:
                out.append(_shape_xml(shape, "collision"))
        return out

    def wheel(self, k: int) -> list[str]:
        """The wheel's contact sphere at its centre (on its axle) and a disc to show it."""
        tree = self.tree
        side = WHEELS[tree.wheel_bodies.index(k)]
        w = tree.wheels
        centre_platform = w.centres[WHEELS.index(side)]
        placement = tree.bodies[k].placement
        centre = placement.rotation.T @ (centre_platform - placement.translation)
        axis = tree.bodies[k].joint.axis
        disc = Frame.of(centre, _rotation_onto_z(axis).T)
        return [f'<geom name="{self.p}wheel_{side}" class="wheel" size="{_f(w.radius)}" pos="{_f(*centre)}"/>',
                f'<geom class="visual" type="cylinder" size="{_f(w.radius, 0.1 * w.radius)}" {_placed(disc)}/>']

    def wrist(self, k: int, indent: str) -> str:
        """The massless wrist body at the sensor frame, with the sensor and gripper sites (and a
        planar grasp's yaw site). MuJoCo scales a constraint's softness by the inverse inertia
        of its bodies at their centres of mass (``body_invweight0``): the wrist's is put at the
        gripper body's, so that the grasp rows are exactly as soft as on the gripper body."""
        tree, p = self.tree, self.p
        _, sensor, _ = tree.wrist
        inverse = sensor.inverse()
        gripper = inverse.then(tree.gripper[1])
        centre = inverse.rotation @ np.array(self.inertials[k].com) + inverse.translation
        lines = [f'<inertial pos="{_f(*centre)}" mass="0" diaginertia="0 0 0"/>',
                 f'<site name="{p}wrist"/>', f'<site name="{p}gripper" {_placed(gripper)}/>']
        if isinstance(self.spec.grasp, PlanarGrasp):
            if tree.gripper_axis is None:
                raise ValueError(f"robot {tree.name}: a planar grasp needs a gripper axis that stays "
                                 "horizontal, and this robot's gripper has none (MODEL §9)")
            lever = yaw_lever(tree, self.options)
            lines.append(f'<site name="{p}yaw" pos="{_f(*(gripper.translation + lever * gripper.rotation @ tree.gripper_axis))}"/>')
        inner = indent + "  "
        return (f'<body name="{p}wrist" {_placed(sensor)}>' + "".join(f"\n{inner}{s}" for s in lines)
                + f"\n{indent}</body>")

    def actuators(self) -> str:
        tree, p = self.tree, self.p
        effort = {b.joint.name: b.joint.effort for b in tree.bodies if b.joint is not None}
        if self.spec.effort is not None:
            effort = dict(zip(tree.torques, self.spec.effort))
        out = []
        for joint in tree.torques:
            limit = effort.get(joint)
            bound = f' ctrlrange="{_f(-limit, limit)}"' if limit and math.isfinite(limit) else ""
            out.append(f'\n    <motor name="{p}{joint}" joint="{p}{joint}" gear="1"{bound}/>')
        return "".join(out)

    def sensors(self) -> str:
        p = self.p
        contacts = "".join(f'\n    <contact name="{p}wheel_{side}_contact" geom1="{p}wheel_{side}" geom2="ground" '
                           'data="found force" num="1"/>' for side in WHEELS)
        return (contacts + f'\n    <force name="{p}wrist_force" site="{p}wrist"/>'
                f'\n    <torque name="{p}wrist_torque" site="{p}wrist"/>')


def _rotation_onto_z(axis: np.ndarray) -> np.ndarray:
    """A rotation taking the unit ``axis`` to z (its rows: two normals and the axis)."""
    a = np.asarray(axis, dtype=float)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(a, helper)
    u /= np.linalg.norm(u)
    return np.array([u, np.cross(a, u), a])


def yaw_lever(tree: BodyTree, options: SceneOptions) -> float:
    """δ of a planar grasp's yaw row: the option, else a two-link robot's l_2, else 0.1 m."""
    if options.yaw_lever is not None:
        return options.yaw_lever
    return float(tree.geometry.get("l_2", DEFAULT_YAW_LEVER))


def object_body_inertia(inertia: float, min_inertia: float) -> tuple[float, float, float]:
    """A level object's principal moments [I_xx, I_yy, I_zz] in MuJoCo: I_zz = I_o; roll and
    pitch are not degrees of freedom (the object is held level), so I_xx = I_yy = I_o / 2 (a
    flat plate: any values would do)."""
    izz = max(float(inertia), min_inertia)
    return (izz / 2, izz / 2, izz)


def _object_box(points: list[np.ndarray]) -> str:
    xs = [float(point[0]) for point in points]
    half = max(0.5 * (max(xs) - min(xs)), 0.05)
    return (f'<geom class="visual" type="box" size="{_f(half, 0.05, 0.05)}" '
            f'pos="{_f(0.5 * (max(xs) + min(xs)), 0, 0)}" rgba="0.8 0.5 0.2 1"/>')


def _level_object_xml(obj: SceneObject, robots: Sequence[SceneRobot], options: SceneOptions,
                      changes: list[str]) -> str:
    x, y, z, phi = (float(v) for v in obj.x0)
    mass = float(obj.mass)
    if mass < options.min_mass:
        changes.append(f"object.mass: {mass:g} → {options.min_mass:g} kg (MuJoCo needs a positive mass)")
        mass = options.min_mass
    if obj.inertia < options.min_inertia:
        changes.append(f"object.inertia: {obj.inertia:g} → {options.min_inertia:g} kg m² "
                       "(MuJoCo needs positive moments)")
    moments = object_body_inertia(obj.inertia, options.min_inertia)
    c, s = math.cos(phi), math.sin(phi)
    # slide axes in the body frame, which is written yawed by φ0: world x, y
    axes = ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))
    joints = "".join(f'\n      <joint name="object_{n}" type="slide" axis="{_f(*a)}" ref="{_f(v)}"/>'
                     for n, a, v in zip("xyz", axes, (x, y, z)))
    sites = []
    for i, robot in enumerate(robots):
        point, beta0 = np.array(robot.grasp.point, dtype=float), float(robot.grasp.yaw)
        lever = yaw_lever(robot.tree, options)
        ahead = point + lever * np.array([math.cos(beta0), math.sin(beta0), 0.0])
        sites.append(f'\n      <site name="object_grasp{i}" pos="{_f(*point)}"/>'
                     f'\n      <site name="object_yaw{i}" pos="{_f(*ahead)}"/>')
    box = _object_box([np.array(r.grasp.point, dtype=float) for r in robots])
    return f"""
    <body name="object" pos="{_f(x, y, z)}" quat="{_f(math.cos(phi / 2), 0, 0, math.sin(phi / 2))}">{joints}
      <joint name="object_yaw" type="hinge" axis="0 0 1" ref="{_f(phi)}"/>
      <inertial pos="0 0 0" mass="{_f(mass)}" diaginertia="{_f(*moments)}"/>
      {box}{"".join(sites)}
    </body>"""


def _free_object_xml(obj: FreeObject, robots: Sequence[SceneRobot], options: SceneOptions,
                     changes: list[str]) -> str:
    inertial, changed = admissible_inertial(
        Inertial(mass=float(obj.mass), com=tuple(float(v) for v in obj.com),
                 inertia=tuple(tuple(float(v) for v in row) for row in obj.inertia)),
        options.min_mass, options.min_inertia, "object")
    changes.extend(changed)
    sites = "".join(f'\n      <site name="object_grasp{i}" '
                    f'{_placed(Frame.of(r.grasp.point, r.grasp.rotation))}/>' for i, r in enumerate(robots))
    box = _object_box([np.array(r.grasp.point, dtype=float) for r in robots])
    return f"""
    <body name="object" {_placed(Frame.of(obj.position, obj.rotation))}>
      <freejoint name="object_base"/>
      {_inertial_xml(inertial)}
      {box}{sites}
    </body>"""


def _grasp_xml(robots: Sequence[SceneRobot], task: str, solref: str, solimp: str,
               options: SceneOptions) -> tuple[str, str]:
    """The tendons and equalities of the grasps."""
    if task == "spatial6":
        scale = f'torquescale="{_f(options.weld_torquescale)}"'
        welds = "".join(f'\n    <weld name="r{i}_grasp" site1="r{i}_gripper" site2="object_grasp{i}" {scale} '
                        f'{solref} {solimp}/>' for i in range(len(robots)))
        return "", f"\n  <equality>{welds}\n  </equality>"
    tendons = "\n  <tendon>" + "".join(
        f'\n    <spatial name="r{i}_grasp_yaw"><site site="r{i}_yaw"/><site site="object_yaw{i}"/></spatial>'
        for i in range(len(robots))) + "\n  </tendon>"
    grasp = "\n  <equality>" + "".join(
        f'\n    <connect name="r{i}_grasp" site1="r{i}_gripper" site2="object_grasp{i}" {solref} {solimp}/>'
        f'\n    <tendon name="r{i}_grasp_yaw" tendon1="r{i}_grasp_yaw" {solref} {solimp}/>'
        for i in range(len(robots))) + "\n  </equality>"
    return tendons, grasp


def scene_mjcf(robots: Sequence[SceneRobot], obj: SceneObject | FreeObject | None = None,
               options: SceneOptions | None = None, title: str = "") -> Scene:
    """The MJCF of robots on the ground and, when given, the object they grasp (every robot
    then needs a grasp of the object's task: :class:`PlanarGrasp` for a :class:`SceneObject`,
    :class:`RigidGrasp` for a :class:`FreeObject`); ``title`` says in the header comment what
    it was written from. Pure: the same inputs give the same text."""
    options = options or SceneOptions()
    task = None if obj is None else "spatial6" if isinstance(obj, FreeObject) else "planar4"
    if task is not None:
        grasp = RigidGrasp if task == "spatial6" else PlanarGrasp
        if any(not isinstance(r.grasp, grasp) for r in robots):
            raise ValueError(f"with a {task} object every robot needs a {grasp.__name__}")
    changes: list[str] = []
    writers = [_RobotWriter(i, r, options, changes) for i, r in enumerate(robots)]
    bodies = [w.body(0, "    ") for w in writers]
    solref = f'solref="{_f(options.time_constant, options.damping_ratio)}"'
    solimp = f'solimp="{_f(*options.solimp)}"'
    tendons, grasp = "", ""
    if task is not None:
        write = _free_object_xml if task == "spatial6" else _level_object_xml
        bodies.append(write(obj, robots, options, changes))
        tendons, grasp = _grasp_xml(robots, task, solref, solimp, options)
    friction = WHEEL_FRICTION if options.friction is None else options.friction
    header = (f"{MJCF_HEADER} from {title or 'the robot files'}; "
              + ("values changed for MuJoCo:" + "".join(f"\n     {c}" for c in changes)
                 if changes else "no value changed for MuJoCo") + " -->\n")
    xml = f"""{header}<mujoco model="coopctl_scene">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_f(options.timestep)}" integrator="{options.integrator}" cone="elliptic"
          tolerance="{_f(options.tolerance)}" iterations="{options.iterations}" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="visual"><geom group="1" contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/></default>
    <default class="collision"><geom group="2" contype="0" conaffinity="1" condim="3"
      rgba="0.5 0.6 0.7 1" {solref} {solimp}/></default>
    <default class="wheel"><geom type="sphere" group="3" contype="0" conaffinity="1" condim="3"
      priority="1" friction="{_f(friction)} 0 0" {solref} {solimp}/></default>
    <default class="support"><geom type="sphere" group="3" contype="0" conaffinity="1" condim="1"
      priority="1" friction="0 0 0" {solref} {solimp}/></default>
  </default>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 1" contype="1" conaffinity="0" rgba="0.9 0.9 0.9 1"/>
    {"".join(f"{chr(10)}    {b}" for b in bodies).strip()}
  </worldbody>{tendons}{grasp}
  <actuator>{"".join(w.actuators() for w in writers)}
  </actuator>
  <sensor>{"".join(w.sensors() for w in writers)}
  </sensor>
</mujoco>
"""
    return Scene(xml=xml, changes=tuple(changes), trees=tuple(r.tree for r in robots), task=task,
                 options=options)
