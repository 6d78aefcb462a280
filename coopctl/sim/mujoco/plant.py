"""A MuJoCo plant of a team's scene: reset to a state, apply torques and disturbances, step at
the control period, read out the measured quantities — for every robot the generator knows
(two-link robots, URDF robots, teams of different robots) and both tasks.

Coordinates as the models' (:mod:`coopctl.sim.mujoco.robot_dofs`): q_i = [x, y, θ, joints…] the
platform's free joint (θ its heading, unwrapped continuously) and its joints; ζ̇_i = [v, ω,
joint rates]. The object: ``planar4`` x_o = [x, y, z, φ], its three slides and its yaw hinge;
``spatial6`` x_o = [p; quaternion (w, x, y, z)], its free joint, and the twist ẋ_o = [ṗ; ω]
with ω in world axes (MuJoCo's free joint has it in the object's).

Disturbances d_i (MODEL §6) are generalized forces in q coordinates entering the model as
``M q̈ + C q̇ + G + d = B τ + …``, so MuJoCo receives −d_i as ``qfrc_applied``: on the free
joint's world-frame translational dofs −(d_x, d_y) (the free joint's linear velocity is the
platform frame origin's, q's (x, y)), on its rotational dofs, whose velocity is the angular
velocity in the body frame, the moment −d_θ about the *world* vertical, i.e. −d_θ R[2, :]
with R the platform's rotation (θ̇ = R[2, :] ω_body), and −d_j on the joints. Disturbances are
held over each control period at their value at its midpoint.

Grasp wrenches F_e,i (MODEL §2, §11: the wrench the object exerts on gripper i, world axes) are
what MuJoCo applied over the last substep (a sensor's reading half a substep old), computed
together with the site frames of that instant, vectorised:

- ``planar4`` [f_x, f_y, f_z, τ_β] from the grasp rows' constraint forces: the ``connect``
  force f_c on the tip and the yaw tendon's tension T along n = (A − B)/|A − B| at its gripper
  site A, so f = f_c + T n and τ_β = ((A − tip) × T n)_z;
- ``spatial6`` [f; m], the moment about the gripper frame's origin, from the wrist's six-axis
  force/torque sensor (``r{i}_wrist_force``, ``r{i}_wrist_torque``: the wrench [f_s; t_s] the
  arm exerts on the massless wrist body, in the sensor's axes R_s, about its origin p_s; with
  nothing beyond the wrist but the grasp, minus the object's): f = −R_s f_s and
  m = −R_s t_s + (p_s − p_g) × f, p_g the gripper frame's origin.

Torques: each actuator saturates at its ``ctrlrange`` (the scene's effort limits,
:attr:`MujocoPlant.effort`); MuJoCo clamps a command beyond it.

The model's wheels roll without slip at any traction. Per robot the plant reads what its
two wheel contacts did over the last substep (their contact sensors): ``wheel_friction``,
the larger |f_t|/f_n (0 for a wheel off the ground) — the friction coefficient the motion
used at the scene's load distribution; ``wheel_load``, the smaller normal force (0: a wheel
off the ground); and ``wheel_slip``, the larger ground speed of a wheel's contact point
(the model has 0; soft contacts creep at about a mm/s).
"""
from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np

from coopctl.control.controller import robot_rows
from coopctl.model_format.inertial import Inertial
from coopctl.sim.mujoco.mjcf import WHEELS, Scene, admissible_inertial, object_body_inertia, quaternion
from coopctl.sim.mujoco.robot_dofs import QUASI_VELOCITIES, RESET_PENETRATION, RobotDofs

__all__ = ["RESET_PENETRATION", "BoundFunction", "Disturbances", "Measurement", "MujocoPlant", "rotation"]

WARNINGS: deque[str] = deque(maxlen=20)
"""MuJoCo's latest warning messages. MuJoCo would print them and append them to a
MUJOCO_LOG.TXT in the working directory; this package keeps them here instead (the plant
reports an unstable simulation through :attr:`MujocoPlant.unstable`)."""

