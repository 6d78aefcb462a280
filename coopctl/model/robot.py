"""The compiled kernels of a generated robot model: an immutable :class:`RobotModel` and
per-thread :class:`RobotData` (the model/data split of Pinocchio's ``Model``/``Data``).

A model holds what never changes — names, dimensions, the base-parameter map, the compiled
functions. A data holds the scratch buffers the kernels are called through: each kernel is
a compiled CasADi function called through a ``FunctionBuffer`` whose input and output
arrays are bound once, so a call costs a copy-in, the compiled code and a copy-out (a
microsecond or two) instead of the ≈ 15 µs + 9 µs per argument of ``Function.__call__``.
A data serves one thread; ``model.data()`` makes another. For convenience the model's own
kernel methods (``rob.M1(q, p)``) use a data of the calling thread, made on first use, so a
model may be shared by threads.

    >>> rob = load_robot("paper")
    >>> M1 = rob.M1(q, rob.standard_defaults())
    >>> data = rob.data()                     # buffers of one's own, e.g. for a worker thread
    >>> M1 = data.M1(q, p)

Generated models are looked up by name in, in order: folders given by the caller (a
scenario's ``models`` key), the folders of ``COOPCTL_MODELS`` (separated like PATH),
``./generated`` of the working folder, and the models shipped with the package. The model's
libraries are built on first use into the user cache (:func:`~coopctl.model_format.build.cache_dir`).
"""
from __future__ import annotations

import os
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from coopctl.model_format.build import load_functions
from coopctl.model_format.errors import InputError, StaleModelError
from coopctl.model_format.inertial import Inertial, body_parameters, inertial_from_standard, parse_inertial
from coopctl.model_format.input_file import read_json
from coopctl.model_format.manifest import MANIFEST, REGENERATE, kernels_stem, load_manifest, sha256
from coopctl.symbolic.kernel import Kernel

SHIPPED_MODELS = Path(__file__).resolve().parent.parent / "models"
"""The models shipped with the package (in a checkout, the project's ``generated/``)."""




@dataclass(frozen=True)
class Dimensions:
    """The sizes of one robot model, stated once."""

    coordinates: int         # q = [x, y, θ, θ1, θ2]
    quasi_velocities: int    # ζ̇ = [η̇; θ̇1; θ̇2]
    standard: int            # standard parameters π (10 per body, 3 for the wheels)
    base: int                # base parameters b = P π


Array = np.ndarray


