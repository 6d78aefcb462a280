"""A robot's rigid bodies as plain data, read from its generated model: frames, joints,
inertial parameters, wheels, ground supports, the gripper and wrist-sensor frames and the
collision primitives — for what handles the robot body by body (the MJCF writer, the
traction statics of :mod:`coopctl.dynamics.traction`), so that they and the kernels share one
description and cannot drift apart.

A URDF robot's tree is its manifest's ``tree`` (MODEL §9); the two-link robot's is MODEL
§1's table of frames, written here from its geometry. Each body sits in its parent's frame at
``placement`` with its joint at zero; a revolute joint turns it about ``axis`` (its own
frame), a prismatic one moves it along ``axis``, a wheel spins about ``axis`` (no coordinate:
rolling sets its rate). Inertials are not stored but named: ``parameters`` are the body's
standard parameters in the model's vector (MODEL §1, §9), so one tree serves the true, the
nominal or a symbolic parameter vector.

Supports are the passive contacts that keep the platform level, as the planar model
assumes: frictionless spheres (a swivel caster rolls freely in every direction; modelled as a
ball it has no rolling resistance and no swivel dynamics). A URDF's casters are the spheres
of its platform that touch the ground (TIAGo's four, fixed joints in its URDF); a platform
without them gets four at (c_x ± 0.8 l, c_y ± l), ahead of and behind the axle in line with
the wheels (the two-link robots, and the composed robots' platforms).

The wrist force/torque sensor sits at the link :data:`WRIST_SENSOR_LINK` when the gripper's
body has one (TIAGo's ``wrist_ft_link``), else at the gripper frame.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coopctl.model.robot import RobotModel
from coopctl.model_format.inertial import Inertial, inertial_from_standard

WRIST_SENSOR_LINK = "wrist_ft_link"
"""The link a URDF names for its wrist force/torque sensor (PAL's convention)."""
DEFAULT_SUPPORT_OFFSET = 0.8
"""Default supports at c_x ± 0.8 l along the platform, c_y ± l across it (l the half axle)."""
DEFAULT_SUPPORT_RADIUS = 0.1
"""… as spheres of 0.1 r (r the wheel radius)."""
GROUND_TOLERANCE = 1e-6
"""m: a platform sphere whose lowest point is this close to the ground is a caster."""


@dataclass(frozen=True)
class Frame:
    """A frame in its parent frame as a homogeneous transform: [x_parent; 1] = matrix [x; 1]."""

    matrix: np.ndarray

    @staticmethod
    def of(translation: Sequence[float], rotation: Sequence[Sequence[float]] | None = None) -> Frame:
        matrix = np.eye(4)
        matrix[:3, 3] = translation
        if rotation is not None:
            matrix[:3, :3] = rotation
        return Frame(matrix)

    @staticmethod
    def identity() -> Frame:
        return Frame(np.eye(4))

    @property
    def rotation(self) -> np.ndarray:
        return self.matrix[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        return self.matrix[:3, 3]

    def then(self, child: Frame) -> Frame:
        """``child`` (given in this frame) in this frame's parent."""
        return Frame(self.matrix @ child.matrix)

    def inverse(self) -> Frame:
        return Frame.of(-self.rotation.T @ self.translation, self.rotation.T)


def axis_rotation(axis: Sequence[float], angle):
    """Rodrigues' rotation about the unit ``axis`` by ``angle`` (a number or a CasADi symbol)."""
    a = [float(v) for v in axis]
    k = ca.DM([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * ca.mtimes(k, k)


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: R_z(yaw) R_y(pitch) R_x(roll)."""
    turns = [axis_rotation(axis, angle) for axis, angle in (((0, 0, 1), yaw), ((0, 1, 0), pitch),
                                                             ((1, 0, 0), roll))]
    return np.array(ca.mtimes(turns))


@dataclass(frozen=True)
class TreeJoint:
    """A body's joint: ``kind`` revolute, prismatic or wheel; ``axis`` (unit, the body's
    frame); ``coordinate`` its index in q (None for a wheel); the URDF's position limits and
    effort (None: unbounded); ``damping`` and ``armature`` the names of its viscous-damping
    and armature parameters in the model's standard vector (MODEL §9's ``<joint>.fv``,
    ``<joint>.Ia``), None when the model has none."""

    name: str
    kind: str
    axis: np.ndarray
    coordinate: int | None = None
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    damping: str | None = None
    armature: str | None = None


@dataclass(frozen=True)
class Shape:
    """A collision primitive in its body's frame, MuJoCo's sizes: a box's half extents, a
    cylinder's or capsule's radius and half length (along its z), a sphere's radius."""

    kind: str
    size: tuple[float, ...]
    frame: Frame
    link: str


@dataclass(frozen=True)
class TreeBody:
    """One rigid body: its parent's index (−1: the platform, the root), its frame in its
    parent's with the joint at zero, its joint, the names of its standard parameters, its
    collision primitives and the meshes it has instead of primitives (never loaded)."""

    name: str
    parent: int
    placement: Frame
    joint: TreeJoint | None
    parameters: tuple[str, ...]
    shapes: tuple[Shape, ...] = ()
    meshes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Wheels:
    """The drive wheels' bodies, radius r, half axle l and axle midpoint c (platform frame)."""

    left: int
    right: int
    radius: float
    half_axle: float
    midpoint: np.ndarray

    @property
    def centres(self) -> np.ndarray:
        """The left and the right wheel's centre (platform frame, rows): c ± l ŷ."""
        return self.midpoint + np.outer([1.0, -1.0], [0.0, self.half_axle, 0.0])


@dataclass(frozen=True)
class Support:
    """A frictionless ground contact of the platform: a sphere's centre (platform frame) and
    radius, and where it came from (a URDF link, or ``default``)."""

    centre: np.ndarray
    radius: float
    source: str


@dataclass(frozen=True)
class BodyTree:
    """A robot's bodies (the platform first, parents before children), wheels, supports,
    gripper frame (body index, frame in that body), wrist-sensor frame (body, frame, link it
    is named after), the gripper axis that stays horizontal (gripper frame; None when no axis
    does, MODEL §9), and the names of q, ζ̇'s choice, τ and the standard parameters."""

    name: str
    quasi_velocities: str
    coordinates: tuple[str, ...]
    torques: tuple[str, ...]
    standard_names: tuple[str, ...]
    bodies: tuple[TreeBody, ...]
    wheels: Wheels
    supports: tuple[Support, ...]
    gripper: tuple[int, Frame]
    wrist: tuple[int, Frame, str]
    gripper_axis: np.ndarray | None
    geometry: dict[str, float]

    def index(self, names: Sequence[str]) -> list[int]:
        position = {name: k for k, name in enumerate(self.standard_names)}
        return [position[name] for name in names]

    def inertials(self, p: Sequence[float]) -> tuple[Inertial, ...]:
        """Each body's inertial at the standard parameters ``p`` (numbers)."""
        p = np.asarray(p, dtype=float)
        return tuple(inertial_from_standard({name.rsplit(".", 1)[1]: float(p[k])
                                             for name, k in zip(b.parameters, self.index(b.parameters))})
                     for b in self.bodies)

    def joint_parameters(self, p: Sequence[float], kind: str) -> tuple[float, ...]:
        """Each body's joint ``damping`` or ``armature`` at ``p`` (0 without a joint or that
        parameter)."""
        p = np.asarray(p, dtype=float)
        names = [getattr(b.joint, kind) if b.joint is not None else None for b in self.bodies]
        return tuple(float(p[self.index([name])[0]]) if name else 0.0 for name in names)

    @property
    def wheel_bodies(self) -> tuple[int, int]:
        return self.wheels.left, self.wheels.right

    def wheel_rates(self) -> np.ndarray:
        """The 2 × 2 map of the platform's [v, ω] to the wheels' spin rates [ψ̇_left, ψ̇_right]
        (MODEL §9): ψ̇ = v_w · (a × ẑ) / (r |a × ẑ|²), v_w the wheel centre's velocity and a its
        axle (platform axes); the platform's origin moves at (v + ω c_y, −ω c_x)."""
        w, up = self.wheels, np.array([0.0, 0.0, 1.0])
        rows = []
        for body, side in zip(self.wheel_bodies, (1.0, -1.0)):
            axle = self.bodies[body].placement.rotation @ self.bodies[body].joint.axis
            rolling = np.cross(axle, up) / (w.radius * (1 - axle[2] ** 2))
            centre = w.midpoint + side * w.half_axle * np.array([0.0, 1.0, 0.0])
            turning = np.array([w.midpoint[1], -w.midpoint[0], 0.0]) + np.cross(up, centre)
            rows.append([rolling[0], rolling @ turning])
        return np.array(rows)

    def local_frames(self, q, spins=(0.0, 0.0)) -> list[tuple]:
        """Each body's (rotation, translation) in its parent's at q and wheel spin angles
        (CasADi expressions: numbers give DM, symbols SX); the platform's is its pose in the
        world, the planar base (x, y, θ)."""
        spin = dict(zip(self.wheel_bodies, (spins[0], spins[1])))
        out = []
        for i, body in enumerate(self.bodies):
            R0, p0 = ca.DM(body.placement.rotation), ca.DM(body.placement.translation)
            joint = body.joint
            if body.parent < 0:
                R, p = axis_rotation((0, 0, 1), q[2]), ca.vertcat(q[0], q[1], 0)
            elif joint.kind == "prismatic":
                R, p = R0, p0 + ca.mtimes(R0, ca.DM(joint.axis)) * q[joint.coordinate]
            else:
                angle = spin[i] if joint.kind == "wheel" else q[joint.coordinate]
                R, p = ca.mtimes(R0, axis_rotation(joint.axis, angle)), p0
            out.append((R, p))
        return out

    def frames(self, q, spins=(0.0, 0.0)) -> list[tuple]:
        """Each body's (rotation, translation) in the world at q and wheel spin angles."""
        world: list[tuple] = []
        for body, (R, p) in zip(self.bodies, self.local_frames(q, spins)):
            if body.parent < 0:
                world.append((R, p))
            else:
                Rp, pp = world[body.parent]
                world.append((ca.mtimes(Rp, R), pp + ca.mtimes(Rp, p)))
        return world

    def world_frames(self, q: Sequence[float]) -> list[Frame]:
        """Each body's frame in the world at q (numbers)."""
        return [Frame.of(np.array(p, dtype=float).ravel(), np.array(R, dtype=float))
                for R, p in self.frames(ca.DM(np.asarray(q, dtype=float)))]

    def gripper_pose(self, q: Sequence[float]) -> np.ndarray:
        """The gripper frame in the world at q, 4 × 4 (the kernels' ``gripper_pose``)."""
        body, frame = self.gripper
        return self.world_frames(q)[body].then(frame).matrix.copy()

    def home(self) -> np.ndarray:
        """A configuration to show the robot in: at the origin, heading along x, every joint
        at zero or at the limit nearest to it (the two-link arm horizontal, θ2 = 3π/2)."""
        q = np.zeros(len(self.coordinates))
        for body in self.bodies:
            j = body.joint
            if j is not None and j.coordinate is not None:
                q[j.coordinate] = min(max(0.0, j.lower if j.lower is not None else -math.inf),
                                      j.upper if j.upper is not None else math.inf)
        if "l_2" in self.geometry:
            q[4] = 1.5 * math.pi
        return q


def _default_supports(wheels: Wheels) -> tuple[Support, ...]:
    l, r, c = wheels.half_axle, wheels.radius, wheels.midpoint
    radius = DEFAULT_SUPPORT_RADIUS * r
    return tuple(Support(np.array([c[0] + sx * DEFAULT_SUPPORT_OFFSET * l, c[1] + sy * l, radius]), radius, "default")
                 for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)))