if mujoco.get_mju_user_warning() is None:
    mujoco.set_mju_user_warning(WARNINGS.append)

TASK_SIZES = {"planar4": (4, 4), "spatial6": (7, 6)}
"""(pose entries, velocity and wrench entries) of the object in each task."""


class BoundFunction:
    """A compiled CasADi function evaluated in place on arrays bound to it once — MuJoCo's
    own (``qpos``, ``qvel``, ``site_xpos``, ``qfrc_applied`` stay where ``mj_makeData`` put
    them) or the caller's — so that a call copies nothing: ``evaluate()``."""

    def __init__(self, function: ca.Function, inputs: Sequence[np.ndarray], outputs: Sequence[np.ndarray]):
        self._buffer, self.evaluate = function.buffer()
        self.arrays = (*inputs, *outputs)           # kept alive with the buffer
        for i, array in enumerate(inputs):
            self._bind(array, function.nnz_in(i), function.name_in(i))
            self._buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(outputs):
            self._bind(array, function.nnz_out(i), function.name_out(i))
            self._buffer.set_res(i, memoryview(array))

    @staticmethod
    def _bind(array: np.ndarray, size: int, name: str) -> None:
        if array.dtype != np.float64 or not array.flags.c_contiguous or array.size != size:
            raise ValueError(f"{name}: cannot bind an array of {array.size} {array.dtype} "
                             f"(contiguous: {array.flags.c_contiguous}) to {size} float64 entries")


@dataclass(frozen=True)
class Disturbances:
    """d_i(t) = bias_i + amplitude_i ∘ sin(ω_i t + ϕ_i) in q coordinates, for m robots (rows
    of each robot's coordinates)."""

    bias: Sequence[np.ndarray]
    amplitude: Sequence[np.ndarray]
    frequency: np.ndarray     # (m,)
    phase: np.ndarray         # (m,)


@dataclass
class Measurement:
    """What the plant's sensors read at one instant (views refreshed by :meth:`MujocoPlant.read`).
    Per-robot readings are one robot a row: an m × n array, or a tuple of rows for robots of
    different sizes."""

    t: float
    x_o: np.ndarray           # (4,) [x, y, z, φ], or (7,) [p; quaternion]
    xdot_o: np.ndarray        # (4,), or the twist (6,) [ṗ; ω]
    q: np.ndarray | tuple     # per robot
    qdot: np.ndarray | tuple  # per robot
    zeta_dot: np.ndarray | tuple  # per robot, in its quasi-velocities
    F_e: np.ndarray           # (m, 4) [f_x, f_y, f_z, τ_β], or (m, 6) [f; m]: grasp wrenches, last substep
    lateral_slip: np.ndarray  # (m,) the axle midpoint's sideways speed [m/s], signed (left positive)
    tilt: np.ndarray          # (m,) platform's angle from level [rad] (the model has 0)
    wheel_friction: np.ndarray  # (m,) largest |f_t|/f_n of the two wheel contacts
    wheel_load: np.ndarray    # (m,) smallest normal force of the two wheel contacts [N] (0: off the ground)
    wheel_slip: np.ndarray    # (m,) largest ground speed of the two wheels' contact points [m/s]
    lambda_I: np.ndarray | None = None   # −(WᵀW)⁻¹WᵀF_e, with a sensor map