class _RobotKernelCalls:
    """The robot kernels (MODEL §1, §4) as typed methods; ``q`` = [x, y, θ, θ1, θ2],
    ``p`` the standard parameters, ``zeta_dot`` the quasi-velocities."""

    def _kernel(self, name: str) -> Kernel:
        raise NotImplementedError

    def M(self, q: Array, p: Array) -> Array:
        """Inertia matrix M(q) (5×5), unconstrained, the Hessian of T (MODEL §1)."""
        return self._kernel("M")(q, p)

    def C(self, q: Array, qdot: Array, p: Array) -> Array:
        """Coriolis matrix C(q, q̇) (5×5) from Christoffel symbols (MODEL §1)."""
        return self._kernel("C")(q, qdot, p)

    def G(self, q: Array, p: Array) -> Array:
        """Gravity vector G(q) = ∂V/∂q (MODEL §1)."""
        return self._kernel("G")(q, p)

    def kinetic_energy(self, q: Array, qdot: Array, p: Array) -> Array:
        """T(q, q̇) of all bodies, wheel spin included (MODEL §1), as a 1-vector."""
        return self._kernel("kinetic_energy")(q, qdot, p)

    def potential_energy(self, q: Array, p: Array) -> Array:
        """V(q) (MODEL §1), as a 1-vector."""
        return self._kernel("potential_energy")(q, p)

    def A(self, q: Array) -> Array:
        """No-lateral-slip constraint row A(q) (1×5), A q̇ = 0 (paper (2), MODEL §1)."""
        return self._kernel("A")(q)

    def B(self, q: Array) -> Array:
        """Input matrix B(q) (5×4): generalised forces of τ = [τ_l, τ_r, τ_1, τ_2] (paper (1))."""
        return self._kernel("B")(q)

    def H_bar(self, q: Array) -> Array:
        """H̄(q) (5×4) with q̇ = H̄ ζ̇ (paper (3), MODEL §1)."""
        return self._kernel("H_bar")(q)

    def H_bar_dot(self, q: Array, zeta_dot: Array) -> Array:
        """dH̄/dt along q̇ = H̄ ζ̇."""
        return self._kernel("H_bar_dot")(q, zeta_dot)

    def M1(self, q: Array, p: Array) -> Array:
        """Reduced inertia M¹ = H̄ᵀ M H̄ (4×4, paper (4), MODEL §1)."""
        return self._kernel("M1")(q, p)

    def C1(self, q: Array, zeta_dot: Array, p: Array) -> Array:
        """Reduced Coriolis matrix C¹ = H̄ᵀ (M dH̄/dt + C H̄) (4×4, paper (4), MODEL §1)."""
        return self._kernel("C1")(q, zeta_dot, p)

    def G1(self, q: Array, p: Array) -> Array:
        """Reduced gravity G¹ = H̄ᵀ G (paper (4))."""
        return self._kernel("G1")(q, p)

    def h1(self, q: Array, zeta_dot: Array, p: Array) -> Array:
        """Reduced bias forces h¹ = C¹ζ̇ (+ F¹ζ̇) + G¹, without forming C¹ (paper (4))."""
        return self._kernel("h1")(q, zeta_dot, p)

    def B1(self, q: Array) -> Array:
        """Reduced input matrix B¹ = H̄ᵀ B, u = B¹ τ (4×4, paper (4))."""
        return self._kernel("B1")(q)

    def fk(self, q: Array) -> Array:
        """Gripper pose [x_e, y_e, z_e, β_e] (MODEL §1)."""
        return self._kernel("fk")(q)

    def J_e(self, q: Array) -> Array:
        """Gripper Jacobian J_e = ∂p_e/∂q H̄ (4×4, MODEL §1)."""
        return self._kernel("J_e")(q)

    def J_e_dot(self, q: Array, zeta_dot: Array) -> Array:
        """dJ_e/dt along q̇ = H̄ ζ̇."""
        return self._kernel("J_e_dot")(q, zeta_dot)

    def J_e_inv(self, q: Array) -> Array:
        """J_e⁻¹ = adj(J_e)/det J_e in closed form (MODEL §1)."""
        return self._kernel("J_e_inv")(q)

    def J_e_det(self, q: Array) -> Array:
        """det J_e (−2 d l_2 sin θ_2 for the unicycle quasi-velocities, MODEL §1), a 1-vector."""
        return self._kernel("J_e_det")(q)

    def Y(self, q: Array, zeta_dot: Array, zeta_dot_r: Array, zeta_ddot_r: Array) -> Array:
        """Slotine–Li regressor over the base parameters: Y b = M¹ζ̈_r + C¹ζ̇_r + G¹ (MODEL §4)."""
        return self._kernel("Y")(q, zeta_dot, zeta_dot_r, zeta_ddot_r)

    def Y_standard(self, q: Array, zeta_dot: Array, zeta_dot_r: Array, zeta_ddot_r: Array) -> Array:
        """The same regressor over the standard parameters π (MODEL §4)."""
        return self._kernel("Y_standard")(q, zeta_dot, zeta_dot_r, zeta_ddot_r)

    def to_base(self, p: Array) -> Array:
        """Base parameters b = P π (MODEL §4)."""
        return self._kernel("to_base")(p)

    def fk_jacobian(self, q: Array) -> Array:
        """∂p_e/∂q (4×5), the gripper pose differentiated in the full coordinates."""
        return self._kernel("fk_jacobian")(q)

    def F1(self, p: Array) -> Array:
        """Reduced viscous friction F¹ of the joints' damping parameters (URDF robots, MODEL §9)."""
        return self._kernel("F1")(p)

    def gripper_pose(self, q: Array) -> Array:
        """The gripper frame in the world, a 4×4 homogeneous transform (MODEL §9)."""
        return self._kernel("gripper_pose")(q)

    def gripper_jacobian(self, q: Array) -> Array:
        """The gripper frame's 6×n_ζ Jacobian: linear velocity of its origin, then angular
        velocity, world axes (MODEL §9)."""
        return self._kernel("gripper_jacobian")(q)

    def gripper_jacobian_dot(self, q: Array, zeta_dot: Array) -> Array:
        """Its time derivative along q̇ = H̄ ζ̇."""
        return self._kernel("gripper_jacobian_dot")(q, zeta_dot)