def _two_link_tree(rob: RobotModel) -> BodyTree:
    """MODEL §1's bodies: the platform on the ground at the axle midpoint, wheels at (0, ±l, r)
    spinning about y, link 1 turning about z at (d, 0, 0), link 2 about y at (0, 0, 2 l_1) in a
    frame turned by π/2 about y (θ_2 = 0 points it down), the gripper at its tip (2 l_2, 0, 0);
    their shapes as the URDF export's (a deck, wheel discs, columns), the arm's column from the
    deck up."""
    g = rob.geometry
    l, r, l1, l2, d = (float(g[k]) for k in ("l", "r", "l_1", "l_2", "d"))
    names = rob.body_parameter_names

    def params(body: str) -> tuple[str, ...]:
        return tuple(f"{body}.{p}" for p in names[body])

    y, z = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    half_pi_y = np.array(axis_rotation(y, math.pi / 2))
    deck = Shape("box", (max(l, d) + r, l, 0.05 * r), Frame.of((0, 0, r)), "platform")
    bodies = (
        TreeBody("platform", -1, Frame.identity(), None, params("platform"), (deck,)),
        TreeBody("wheel_left", 0, Frame.of((0, l, r)), TreeJoint("wheel_left", "wheel", y), params("wheel")),
        TreeBody("wheel_right", 0, Frame.of((0, -l, r)), TreeJoint("wheel_right", "wheel", y), params("wheel")),
        TreeBody("link1", 0, Frame.of((d, 0, 0)), TreeJoint("theta_1", "revolute", z, 3), params("link1"),
                 (Shape("cylinder", (0.05 * l1, l1 - r / 2), Frame.of((0, 0, l1 + r / 2)), "link1"),)),
        TreeBody("link2", 3, Frame.of((0, 0, 2 * l1), half_pi_y), TreeJoint("theta_2", "revolute", y, 4),
                 params("link2"),
                 (Shape("cylinder", (0.05 * l2, l2), Frame.of((l2, 0, 0), half_pi_y), "link2"),)),
    )
    wheels = Wheels(1, 2, r, l, np.array([0.0, 0.0, r]))
    gripper = Frame.of((2 * l2, 0, 0))
    return BodyTree(name=rob.name, quasi_velocities=rob.quasi_velocities, coordinates=tuple(rob.coordinates),
                    torques=("wheel_left", "wheel_right", "theta_1", "theta_2"),
                    standard_names=tuple(rob.standard_names), bodies=bodies, wheels=wheels,
                    supports=_default_supports(wheels), gripper=(4, gripper), wrist=(4, gripper, "gripper"),
                    gripper_axis=y, geometry=dict(g))


