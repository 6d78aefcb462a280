"""The object's task space: the coordinates the team controls and the directions a grasp
holds (MODEL §2, §11).

- ``planar4`` (the paper's): x_o = [x, y, z, φ], held level by the world; a grasp carries
  [f_x, f_y, f_z, τ_z]; a robot's task Jacobian is the rows (x, y, z, ω_z) of its gripper's.
- ``spatial6``: x_o = [p; quaternion (w, x, y, z)] on SO(3), twist [ṗ; ω] (world axes);
  a grasp is rigid in six directions; a robot's task Jacobian is its gripper's 6 × n_ζ.

A task space knows the object's kernels (generated with every robot model: the planar ones
by their names, the spatial ones with the prefix ``object6_``), how its pose moves with its
velocity, the pose error on its manifold and its rate, and the rotation that turns the
internal-force basis with the object.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca


def skew(v: ca.SX) -> ca.SX:
    """S(v): S(v) w = v × w."""
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def vee(S: ca.SX) -> ca.SX:
    """The vector of the skew part of S: vee(S(v)) = v; vee(R) = sin(angle) · axis of a rotation R."""
    return 0.5 * ca.vertcat(S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1])


def quaternion_rotation(quat: ca.SX) -> ca.SX:
    """R(q) of a unit quaternion (w, x, y, z): body axes to world."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    return ca.vertcat(ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
                      ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
                      ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def quaternion_rate(quat: ca.SX, omega: ca.SX) -> ca.SX:
    """q̇ = ½ [0; ω] ⊗ q for the angular velocity ω in world axes."""
    w, v = quat[0], quat[1:4]
    return 0.5 * ca.vertcat(-ca.dot(omega, v), w * omega + ca.cross(omega, v))


@dataclass(frozen=True)
class TaskSpace:
    """One task space (module docstring): ``size`` velocity and wrench entries, ``pose_size``
    pose entries, ``grasp_size`` numbers that fix a grasp on the object, ``rows`` of the
    gripper's 6-D Jacobian it keeps, the object's parameters ϑ_o (mass and the inertia that
    acts: I_zz of the level object, the whole tensor about the mass centre of a spatial one)."""

    name: str
    size: int
    pose_size: int
    grasp_size: int
    rows: tuple[int, ...]
    prefix: str
    object_parameters: tuple[str, ...]

    @property
    def spatial(self) -> bool:
        return self.name == "spatial6"

    def object_kernels(self, symbolic: Mapping[str, ca.Function]) -> dict[str, ca.Function]:
        """The object's kernels of this task space among a robot model's (by their plain names)."""
        names = ("M_o", "C_o", "G_o", "grasp_pose", "J_io", "J_io_dot", "Y_o")
        return {name: symbolic[self.prefix + name] for name in names}

    def object_dynamics(self, symbolic: Mapping[str, ca.Function], pose: ca.SX, velocity: ca.SX,
                        p_o: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(M_o, C_o, G_o) of the object (MODEL §2, §11) for its parameters ``p_o``."""
        k = self.object_kernels(symbolic)
        if self.spatial:
            return k["M_o"](pose, p_o), k["C_o"](pose, velocity, p_o), k["G_o"](p_o)
        return k["M_o"](p_o), k["C_o"](velocity, p_o), k["G_o"](p_o)

    def object_regressor(self, symbolic: Mapping[str, ca.Function], pose: ca.SX, velocity: ca.SX,
                         velocity_r: ca.SX, acceleration_r: ca.SX) -> ca.SX:
        """Y_o with Y_o ϑ_o = M_o ẍ_r + C_o ẋ_r + G_o (the level object's C_o is 0)."""
        k = self.object_kernels(symbolic)
        if self.spatial:
            return k["Y_o"](pose, velocity, velocity_r, acceleration_r)
        return k["Y_o"](acceleration_r)

    def pose_rate(self, pose: ca.SX, velocity: ca.SX) -> ca.SX:
        """d/dt of the pose for the object's velocity (the quaternion's for spatial6)."""
        if not self.spatial:
            return velocity
        return ca.vertcat(velocity[:3], quaternion_rate(pose[3:7], velocity[3:6]))

    def rotation(self, pose: ca.SX) -> ca.SX:
        """R̄: the object's axes for wrenches — blockdiag(R_z(φ), 1), or blockdiag(R, R)."""
        if self.spatial:
            R = quaternion_rotation(pose[3:7])
            return ca.diagcat(R, R)
        c, s = ca.cos(pose[3]), ca.sin(pose[3])
        R = ca.SX.eye(4)
        R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
        return R

    def error(self, pose: ca.SX, desired: ca.SX) -> ca.SX:
        """e_o: the position error and the orientation error — φ − φ_d, or on SO(3)
        e_R = vee(R R_dᵀ) = sin(angle) · axis of the rotation from R_d to R (world axes)."""
        if not self.spatial:
            return pose - desired
        E = ca.mtimes(quaternion_rotation(pose[3:7]), quaternion_rotation(desired[3:7]).T)
        return ca.vertcat(pose[:3] - desired[:3], vee(E))

    def error_rate(self, pose: ca.SX, velocity: ca.SX, desired: ca.SX, desired_velocity: ca.SX) -> ca.SX:
        """ė_o along the motion: ẋ_o − ẋ_od, or for the orientation vee(Ė) with
        E = R R_dᵀ, Ė = S(ω) E − E S(ω_d)."""
        if not self.spatial:
            return velocity - desired_velocity
        E = ca.mtimes(quaternion_rotation(pose[3:7]), quaternion_rotation(desired[3:7]).T)
        E_dot = ca.mtimes(skew(velocity[3:6]), E) - ca.mtimes(E, skew(desired_velocity[3:6]))
        return ca.vertcat(velocity[:3] - desired_velocity[:3], vee(E_dot))

    def orientation_angle(self, pose: ca.SX, desired: ca.SX) -> ca.SX:
        """The angle of the rotation from the desired orientation to the object's [rad]."""
        if not self.spatial:
            d = pose[3] - desired[3]
            return ca.fabs(ca.atan2(ca.sin(d), ca.cos(d)))
        E = ca.mtimes(quaternion_rotation(pose[3:7]), quaternion_rotation(desired[3:7]).T)
        return ca.atan2(ca.norm_2(vee(E)), 0.5 * (ca.trace(E) - 1))


PLANAR4 = TaskSpace("planar4", 4, 4, 4, (0, 1, 2, 5), "", ("object.m", "object.Izz"))
SPATIAL6 = TaskSpace("spatial6", 6, 7, 6, (0, 1, 2, 3, 4, 5), "object6_",
                     ("object.m", "object.Ixx", "object.Ixy", "object.Ixz", "object.Iyy", "object.Iyz", "object.Izz"))
TASK_SPACES = {task.name: task for task in (PLANAR4, SPATIAL6)}