class _ObjectKernelCalls:
    """The carried object's kernels (MODEL §2): ``p_o = [m_o, I_o]``, ``grasp = [a_x, a_y,
    a_z, β_0]`` (grasp point in the object frame, gripper yaw relative to the object),
    ``l_c = [l_c1, l_c2]``."""

    def _kernel(self, name: str) -> Kernel:
        raise NotImplementedError

    def M_o(self, p_o: Array) -> Array:
        """Object inertia M_o = diag(m_o, m_o, m_o, I_o) (paper (6))."""
        return self._kernel("M_o")(p_o)

    def C_o(self, xdot_o: Array, p_o: Array) -> Array:
        """Object Coriolis matrix C_o (zero for an object held level, paper (6))."""
        return self._kernel("C_o")(xdot_o, p_o)

    def G_o(self, p_o: Array) -> Array:
        """Object gravity G_o = [0, 0, m_o g, 0] (paper (6))."""
        return self._kernel("G_o")(p_o)

    def grasp_pose(self, x_o: Array, grasp: Array) -> Array:
        """Pose [x, y, z, β] of a grasp on the object at x_o (MODEL §2)."""
        return self._kernel("grasp_pose")(x_o, grasp)

    def J_io(self, x_o: Array, grasp: Array) -> Array:
        """Grasp Jacobian J_io = ∂p_ie/∂x_o (MODEL §2)."""
        return self._kernel("J_io")(x_o, grasp)

    def J_io_dot(self, x_o: Array, xdot_o: Array, grasp: Array) -> Array:
        """dJ_io/dt."""
        return self._kernel("J_io_dot")(x_o, xdot_o, grasp)

    def W(self, x_o: Array, l_c: Array) -> Array:
        """Internal-force basis W (8×4), J_oᵀ W = 0, for grasps at −l_c1 and +l_c2 (MODEL §2)."""
        return self._kernel("W")(x_o, l_c)

    def Y_o(self, xddot_r: Array) -> Array:
        """Object regressor: Y_o ϑ_o = M_o ẍ_r + G_o, ϑ_o = [m_o, I_o] (MODEL §4)."""
        return self._kernel("Y_o")(xddot_r)

    # the spatial object (MODEL §11): x_o = [p; quaternion], ν = [ṗ; ω], p_o = [m, Ixx, Ixy,
    # Ixz, Iyy, Iyz, Izz], a grasp [a; roll, pitch, yaw]
    def object6_M_o(self, x_o: Array, p_o: Array) -> Array:
        """M_o = blockdiag(m I, R I Rᵀ) (MODEL §11)."""
        return self._kernel("object6_M_o")(x_o, p_o)

    def object6_C_o(self, x_o: Array, xdot_o: Array, p_o: Array) -> Array:
        """C_o = ½ Ṁ_o − ½ S(I_w ω) (MODEL §11)."""
        return self._kernel("object6_C_o")(x_o, xdot_o, p_o)

    def object6_G_o(self, p_o: Array) -> Array:
        """G_o = [0, 0, m g, 0, 0, 0]."""
        return self._kernel("object6_G_o")(p_o)

    def object6_grasp_pose(self, x_o: Array, grasp: Array) -> Array:
        """The 4 × 4 frame of a rigid grasp on the object at x_o (MODEL §11)."""
        return self._kernel("object6_grasp_pose")(x_o, grasp)

    def object6_J_io(self, x_o: Array, grasp: Array) -> Array:
        """J_io = [I, −S(R a); 0, I] (MODEL §11)."""
        return self._kernel("object6_J_io")(x_o, grasp)

    def object6_J_io_dot(self, x_o: Array, xdot_o: Array, grasp: Array) -> Array:
        """dJ_io/dt."""
        return self._kernel("object6_J_io_dot")(x_o, xdot_o, grasp)

    def object6_Y_o(self, x_o: Array, xdot_o: Array, xdot_r: Array, xddot_r: Array) -> Array:
        """Y_o ϑ_o = M_o ν̇_r + C_o ν_r + G_o (MODEL §11)."""
        return self._kernel("object6_Y_o")(x_o, xdot_o, xdot_r, xddot_r)