def _shape(entry: dict, link_frame: Frame, link: str) -> Shape | None:
    """A URDF collision element as a :class:`Shape` in its body's frame (None: a mesh)."""
    frame = link_frame.then(Frame.of(entry["xyz"], _rpy(*entry["rpy"])))
    kind = entry["type"]
    if kind == "box":
        return Shape("box", tuple(float(s) / 2 for s in entry["size"]), frame, link)
    if kind == "cylinder":
        return Shape("cylinder", (float(entry["radius"]), float(entry["length"]) / 2), frame, link)
    if kind == "sphere":
        return Shape("sphere", (float(entry["radius"]),), frame, link)
    return None


def _urdf_tree(rob: RobotModel) -> BodyTree:
    """A URDF robot's tree from its manifest (MODEL §9's ``tree``)."""
    m = rob.manifest
    tree = m["tree"]
    names = [b["name"] for b in tree["bodies"]]
    standard = set(rob.standard_names)
    coordinates = list(rob.coordinates)
    wheel = tree["wheels"]
    link_frames = {link: (names.index(f["body"]), Frame.of(f["xyz"], f["rotation"])) for link, f in tree["links"].items()}
    shapes: dict[int, list[Shape]] = {i: [] for i in range(len(names))}
    meshes: dict[int, list[str]] = {i: [] for i in range(len(names))}
    supports = []
    wheel_bodies = {names.index(b["name"]) for b in tree["bodies"] if b["kind"] == "wheel"}
    for link, entries in tree["collisions"].items():
        body, frame = link_frames[link]
        for entry in entries:
            shape = _shape(entry, frame, link)
            if shape is None:
                meshes[body].append(entry["filename"])
            elif body in wheel_bodies:
                continue                      # the wheel's contact is a sphere (see the MJCF writer)
            elif body == 0 and shape.kind == "sphere" and \
                    abs(shape.frame.translation[2] - shape.size[0]) < GROUND_TOLERANCE:
                supports.append(Support(shape.frame.translation, shape.size[0], link))
            else:
                shapes[body].append(shape)
    bodies = []
    for i, b in enumerate(tree["bodies"]):
        joint = None
        if b["joint"] is not None:
            data = tree["joints"][b["joint"]]
            kind = "wheel" if b["kind"] == "wheel" else b["kind"]
            damping, armature = (f"{b['joint']}.{suffix}" for suffix in ("fv", "Ia"))
            joint = TreeJoint(b["joint"], kind, np.array(b["axis"], dtype=float),
                              coordinates.index(b["joint"]) if kind != "wheel" else None,
                              data["lower"], data["upper"], data["effort"],
                              damping if damping in standard else None, armature if armature in standard else None)
        bodies.append(TreeBody(b["name"], names.index(b["parent"]) if b["parent"] else -1,
                               Frame.of(b["placement"]["xyz"], b["placement"]["rotation"]), joint,
                               tuple(f"{b['name']}.{p}" for p in rob.body_parameter_names[b["name"]]),
                               tuple(shapes[i]), tuple(meshes[i])))
    wheels = Wheels(names.index(next(b["name"] for b in tree["bodies"] if b["joint"] == wheel["left"])),
                    names.index(next(b["name"] for b in tree["bodies"] if b["joint"] == wheel["right"])),
                    float(wheel["radius"]), float(wheel["half_axle"]), np.array(wheel["midpoint"], dtype=float))
    gripper = link_frames[m["gripper"]["link"]]
    sensor = link_frames.get(WRIST_SENSOR_LINK)
    wrist = (*sensor, WRIST_SENSOR_LINK) if sensor is not None and sensor[0] == gripper[0] else \
        (*gripper, m["gripper"]["link"])
    axis = m["gripper"]["paper_pose"]
    return BodyTree(name=rob.name, quasi_velocities=rob.quasi_velocities, coordinates=tuple(coordinates),
                    torques=tuple(m["torques"]), standard_names=tuple(rob.standard_names), bodies=tuple(bodies),
                    wheels=wheels, supports=tuple(supports) or _default_supports(wheels), gripper=gripper,
                    wrist=wrist, gripper_axis=None if axis is None else np.array(axis, dtype=float),
                    geometry=dict(rob.geometry))


def body_tree(rob: RobotModel) -> BodyTree:
    """The robot's bodies (see the module docstring), from its generated model."""
    return _urdf_tree(rob) if "tree" in rob.manifest else _two_link_tree(rob)