class MujocoPlant:
    """The scene of :func:`coopctl.sim.mujoco.mjcf.scene_mjcf` in MuJoCo, stepped at
    ``control_period`` (an integer number of the scene's timesteps) with torques held over
    the period and disturbances evaluated at each substep."""

    def __init__(self, scene: Scene, control_period: float,
                 quasi_velocities: Sequence[str] | None = None,
                 disturbances: Disturbances | None = None,
                 sensor_map: ca.Function | None = None):
        """``quasi_velocities``: each robot's (``unicycle`` or ``paper``; default its tree's).
        ``sensor_map``: x_o → −(WᵀW)⁻¹Wᵀ (n_λ × n_o m, W the internal-force basis at the
        object's pose, MODEL §2, §11) as a CasADi function; then :meth:`read` also gives
        λ_I = −(WᵀW)⁻¹Wᵀ F_e, what wrist force/torque sensors give."""
        self.scene = scene
        self.model = mdl = mujoco.MjModel.from_xml_string(scene.xml)
        self.data = mujoco.MjData(mdl)
        h = mdl.opt.timestep
        substeps = round(control_period / h)
        if substeps < 1 or abs(substeps * h - control_period) > 1e-9 * control_period:
            raise ValueError(f"control period {control_period} is not a multiple of the "
                             f"timestep {h}")
        self.substeps, self.control_period, self.timestep = substeps, control_period, h
        self.m = m = scene.robots
        quasi_velocities = tuple(quasi_velocities or (tree.quasi_velocities for tree in scene.trees))
        if len(quasi_velocities) != m or not set(quasi_velocities) <= set(QUASI_VELOCITIES):
            raise ValueError(f"expected the quasi-velocities (unicycle or paper) of {m} robots, "
                             f"got {quasi_velocities!r}")
        if any(k == "paper" and np.any(tree.wheels.midpoint[:2] != 0) for k, tree in zip(quasi_velocities, scene.trees)):
            raise ValueError("the paper's quasi-velocities need the platform's origin at its axle midpoint")
        self.quasi_velocities = quasi_velocities
        self.disturbances = disturbances
        self.robots = [RobotDofs.of(mdl, tree, f"r{i}_") for i, tree in enumerate(scene.trees)]
        self.coordinates = [len(tree.coordinates) for tree in scene.trees]
        self.rates = [len(tree.torques) for tree in scene.trees]
        if np.concatenate([r.actuators for r in self.robots]).tolist() != list(range(mdl.nu)):
            raise ValueError("scene actuators are not in the order of the robots' torques, robot by robot")
        self._qpos_index = [r.qpos_index for r in self.robots]
        self._qvel_index = [r.qvel_index for r in self.robots]
        self._wheel_v = [r.wheel_v for r in self.robots]
        self._force_index = [r.force_index for r in self.robots]
        self.half_axle = np.array([tree.wheels.half_axle for tree in scene.trees])    # l
        self.wheel_radius = np.array([tree.wheels.radius for tree in scene.trees])    # r
        self.effort = np.where(mdl.actuator_ctrllimited.astype(bool), mdl.actuator_ctrlrange[:, 1], np.inf)
        """Each actuator's torque limit, in the order of the stacked τ (∞: none)."""
        self._now = np.zeros(1)
        self._disturbance_forces = (BoundFunction(self._disturbance_function(), [self._now, self.data.qpos],
                                                  [self.data.qfrc_applied]) if disturbances else None)
        self.task = scene.task
        self.has_object = scene.has_object
        self.pose_size, self.object_size = TASK_SIZES[scene.task or "planar4"]
        self._grasp_rows = 0
        if self.has_object:
            self._init_object(mdl)
        self._wheel_contacts = np.array([[mdl.sensor_adr[mujoco.mj_name2id(
            mdl, mujoco.mjtObj.mjOBJ_SENSOR, f"r{i}_wheel_{side}_contact")] for side in WHEELS]
            for i in range(m)])
        self._heading = np.zeros(m)
        self._rows = np.zeros(max(self._grasp_rows, 1))
        self.sensor_map = sensor_map
        self.object_acceleration = np.zeros(self.object_size)
        """ẍ_o at the start of the last period (the state and the torques the period began
        with): MuJoCo's qacc of its first substep (the angular part in world axes)."""
        # views of MuJoCo's arrays, made once (each attribute access makes a new one)
        self._ctrl = self.data.ctrl
        self._object_qacc = self.data.qacc[self._object_dofs] if self.has_object else np.zeros(self.object_size)
        if self.task == "spatial6":
            self._object_rotation = self.data.xmat[self._object_body].reshape(3, 3)
        n_o = self.object_size
        shapes = {"x_o": self.pose_size, "xdot_o": n_o, "q": self.coordinates, "qdot": self.coordinates,
                  "zeta_dot": self.rates, "F_e": [n_o] * m, "lateral_slip": m, "tilt": m,
                  "wheel_friction": m, "wheel_load": m, "wheel_slip": m}
        if sensor_map is not None:
            shapes["lambda_I"] = sensor_map.size1_out(0)
        self._layout, offset = {}, 0
        for name, shape in shapes.items():
            size = int(np.sum(shape))
            self._layout[name] = (slice(offset, offset + size), shape)
            offset += size
        self.t = 0.0
        self.sensor_vector = np.zeros(offset)
        self._sensors = BoundFunction(self._sensor_function(), [
            self.data.qpos, self.data.qvel, self._rows, self.data.site_xpos.reshape(-1),
            self.data.site_xmat.reshape(-1), self._heading, self.data.sensordata], [self.sensor_vector])
        self.measurement = Measurement(t=0.0, **{name: self._view(name) for name in self._layout})
        q = self._layout["q"][0]
        self._headings_in_vector = [self.sensor_vector[q.start + start + 2:q.start + start + 3]
                                    for start in np.cumsum([0, *self.coordinates[:-1]])]

    def _init_object(self, mdl: mujoco.MjModel) -> None:
        """The object's and the grasps' addresses: slides and yaw hinge (planar4) or free joint
        (spatial6); the sites and equality rows a planar grasp's wrench is read from, or the
        wrist sensors a spatial one's is."""
        m = self.m

        def jid(name):
            return mujoco.mj_name2id(mdl, mujoco.mjtObj.mjOBJ_JOINT, name)

        def sid(name):
            return mujoco.mj_name2id(mdl, mujoco.mjtObj.mjOBJ_SITE, name)

        self._object_body = mujoco.mj_name2id(mdl, mujoco.mjtObj.mjOBJ_BODY, "object")
        eq_types = [mdl.eq_type[e] for e in range(mdl.neq)]
        if self.task == "spatial6":
            free = jid("object_base")
            self._object_q = mdl.jnt_qposadr[free] + np.arange(7)
            self._object_v = mdl.jnt_dofadr[free] + np.arange(6)
            if eq_types != [mujoco.mjtEq.mjEQ_WELD] * m:
                raise ValueError("scene equalities are not one weld per robot")
            self._wrist = np.array([sid(f"r{i}_wrist") for i in range(m)])
            self._tip = np.array([sid(f"r{i}_gripper") for i in range(m)])
            self._wrist_sensors = np.array([[mdl.sensor_adr[mujoco.mj_name2id(
                mdl, mujoco.mjtObj.mjOBJ_SENSOR, f"r{i}_wrist_{kind}")] for kind in ("force", "torque")]
                for i in range(m)])
        else:
            obj = [jid(f"object_{n}") for n in ("x", "y", "z", "yaw")]
            self._object_q = np.array([mdl.jnt_qposadr[j] for j in obj])
            self._object_v = np.array([mdl.jnt_dofadr[j] for j in obj])
            self._tip = np.array([sid(f"r{i}_gripper") for i in range(m)])
            self._yaw_gripper = np.array([sid(f"r{i}_yaw") for i in range(m)])
            self._yaw_object = np.array([sid(f"object_yaw{i}") for i in range(m)])
            self._grasp_rows = 4 * m
            if eq_types != [mujoco.mjtEq.mjEQ_CONNECT, mujoco.mjtEq.mjEQ_TENDON] * m:
                raise ValueError("scene equalities are not connect, tendon per robot")
        if not np.array_equal(self._object_v, self._object_v[0] + np.arange(self.object_size)):
            raise ValueError("the object's dofs are not consecutive")
        self._object_dofs = slice(int(self._object_v[0]), int(self._object_v[0]) + self.object_size)

    def _view(self, name: str) -> np.ndarray | tuple:
        """The reading ``name`` as a view of :attr:`sensor_vector` (per-robot ones a robot a row)."""
        sl, shape = self._layout[name]
        view = self.sensor_vector[sl]
        return robot_rows(view, shape) if isinstance(shape, list) else view

    # ---- state ---------------------------------------------------------------------
    def set_object_inertials(self, mass: float, *inertia: float) -> None:
        """The object's true mass and inertia (for schedules): planar4 its yaw inertia I_o,
        spatial6 the tensor's entries (I_xx, I_xy, I_xz, I_yy, I_yz, I_zz) about its mass
        centre; raised to the scene's minima."""
        opts = self.scene.options
        body = self._object_body
        if self.task == "spatial6":
            xx, xy, xz, yy, yz, zz = (float(v) for v in inertia)
            raised, _ = admissible_inertial(Inertial(mass=float(mass), com=(0.0, 0.0, 0.0),
                                                     inertia=((xx, xy, xz), (xy, yy, yz), (xz, yz, zz))),
                                            opts.min_mass, opts.min_inertia, "object")
            moments, axes = np.linalg.eigh(raised.tensor())
            if np.linalg.det(axes) < 0:
                axes[:, 0] = -axes[:, 0]
            self.model.body_mass[body] = raised.mass
            self.model.body_inertia[body] = moments
            self.model.body_iquat[body] = quaternion(axes)
            return
        self.model.body_mass[body] = max(float(mass), opts.min_mass)
        self.model.body_inertia[body] = object_body_inertia(inertia[0], opts.min_inertia)

    @staticmethod
    def _rows_of(values: np.ndarray | Sequence, name: str, sizes: Sequence[int]) -> list[np.ndarray]:
        """Per-robot rows of ``values``: rows already, or one vector stacked robot by robot."""
        if isinstance(values, np.ndarray) and values.ndim == 1 and values.size == sum(sizes):
            values = np.split(values, np.cumsum(sizes)[:-1])
        rows = [np.asarray(row, dtype=float).ravel() for row in values]
        if [row.size for row in rows] != list(sizes):
            raise ValueError(f"{name}: expected rows of sizes {list(sizes)}, one per robot")
        return rows

    def reset(self, q: np.ndarray | Sequence, x_o: Sequence[float] | None = None,
              xdot_o: Sequence[float] | None = None, zeta_dot: np.ndarray | Sequence | None = None,
              t: float = 0.0) -> None:
        """Put the robots at q (one robot a row), level on the ground, the object at x_o with
        velocity ẋ_o; robot velocities from ζ̇ (one robot a row), or, when None, those that
        keep every grasp, wheel and support constraint (the least-squares solution of
        MuJoCo's constraint Jacobian for the object's velocity: the closure ζ̇_i = L_i ẋ_o of
        a square robot). Wheels roll."""
        d, mdl = self.data, self.model
        mujoco.mj_resetData(mdl, d)
        qs = self._rows_of(q, "q", self.coordinates)
        zetas = [None] * self.m if zeta_dot is None else self._rows_of(zeta_dot, "zeta_dot", self.rates)
        for robot, q_i, z_i, kind in zip(self.robots, qs, zetas, self.quasi_velocities):
            robot.place(d.qpos, d.qvel, q_i, z_i, kind)
        self._heading[:] = [q_i[2] for q_i in qs]
        if self.has_object:
            d.qpos[self._object_q] = np.asarray(x_o, dtype=float)
            velocity = np.zeros(self.object_size) if xdot_o is None else np.array(xdot_o, dtype=float)
            if self.task == "spatial6":             # MuJoCo's angular velocity is in the object's axes
                velocity[3:] = np.array(rotation(*d.qpos[self._object_q[3:]])).T @ velocity[3:]
            d.qvel[self._object_v] = velocity
        if zeta_dot is None and self.has_object and np.any(d.qvel[self._object_v] != 0):
            self._closure_velocities()
        self.t = float(t)
        d.time = self.t
        mujoco.mj_forward(mdl, d)
        if self._grasp_rows and not np.all(d.efc_type[:self._grasp_rows] == mujoco.mjtConstraint.mjCNSTR_EQUALITY):
            raise RuntimeError("the grasp rows are not the first constraint rows")

    def _closure_velocities(self) -> None:
        mdl, d = self.model, self.data
        mujoco.mj_forward(mdl, d)
        J = np.asarray(d.efc_J).reshape(d.nefc, mdl.nv)
        robot = np.setdiff1d(np.arange(mdl.nv), self._object_v)
        v_robot, *_ = np.linalg.lstsq(J[:, robot], -J[:, self._object_v] @ d.qvel[self._object_v],
                                      rcond=None)
        d.qvel[robot] = v_robot

    # ---- stepping ------------------------------------------------------------------
    def step(self, tau: np.ndarray | Sequence) -> bool:
        """Hold τ (the robots' torques, wheels first, stacked or one robot a row; saturated at
        :attr:`effort`) and the disturbances over one control period (its substeps); the
        disturbances are evaluated at the period's midpoint, which is second-order accurate
        for their impulse over the period. False when MuJoCo found the simulation unstable
        (see :attr:`unstable`) and reset its data."""
        self._hold(tau)
        if self._disturbance_forces is not None:
            self.apply_disturbances(self.t + self.control_period / 2)
        mujoco.mj_step(self.model, self.data)
        self._store_acceleration()
        if self.substeps > 1:
            mujoco.mj_step(self.model, self.data, self.substeps - 1)
        self.t += self.control_period
        # MuJoCo's reset after a bad acceleration sets its clock back to zero
        return abs(self.data.time - self.t) < 0.5 * self.timestep

    def _hold(self, tau: np.ndarray | Sequence) -> None:
        self._ctrl[:] = np.concatenate(tau) if isinstance(tau, tuple) else np.ravel(tau)

    def _store_acceleration(self) -> None:
        """ẍ_o from MuJoCo's qacc and the object's rotation of the same instant (``xmat`` is
        the one the last acceleration was computed at)."""
        self.object_acceleration[:] = self._object_qacc
        if self.task == "spatial6":
            np.dot(self._object_rotation, self._object_qacc[3:], out=self.object_acceleration[3:])

    def accelerate(self, tau: np.ndarray | Sequence) -> np.ndarray:
        """ẍ_o now under the torques τ and the disturbances (MuJoCo's forward dynamics,
        without stepping): what :attr:`object_acceleration` holds after a step, for a state
        that is not stepped from (a run's last)."""
        self._hold(tau)
        if self._disturbance_forces is not None:
            self.apply_disturbances(self.t)
        mujoco.mj_forward(self.model, self.data)
        self._store_acceleration()
        return self.object_acceleration

    @property
    def unstable(self) -> str | None:
        """MuJoCo's own diagnosis when it found non-finite or huge accelerations, positions
        or velocities since the reset (it then resets the data and carries on), else None."""
        for kind in ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS"):
            info = self.data.warning[int(getattr(mujoco.mjtWarning, kind))]
            if info.number:
                return f"MuJoCo found a bad {kind[-4:].lower()} (dof {info.lastinfo}): the simulation is unstable"
        return None

    def apply_disturbances(self, t: float) -> None:
        """Set −d_i(t) as MuJoCo's applied generalized forces (see the module docstring)."""
        self._now[0] = t
        self._disturbance_forces.evaluate()

    def _disturbance_function(self) -> ca.Function:
        """(t, qpos) → qfrc_applied: −d_i(t) on the dofs [v_x, v_y, ω_x, ω_y, ω_z, joints] of
        each robot (the moment −d_θ about the world vertical is −d_θ R[2, :] in body axes),
        zero on the wheels and the object."""
        dist = self.disturbances
        t, qpos = ca.SX.sym("t"), ca.SX.sym("qpos", self.model.nq)
        out = [ca.SX(0)] * self.model.nv
        for i, robot in enumerate(self.robots):
            d_i = ca.DM(dist.bias[i]) + ca.DM(dist.amplitude[i]) * ca.sin(float(dist.frequency[i]) * t
                                                                   + float(dist.phase[i]))
            row = rotation(*(qpos[robot.base_q + k] for k in range(3, 7)))[2]
            forces = [-d_i[0], -d_i[1], *(-d_i[2] * r for r in row), *(-d_i[k] for k in range(3, d_i.numel()))]
            for dof, force in zip(robot.force_index, forces):
                out[int(dof)] = force
        return ca.Function("disturbance_forces", [t, qpos], [ca.densify(ca.vertcat(*out))], {"cse": True})

    # ---- read-out -------------------------------------------------------------------
    def _sensor_function(self) -> ca.Function:
        """(qpos, qvel, grasp-row forces, site positions, site rotations, previous headings,
        sensor data) → every reading as one flat vector (see :meth:`read`): one compiled
        evaluation instead of dozens of small numpy operations."""
        mdl, m = self.model, self.m
        qpos, qvel = ca.SX.sym("qpos", mdl.nq), ca.SX.sym("qvel", mdl.nv)
        rows, sites = ca.SX.sym("rows", self._rows.size), ca.SX.sym("sites", 3 * mdl.nsite)
        frames = ca.SX.sym("frames", 9 * mdl.nsite)
        previous = ca.SX.sym("heading", m)
        sensordata = ca.SX.sym("sensordata", mdl.nsensordata)
        q, qdot, zeta_dot, slip, tilt, wrench = [], [], [], [], [], []
        friction, load, wheel_slip = [], [], []

        def site(index):
            return ca.vertcat(*(sites[3 * int(index) + k] for k in range(3)))

        for i, robot in enumerate(self.robots):
            pos = [qpos[int(j)] for j in robot.qpos_index]
            vel = [qvel[int(j)] for j in robot.qvel_index]
            w, x, y, z = pos[3:7]
            R = rotation(w, x, y, z)
            raw = ca.atan2(R[1][0], R[0][0])
            heading = previous[i] + ca.atan2(ca.sin(raw - previous[i]), ca.cos(raw - previous[i]))
            yaw_rate = R[2][0] * vel[3] + R[2][1] * vel[4] + R[2][2] * vel[5]
            c, s = ca.cos(heading), ca.sin(heading)
            q += [pos[0], pos[1], heading, *pos[7:]]
            qdot += [vel[0], vel[1], yaw_rate, *vel[6:]]
            cx, cy, _ = (float(v) for v in robot.tree.wheels.midpoint)
            forward = c * vel[0] + s * vel[1]            # the origin's; the axle midpoint's is v
            first = vel[1] if self.quasi_velocities[i] == "paper" else (forward - yaw_rate * cy if cy else forward)
            zeta_dot += [first, yaw_rate, *vel[6:]]
            lateral = -s * vel[0] + c * vel[1]
            slip.append(lateral + yaw_rate * cx if cx else lateral)
            # cos(tilt) = R[2, 2]; asin of the horizontal part keeps small angles accurate
            tilt.append(ca.asin(ca.fmin(1, 2 * ca.sqrt(x * x + y * y) * ca.sqrt(w * w + z * z))))
            used, normals = [], []
            for adr in self._wheel_contacts[i]:
                found, normal, t1, t2 = (sensordata[int(adr) + k] for k in range(4))
                touching = ca.logic_and(found > 0, normal > 0)
                # if_else evaluates both branches: no division by a zero normal force
                used.append(ca.if_else(touching, ca.sqrt(t1 * t1 + t2 * t2) / ca.fmax(normal, 1e-300), 0))
                normals.append(ca.if_else(touching, normal, 0))
            friction.append(ca.fmax(*used))
            load.append(ca.fmin(*normals))
            wheel_slip.append(self._wheel_slip(robot, pos, vel, qvel))
            if self.task == "spatial6":
                wrench += self._wrist_wrench(i, sensordata, frames, site)
            elif self.has_object:
                A, B, tip = site(self._yaw_gripper[i]), site(self._yaw_object[i]), site(self._tip[i])
                n = A - B
                pull = rows[4 * i + 3] * n / ca.norm_2(n)
                lever = A - tip
                wrench += [rows[4 * i + k] + pull[k] for k in range(3)]
                wrench.append(lever[0] * pull[1] - lever[1] * pull[0])
        if self.has_object:
            x_o = [qpos[int(j)] for j in self._object_q]
            xdot_o = [qvel[int(j)] for j in self._object_v]
            if self.task == "spatial6":
                R_o = ca.vertcat(*(ca.horzcat(*row) for row in rotation(*x_o[3:7])))
                xdot_o[3:] = ca.vertsplit(ca.mtimes(R_o, ca.vertcat(*xdot_o[3:])))
        else:
            x_o, xdot_o = [0.0] * self.pose_size, [0.0] * self.object_size
            wrench = [0.0] * (self.object_size * m)
        out = [*x_o, *xdot_o, *q, *qdot, *zeta_dot, *wrench, *slip, *tilt, *friction, *load, *wheel_slip]
        if self.sensor_map is not None:
            out += ca.vertsplit(ca.mtimes(self.sensor_map(ca.vertcat(*x_o)), ca.vertcat(*wrench)))
        return ca.Function("sensors", [qpos, qvel, rows, sites, frames, previous, sensordata],
                           [ca.vertcat(*out)], {"cse": True})

    def _wrist_wrench(self, i: int, sensordata: ca.SX, frames: ca.SX, site) -> list[ca.SX]:
        """Robot i's grasp wrench [f; m] from its wrist sensor (see the module docstring)."""
        force_adr, torque_adr = (int(a) for a in self._wrist_sensors[i])
        R_s = ca.reshape(frames[9 * int(self._wrist[i]):9 * int(self._wrist[i]) + 9], 3, 3).T   # row-major
        f = -ca.mtimes(R_s, sensordata[force_adr:force_adr + 3])
        moment = -ca.mtimes(R_s, sensordata[torque_adr:torque_adr + 3]) + ca.cross(
            site(self._wrist[i]) - site(self._tip[i]), f)
        return [*ca.vertsplit(f), *ca.vertsplit(moment)]

    def _wheel_slip(self, robot: RobotDofs, pos: list, vel: list, qvel: ca.SX) -> ca.SX:
        """The larger ground speed of a robot's two wheels' contact points (the material point
        of each wheel under its centre, r below it): v_centre + ω_wheel × (−r e_z),
        horizontal part; zero when the wheels roll without slip."""
        R = ca.vertcat(*(ca.horzcat(*row) for row in rotation(*pos[3:7])))
        v, omega = ca.vertcat(*vel[0:3]), ca.vertcat(*vel[3:6])
        r = float(robot.tree.wheels.radius)
        speeds = []
        for centre, axle, dof in zip(robot.tree.wheels.centres, robot.axles, robot.wheel_v):
            centre_velocity = v + ca.mtimes(R, ca.cross(omega, ca.DM(centre)))
            spin = ca.mtimes(R, omega + qvel[int(dof)] * ca.DM(axle))
            point = centre_velocity + ca.cross(spin, ca.DM([0.0, 0.0, -r]))
            speeds.append(ca.sqrt(point[0] ** 2 + point[1] ** 2))
        return ca.fmax(*speeds)

    def read(self) -> Measurement:
        """Object and robot states now, grasp wrenches of the last substep, lateral slip,
        tilt, the wheels' friction, load and slip (and λ_I when the plant has a sensor map):
        :attr:`measurement`, whose arrays are views of :attr:`sensor_vector`, refreshed in
        place by every read."""
        if self._grasp_rows:
            self._rows[:] = self.data.efc_force[:self._grasp_rows]
        self._sensors.evaluate()
        for k, heading in enumerate(self._headings_in_vector):
            self._heading[k] = heading[0]
        self.measurement.t = self.t
        return self.measurement

    @property
    def sensor_layout(self) -> dict[str, tuple[slice, int | list[int]]]:
        """Where each reading sits in :attr:`sensor_vector`: name → (slice, size, or the
        robots' sizes of a per-robot reading)."""
        return dict(self._layout)


def rotation(w, x, y, z) -> list[list]:
    """The rotation matrix of the unit quaternion (w, x, y, z), by rows (body axes to world)."""
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