ROBOT_KERNELS = tuple(n for n in vars(_RobotKernelCalls) if not n.startswith("_"))
OBJECT_KERNELS = tuple(n for n in vars(_ObjectKernelCalls) if not n.startswith("_"))


class ObjectData(_ObjectKernelCalls):
    def __init__(self, kernels: Mapping[str, Kernel]):
        self._kernels = kernels

    def _kernel(self, name: str) -> Kernel:
        return self._kernels[name]


class RobotData(_RobotKernelCalls):
    """The scratch buffers of every kernel of one model, for one thread."""

    def __init__(self, model: RobotModel):
        self.model = model
        self._kernels = {name: Kernel(f) for name, f in model.functions.items()}
        self.object = ObjectData(self._kernels)

    def _kernel(self, name: str) -> Kernel:
        return self._kernels[name]


class _ThreadObject(_ObjectKernelCalls):
    def __init__(self, model: RobotModel):
        self._model = model

    def _kernel(self, name: str) -> Kernel:
        return self._model._thread_data()._kernel(name)


@dataclass(frozen=True)
class HardwareLimits:
    """A robot's limits: joint positions (q[3:]) [m or rad], joint rates [m/s or rad/s], the
    efforts of its torques τ [N or N m] (wheels first, as the torques are ordered) and its
    wheels' speed [rad/s]."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    wheel_speed: float = np.inf         # the wheels' joint velocity limit [rad/s]


class RobotModel(_RobotKernelCalls):
    """One generated robot model: immutable (names, dimensions, base-parameter map,
    compiled functions); its kernel methods run on the calling thread's own data."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self.manifest = load_manifest(self.directory)
        m = self.manifest
        self.name: str = m["robot"]
        self.robot_file_sha256: str = m["robot_file_sha256"]
        self.quasi_velocities: str = m["quasi_velocities"]["choice"]
        self.zeta_dot_names: list[str] = list(m["quasi_velocities"]["zeta_dot"])
        self.geometry: dict[str, float] = dict(m["geometry"])
        self.coordinates: list[str] = list(m["coordinates"])
        self.standard_names: list[str] = list(m["parameters"]["names"])
        self.base_names: list[str] = list(m["base_parameters"]["names"])
        self.base_definitions: dict[str, str] = dict(m["base_parameters"]["definitions"])
        self.base_map = np.array(m["base_parameters"]["map"])
        self._base_kept = list(m["base_parameters"]["kept"])
        self.dims = Dimensions(coordinates=len(self.coordinates), quasi_velocities=len(self.zeta_dot_names),
                               standard=len(self.standard_names), base=len(self.base_names))
        compiled, self.library = load_functions(self.directory / m["library"]["source"],
                                                list(m["functions"]), tuple(m["library"]["flags"]))
        prefix = len(self.name) + 1
        self.functions: dict[str, ca.Function] = {name[prefix:]: f for name, f in compiled.items()}
        if "fk" in self.functions:           # a URDF arm may have no 4-D pose (MODEL §9)
            self.functions["fk_jacobian"] = self._fk_jacobian()
        self._local = threading.local()
        self.object = _ThreadObject(self)

    def _fk_jacobian(self) -> ca.Function:
        q = ca.SX.sym("q", self.dims.coordinates)
        return ca.Function(f"{self.name}_fk_jacobian", [q],
                           [ca.densify(ca.jacobian(self.symbolic["fk"](q), q))], ["q"], ["J"])

    def data(self) -> RobotData:
        """Scratch buffers of one's own (one per thread)."""
        return RobotData(self)

    def _thread_data(self) -> RobotData:
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = RobotData(self)
        return data

    def _kernel(self, name: str) -> Kernel:
        return self._thread_data()._kernel(name)

    @cached_property
    def symbolic(self) -> dict[str, ca.Function]:
        """The same functions as SX (deserialized), to inline into larger CasADi expressions
        such as the closed loop; keys as the kernel methods (``"M1"``, ``"J_io"``, …)."""
        functions = ca.FileDeserializer(str(self.directory / f"{kernels_stem(self.name)}.casadi")).unpack()
        return {f.name()[len(self.name) + 1:]: f for f in functions}

    # ---- parameters ------------------------------------------------------------------
    @cached_property
    def body_parameter_names(self) -> dict[str, list[str]]:
        """Each body's parameters, ``{"platform": ["m", "mx", …], "wheel": ["m", "Iyy", "Izz"], …}``."""
        return body_groups(self.standard_names)

    def inertials(self, standard_parameters: np.ndarray) -> dict[str, Inertial]:
        """Per body (platform, wheel, link1, link2) the inertial of the standard parameters."""
        values = dict(zip(self.standard_names, np.asarray(standard_parameters, dtype=float)))
        return {body: inertial_from_standard({p: values[f"{body}.{p}"] for p in params})
                for body, params in self.body_parameter_names.items()}

    def standard_defaults(self) -> np.ndarray:
        """The robot file's standard parameters, in ``standard_names`` order."""
        return np.array(self.manifest["parameters"]["defaults"], dtype=float)

    def standard_from_inertials(self, inertials: Mapping[str, Mapping],
                                source: str | Path | None = None,
                                base: np.ndarray | None = None) -> np.ndarray:
        """Standard parameters from URDF-style inertials ``{body: {mass, com, inertia}}``;
        bodies left out keep their values in ``base`` (default: the robot file's)."""
        return standard_from_inertials(self.standard_names, self.standard_defaults() if base is None
                                       else base, inertials, source)

    def from_base(self, b: Sequence[float]) -> np.ndarray:
        """Standard parameters with the same dynamics as base parameters ``b``: each base
        parameter on the standard parameter it is led by, the rest zero."""
        p = np.zeros(self.dims.standard)
        p[self._base_kept] = b
        return p

    # ---- hardware limits ------------------------------------------------------------
    @cached_property
    def limits(self) -> HardwareLimits:
        """The joints' position, velocity and effort limits of a URDF robot (its manifest's
        ``tree``); ±∞ where the robot file states none (the TOML robots)."""
        joints = self.manifest.get("tree", {}).get("joints", {})
        names = self.coordinates[3:]

        def value(joint: str, key: str, default: float) -> float:
            found = joints.get(joint, {}).get(key)
            return default if found is None else float(found)
        effort = [value(name, "effort", np.inf) for name in self.manifest.get("torques", [])]
        wheels = self.manifest.get("tree", {}).get("wheels", {})
        wheel_speed = min((value(wheels[side], "velocity", np.inf) for side in ("left", "right") if side in wheels),
                          default=np.inf)
        return HardwareLimits(lower=np.array([value(n, "lower", -np.inf) for n in names]),
                              upper=np.array([value(n, "upper", np.inf) for n in names]),
                              velocity=np.array([value(n, "velocity", np.inf) for n in names]),
                              effort=np.array(effort if effort else [np.inf] * self.dims.quasi_velocities),
                              wheel_speed=wheel_speed)

    def arm_reach(self) -> float:
        """An upper bound of how far the gripper gets from the arm's first joint [m]: the sum of
        the joint offsets along its chain (a URDF robot's manifest ``tree``; 0 without one)."""
        tree = self.manifest.get("tree", {})
        bodies = {body["name"]: body for body in tree.get("bodies", [])}
        body = bodies.get(self.manifest.get("gripper", {}).get("body"))
        reach = 0.0
        while body is not None and body.get("parent") is not None and body["kind"] != "platform":
            parent = bodies.get(body["parent"])
            if parent is None or parent["kind"] == "platform":
                break
            reach += float(np.linalg.norm(body["placement"]["xyz"]))
            body = parent
        link = tree.get("links", {}).get(self.manifest.get("gripper", {}).get("link"), {})
        return reach + float(np.linalg.norm(link.get("xyz", [0.0, 0.0, 0.0])))

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the joint coordinates q[3:] (the platform's x, y, θ have none)."""
        return self.limits.lower, self.limits.upper

    def __repr__(self) -> str:
        return (f"<RobotModel {self.name} ({self.quasi_velocities}): "
                f"{self.dims.standard} standard, {self.dims.base} base parameters>")


JOINT_PARAMETERS = ("fv", "Ia")
"""A free joint's own standard parameters (``<joint>.fv`` viscous friction, ``<joint>.Ia``
armature, MODEL §9); every other ``<name>.<param>`` is a body's inertial parameter."""


def body_groups(standard_names: Sequence[str]) -> dict[str, list[str]]:
    """Each body's inertial parameter names, in order, from ``<body>.<param>`` names (a joint's
    :data:`JOINT_PARAMETERS` left out)."""
    bodies: dict[str, list[str]] = {}
    for name in standard_names:
        body, param = name.split(".", 1)
        if param not in JOINT_PARAMETERS:
            bodies.setdefault(body, []).append(param)
    return bodies


def standard_from_inertials(standard_names: Sequence[str], base: np.ndarray,
                            inertials: Mapping[str, Mapping],
                            source: str | Path | None = None) -> np.ndarray:
    """``base`` (standard parameters, ``standard_names`` order) with the bodies of
    ``inertials`` (URDF-style ``{mass, com, inertia}``) replaced. A key may carry a prefix for
    error messages (``"true_inertials.link2"``): the body is its last part."""
    values = np.array(base, dtype=float)
    bodies = body_groups(standard_names)
    index = {name: i for i, name in enumerate(standard_names)}
    for key, table in inertials.items():
        body = key.rsplit(".", 1)[-1]
        if body not in bodies:
            raise InputError(source, key, f"unknown body; the robot has {', '.join(bodies)}")
        inertial = parse_inertial(table, source, key)
        for param, value in zip(bodies[body], body_parameters(inertial, bodies[body], source, key)):
            values[index[f"{body}.{param}"]] = value
    return values


def model_folders(extra: Sequence[Path] = ()) -> list[Path]:
    """Where generated models are looked up by name, in order (see the module docstring)."""
    configured = [Path(p) for p in os.environ.get("COOPCTL_MODELS", "").split(os.pathsep) if p]
    return [*map(Path, extra), *configured, Path.cwd() / "generated", SHIPPED_MODELS]


def find_model(robot: str | Path, folders: Sequence[Path] = (), robot_file: Path | None = None) -> Path:
    """A robot name (looked up in :func:`model_folders`) or the path of a model folder; with
    ``robot_file``, the first model of that name generated from that file as it is, else the
    first of that name (which the caller finds stale): a model of the same name generated
    from another file (a user's own ``./generated/tiago``) does not hide the one asked for."""
    path = Path(robot)
    if (path / MANIFEST).is_file():
        return path
    found = [folder / str(robot) for folder in model_folders(folders) if (folder / str(robot) / MANIFEST).is_file()]
    if robot_file is not None and len(found) > 1:
        digest = sha256(robot_file)
        for candidate in found:
            try:
                manifest = read_json(candidate / MANIFEST, "model manifest")
            except InputError:
                continue                                  # unreadable: the caller's load says why
            if isinstance(manifest, dict) and manifest.get("robot_file_sha256") == digest:
                return candidate
    if found:
        return found[0]
    known = sorted({p.parent.name for f in model_folders(folders) for p in f.glob(f"*/{MANIFEST}")})
    raise InputError(None, None, f"no generated model {str(robot)!r} (looked in "
                                 f"{', '.join(map(str, model_folders(folders)))}; found: "
                                 f"{', '.join(known) or 'none'}); {REGENERATE}")


_MODELS: dict[tuple[Path, str], RobotModel] = {}
_MODELS_LOCK = threading.Lock()


def load_robot(robot: str | Path, robot_file: Path | None = None,
               folders: Sequence[Path] = ()) -> RobotModel:
    """The model of a generated robot (by name or folder), its library built on first use;
    with ``robot_file``, refused unless generated from that file as it is now. Loaded once
    per process and manifest, even when threads ask together."""
    directory = find_model(robot, folders, robot_file).resolve()
    key = (directory, sha256(directory / MANIFEST))
    with _MODELS_LOCK:
        if key not in _MODELS:
            _MODELS[key] = RobotModel(directory)
        model = _MODELS[key]
    if robot_file is not None and sha256(robot_file) != model.robot_file_sha256:
        raise StaleModelError(f"generated model {directory} is stale: the robot file {robot_file} "
                              f"changed since it was generated; run `python -m modelgen generate "
                              f"{robot_file} --out {directory}`")
    return model
