"""One robot of any generated model on MuJoCo, nothing grasped: reset it to a state, hold wheel
and joint torques (saturated at the URDF's effort limits) and a wrench at the gripper, step,
read its state, accelerations, wheel contact forces and wrist force/torque sensor — plain
inputs, no scenario (what excitation runs for identification drive).

Coordinates as the model's (unicycle quasi-velocities, MODEL §1, §9): q = [x, y, θ, φ] the
platform frame's origin and heading (the free joint, θ unwrapped continuously) and the joints;
ζ̇ = [v, ω, φ̇] with v the forward speed of the axle midpoint c. The platform is level to
within the soft contacts' micro-radians; its sideways speed at c (``lateral_slip``, the model
has 0) and its tilt are read too.

:meth:`RobotPlant.read` evaluates MuJoCo's forward dynamics at the current state under the held
torques and wrench, so that everything it returns belongs to one instant: ζ̈, the torques the
motors apply, the wheels' and supports' contact forces (the ground's force on the wheel, world
axes resolved into the platform's: forward, left, up) and the wrist sensor's wrench.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from coopctl.model.body_tree import BodyTree, body_tree
from coopctl.model.robot import RobotModel
from coopctl.sim.mujoco.mjcf import WHEELS, SceneOptions, SceneRobot, scene_mjcf
from coopctl.sim.mujoco.plant import rotation
from coopctl.sim.mujoco.robot_dofs import RobotDofs


@dataclass
class RobotState:
    """What :meth:`RobotPlant.read` returns (arrays of one instant)."""

    t: float
    q: np.ndarray               # (n,)
    zeta_dot: np.ndarray        # (n − 1,)
    zeta_ddot: np.ndarray       # (n − 1,) MuJoCo's forward dynamics now
    tau: np.ndarray             # (n − 1,) the torques the motors apply (saturated)
    wrist_wrench: np.ndarray    # (6,) [f; m] the load exerts on the gripper side, sensor axes, about its origin
    wheel_forces: np.ndarray    # (2, 3) per wheel (left, right) the ground's force [forward, left, up], platform axes
    support_loads: np.ndarray   # (supports,) normal forces [N]
    lateral_slip: float         # m/s, the axle midpoint's sideways speed (left positive)
    tilt: float                 # rad, the platform's angle from level
    wheel_slip: np.ndarray      # (2,) m/s, the ground speed of each wheel's contact point


class RobotPlant:
    """The robot of ``tree`` at standard parameters ``parameters`` alone on the ground
    (:func:`~coopctl.sim.mujoco.mjcf.scene_mjcf`), stepped at ``control_period`` (a whole
    number of the scene's timesteps) with torques and the gripper wrench held over it."""

    def __init__(self, tree: BodyTree, parameters: Sequence[float], control_period: float | None = None,
                 options: SceneOptions | None = None):
        if tree.quasi_velocities != "unicycle":
            raise ValueError(f"robot {tree.name}: the robot plant reads the unicycle quasi-velocities, "
                             f"the model has {tree.quasi_velocities!r}")
        self.tree = tree
        self.scene = scene_mjcf([SceneRobot(tree, parameters, tree.home())], options=options)
        self.model = mdl = mujoco.MjModel.from_xml_string(self.scene.xml)
        self.data = mujoco.MjData(mdl)
        h = mdl.opt.timestep
        control_period = h if control_period is None else control_period
        self.substeps = round(control_period / h)
        if self.substeps < 1 or abs(self.substeps * h - control_period) > 1e-9 * control_period:
            raise ValueError(f"control period {control_period} is not a multiple of the timestep {h}")
        self.control_period = control_period

        def named(kind, name: str) -> int:
            return mujoco.mj_name2id(mdl, kind, f"r0_{name}")

        self.dofs = dofs = RobotDofs.of(mdl, tree, "r0_")
        self._base_q, self._base_v = dofs.base_q, dofs.base_v
        self._joint_q, self._joint_v, self._wheel_v = dofs.joint_q, dofs.joint_v, dofs.wheel_v
        self._wheel_geoms = [named(mujoco.mjtObj.mjOBJ_GEOM, f"wheel_{side}") for side in WHEELS]
        self._support_geoms = [named(mujoco.mjtObj.mjOBJ_GEOM, f"support_{k}") for k in range(len(tree.supports))]
        self._wrist = named(mujoco.mjtObj.mjOBJ_BODY, "wrist")
        self._wrist_site = named(mujoco.mjtObj.mjOBJ_SITE, "wrist")
        self._gripper_site = named(mujoco.mjtObj.mjOBJ_SITE, "gripper")
        sensor = mdl.sensor_adr
        self._force = int(sensor[named(mujoco.mjtObj.mjOBJ_SENSOR, "wrist_force")])
        self._torque = int(sensor[named(mujoco.mjtObj.mjOBJ_SENSOR, "wrist_torque")])
        self._midpoint = tree.wheels.midpoint[:2]
        self._heading = 0.0
        self._wrench: np.ndarray | None = None
        self.t = 0.0

    @classmethod
    def of(cls, rob: RobotModel, parameters: Sequence[float] | None = None, control_period: float | None = None,
           options: SceneOptions | None = None) -> RobotPlant:
        """The plant of a loaded model, at its robot file's parameters unless given."""
        return cls(body_tree(rob), rob.standard_defaults() if parameters is None else parameters,
                   control_period, options)

    # ---- state ---------------------------------------------------------------------
    def reset(self, q: Sequence[float], zeta_dot: Sequence[float] | None = None, t: float = 0.0) -> None:
        """Put the robot at q, level on the ground (pressed in by RESET_PENETRATION: MuJoCo
        leaves a contact at zero distance inactive), moving at ζ̇ (default at rest) with its
        wheels rolling; no torque, no wrench."""
        mdl, d = self.model, self.data
        mujoco.mj_resetData(mdl, d)
        q = np.asarray(q, dtype=float)
        self.dofs.place(d.qpos, d.qvel, q, zeta_dot)
        self._heading = float(q[2])
        self._wrench = None
        self.t = d.time = float(t)
        mujoco.mj_forward(mdl, d)

    def step(self, tau: Sequence[float], wrench: Sequence[float] | None = None) -> None:
        """Hold τ (wheels left, right, then the joints; the motors saturate it at their
        effort limits) and the wrench [f; m] on the gripper (world axes, the moment about the
        gripper frame's origin; default none) over one control period."""
        self.hold(tau, wrench)
        for _ in range(self.substeps):
            self._place_wrench()
            mujoco.mj_step(self.model, self.data)
        self.t += self.control_period

    def hold(self, tau: Sequence[float], wrench: Sequence[float] | None = None) -> None:
        """Set τ and the gripper wrench (as :meth:`step` takes them) without stepping: a
        :meth:`read` then gives ζ̈ under them at the current state."""
        self.data.ctrl[:] = tau
        self._wrench = None if wrench is None else np.array(wrench, dtype=float)
        self._place_wrench()

    def _place_wrench(self) -> None:
        """The held wrench as MuJoCo takes it, at the wrist body's centre of mass, for the
        current configuration (the body turns, and the moment's lever with it)."""
        d = self.data
        if self._wrench is None:
            d.xfrc_applied[self._wrist] = 0.0
            return
        mujoco.mj_kinematics(self.model, d)
        f, m = self._wrench[:3], self._wrench[3:]
        arm = d.site_xpos[self._gripper_site] - d.xipos[self._wrist]
        d.xfrc_applied[self._wrist] = np.concatenate([f, m + np.cross(arm, f)])

    # ---- read-out -------------------------------------------------------------------
    def contact_stiffness(self) -> np.ndarray:
        """The wheels' and supports' normal stiffnesses relative to each other (wheels left,
        right, then the supports; in contact now): MuJoCo's soft contacts share a platform's
        load as springs of stiffness 1/R, R the regularisation of each contact's normal row,
        which it scales by the inverse inertia of the contact's body (a wheel's differs from
        the platform's). :func:`coopctl.dynamics.traction.wheel_traction` takes them to
        distribute the load as this plant does."""
        mdl, d = self.model, self.data
        mujoco.mj_forward(mdl, d)
        R = {int(c.geom[1] if c.geom[0] == 0 else c.geom[0]): d.efc_R[c.efc_address] for c in d.contact}
        geoms = self._wheel_geoms + self._support_geoms
        missing = [g for g in geoms if g not in R]
        if missing:
            raise ValueError("a wheel or support is off the ground: it has no stiffness now")
        return np.array([1.0 / R[g] for g in geoms])

    def quasi_accelerations(self, qacc: np.ndarray) -> np.ndarray:
        """ζ̈ of generalized accelerations ``qacc`` at the current state (MuJoCo's, or a rigid
        solution's): v̇ = d/dt(x̂ · v_o) − ω̇ c_y = x̂ · a_o + (ω × x̂) · v_o − ω̇ c_y, ω̇ the
        vertical part of the angular acceleration, φ̈."""
        d = self.data
        R = np.array(rotation(*d.qpos[self._base_q + 3:self._base_q + 7]))
        vel, acc = d.qvel[self._base_v:self._base_v + 6], qacc[self._base_v:self._base_v + 6]
        yaw_acceleration = R[2] @ acc[3:]
        forward_rate = R[:, 0] @ acc[:3] + np.cross(R @ vel[3:], R[:, 0]) @ vel[:3]
        return np.concatenate([[forward_rate - yaw_acceleration * self._midpoint[1], yaw_acceleration],
                               qacc[self._joint_v]])

    def read(self) -> RobotState:
        """Everything at the current state (see the module docstring)."""
        mdl, d = self.model, self.data
        self._place_wrench()
        mujoco.mj_forward(mdl, d)
        base = slice(self._base_q, self._base_q + 7)
        w, x, y, z = d.qpos[base][3:]
        R = np.array(rotation(w, x, y, z))
        raw = np.arctan2(R[1, 0], R[0, 0])
        self._heading += np.arctan2(np.sin(raw - self._heading), np.cos(raw - self._heading))
        vel = d.qvel[self._base_v:self._base_v + 6]
        omega_world = R @ vel[3:]
        yaw_rate = omega_world[2]
        cx, cy = self._midpoint
        forward, left = R[:, 0] @ vel[:3], R[:, 1] @ vel[:3]
        q = np.concatenate([d.qpos[base][:2], [self._heading], d.qpos[self._joint_q]])
        zeta_dot = np.concatenate([[forward - yaw_rate * cy, yaw_rate], d.qvel[self._joint_v]])
        zeta_ddot = self.quasi_accelerations(d.qacc)
        wheels, supports = np.zeros((2, 3)), np.zeros(len(self._support_geoms))
        force = np.zeros(6)
        for k in range(d.ncon):
            contact = d.contact[k]
            geom = int(contact.geom[1] if contact.geom[0] == 0 else contact.geom[0])
            mujoco.mj_contactForce(mdl, d, k, force)
            on_robot = contact.frame.reshape(3, 3).T @ force[:3] * (1.0 if contact.geom[0] == 0 else -1.0)
            if geom in self._wheel_geoms:
                wheels[self._wheel_geoms.index(geom)] += R.T @ on_robot
            elif geom in self._support_geoms:
                supports[self._support_geoms.index(geom)] += on_robot @ R[:, 2]
        slip = []
        for centre, axle, dof in zip(self.tree.wheels.centres, self.dofs.axles, self._wheel_v):
            spin = omega_world + d.qvel[dof] * (R @ axle)
            point = vel[:3] + np.cross(omega_world, R @ centre) + np.cross(spin, [0.0, 0.0, -self.tree.wheels.radius])
            slip.append(np.hypot(point[0], point[1]))
        sensor = np.concatenate([d.sensordata[self._force:self._force + 3], d.sensordata[self._torque:self._torque + 3]])
        return RobotState(t=self.t, q=q, zeta_dot=zeta_dot, zeta_ddot=zeta_ddot, tau=d.actuator_force.copy(),
                          wrist_wrench=-sensor, wheel_forces=wheels, support_loads=supports,
                          lateral_slip=float(left + yaw_rate * cx),
                          tilt=float(np.arcsin(min(1.0, 2 * np.hypot(x, y) * np.hypot(w, z)))),
                          wheel_slip=np.array(slip))
